//! The `armbus` command-line tool: parses the command line and dispatches to [`armbus_sim::cli`].

use std::process::ExitCode;

use clap::Parser;

/// The runtime's log lines (`log` facade) on standard error, when `ARMBUS_LOG` names a level.
struct StderrLog;

impl log::Log for StderrLog {
    fn enabled(&self, m: &log::Metadata<'_>) -> bool {
        m.level() <= log::max_level()
    }
    fn log(&self, r: &log::Record<'_>) {
        if self.enabled(r.metadata()) {
            eprintln!("[{} {}] {}", r.level(), r.target(), r.args());
        }
    }
    fn flush(&self) {}
}

static LOGGER: StderrLog = StderrLog;

fn main() -> ExitCode {
    if let Some(level) = std::env::var("ARMBUS_LOG").ok().and_then(|l| l.parse::<log::LevelFilter>().ok()) {
        if log::set_logger(&LOGGER).is_ok() {
            log::set_max_level(level);
        }
    }
    armbus_sim::cli::Cli::parse().command.run()
}
