//! The `armbus` command-line tool.

use std::path::PathBuf;
use std::process::ExitCode;

use armbus_protocol::timing::{budget, BitRates, BudgetConfig};
use armbus_protocol::{BusKind, Layout};
use clap::{Parser, Subcommand, ValueEnum};

#[derive(Parser)]
#[command(name = "armbus", version, about = "armbus: multi-priority impedance control of a 7-joint arm over CAN")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum Bus {
    /// Classic CAN, 8-byte frames.
    Classic,
    /// CAN FD.
    Fd,
}

#[derive(Subcommand)]
enum Command {
    /// Bus budget: each frame's bits and duration, load, worst-case response times, verdict.
    Budget {
        /// Bus kind.
        #[arg(long, value_enum, default_value = "fd")]
        bus: Bus,
        /// Nominal (arbitration) bit rate, bit/s.
        #[arg(long, default_value_t = 1_000_000)]
        nominal: u32,
        /// Data bit rate of CAN FD frames, bit/s.
        #[arg(long, default_value_t = 5_000_000)]
        data: u32,
        /// Turn the CAN FD bit-rate switch off.
        #[arg(long)]
        no_brs: bool,
        /// Number of joints (drives), 1..=31.
        #[arg(long, default_value_t = 7)]
        joints: usize,
        /// Control rate, Hz.
        #[arg(long, default_value_t = 1000)]
        rate_hz: u32,
        /// Time kept at the end of each period for the control law, µs.
        #[arg(long, default_value_t = 100)]
        compute_us: u32,
        /// Largest delay from SYNC reception to queueing the state reply, µs.
        #[arg(long, default_value_t = 50)]
        drive_latency_us: u32,
        /// Release jitter of the master's cycle frames, µs.
        #[arg(long, default_value_t = 10)]
        master_jitter_us: u32,
        /// Heartbeat period, ms.
        #[arg(long, default_value_t = 100)]
        heartbeat_ms: u32,
        /// Print JSON instead of the table.
        #[arg(long)]
        json: bool,
        /// Exit with status 1 if the configuration does not fit.
        #[arg(long)]
        check: bool,
    },
    /// Run scenarios with the firmware controller, simulated drives and the arm in one process;
    /// with no arguments the paper's two simulations. Writes `<out>/<scenario>/<law>/`.
    Demo {
        /// Built-in scenario name (paper-sim1, paper-sim2) or a TOML file; repeatable.
        #[arg(long)]
        scenario: Vec<String>,
        /// Output folder.
        #[arg(long, default_value = "armbus-out")]
        out: PathBuf,
    },
    /// The simulated drives and the arm on a SocketCAN interface (`vcan0`, `can0`), serving
    /// `armbus control` (or your own master). Writes `<out>/<scenario>/<law>/{trajectory.csv,sim.json}`.
    Sim {
        /// SocketCAN interface.
        #[arg(long)]
        bus: String,
        /// Open a CAN FD socket (the interface needs MTU 72; FD scenarios need it).
        #[arg(long)]
        fd: bool,
        /// Built-in scenario name or a TOML file.
        #[arg(long, default_value = "paper-sim2")]
        scenario: String,
        /// Law (default: the scenario's first).
        #[arg(long)]
        law: Option<String>,
        /// Output folder.
        #[arg(long, default_value = "armbus-out")]
        out: PathBuf,
        /// Real time, SYNC-driven (default: lockstep with `armbus control`).
        #[arg(long)]
        realtime: bool,
        /// Simulated time to record, s (default: the scenario's duration).
        #[arg(long)]
        duration_s: Option<f64>,
        /// Largest RK4 step of the arm, µs (a real-time run on a slow machine may need more).
        #[arg(long, default_value_t = 100)]
        substep_us: u32,
    },
    /// The firmware bus master on a SocketCAN interface, against `armbus sim` or real drives.
    Control {
        /// SocketCAN interface.
        #[arg(long)]
        bus: String,
        /// Open a CAN FD socket.
        #[arg(long)]
        fd: bool,
        /// Built-in scenario name or a TOML file.
        #[arg(long, default_value = "paper-sim2")]
        scenario: String,
        /// Law (default: the scenario's first).
        #[arg(long)]
        law: Option<String>,
        /// Output folder for control.json.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Real time: one cycle per period of the wall clock (default: lockstep with `armbus sim`).
        #[arg(long)]
        realtime: bool,
        /// Real-time run length, s (default: the scenario's duration).
        #[arg(long)]
        duration_s: Option<f64>,
        /// Write the real-time cycle statistics (JSON) here.
        #[arg(long)]
        stats: Option<PathBuf>,
        /// Cycles a missing reply is bridged by the last valid state before the safe stop.
        #[arg(long, default_value_t = 1)]
        hold_cycles: u8,
        /// Break the master, to see the master conformance suite fail (real time only): none,
        /// slow-clock, jitters, bad-crc, skips-counter, early-torque, holds-forever,
        /// ignores-faults, no-gain-check.
        #[arg(long, default_value = "none")]
        quirk: String,
    },
    /// The fault campaign: every fault class injected into a bus-rate run; prints the table of
    /// docs/faults.md (detection, state reached, largest torque, non-finite torques, recovery).
    Faults {
        /// Write the Markdown table into this file too.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Print JSON instead of the table.
        #[arg(long)]
        json: bool,
        /// Instead: error frames and bus-off on this SocketCAN interface (classic; the whole system
        /// in real time on it, an injector writing the controller's error frames), the table of
        /// docs/faults-socketcan.md.
        #[arg(long)]
        socketcan: Option<String>,
    },
    /// Random frames (seeded) into every decoder and into a running master and drives; counts
    /// panics, re-encode mismatches and bad torques on the bus.
    Fuzz {
        /// Frames into the decoders, and as many into the running system.
        #[arg(long, default_value_t = 10_000_000)]
        frames: u64,
        /// Seed.
        #[arg(long, default_value_t = 20261213)]
        seed: u64,
    },
    /// A long run at bus rate (bus-fd-1khz) under random wrench disturbances: divergence,
    /// spurious faults, energy, wall time.
    Soak {
        /// Simulated time, s.
        #[arg(long, default_value_t = 3600.0)]
        seconds: f64,
        /// Seed of the disturbances.
        #[arg(long, default_value_t = 20261213)]
        seed: u64,
    },
    /// Protocol conformance of a drive or a master: pass/fail per rule with the section of
    /// docs/protocol.md it checks (exit 1 on a failure). `--serve` instead puts the simulated drive
    /// on the bus (optionally broken by `--quirk`, to see the suite fail).
    Conformance {
        /// SocketCAN interface, or `in-process` (the simulated drive or the firmware master in a
        /// thread of this program, on an in-process transport).
        #[arg(long)]
        bus: String,
        /// What is under test: `drive` (the checker plays the master) or `master` (the checker
        /// plays every drive, in sessions; see --master-cmd).
        #[arg(long, default_value = "drive")]
        role: String,
        /// Open a CAN FD socket (a master that cycles in CAN FD, on an FD interface).
        #[arg(long)]
        fd: bool,
        /// Node id of the drive.
        #[arg(long, default_value_t = 1)]
        node: u8,
        /// Deadline for a state reply, µs (protocol §3.3: T − compute = 900 µs at 1 kHz).
        #[arg(long, default_value_t = 900)]
        deadline_us: u64,
        /// Serve the simulated drive on the interface for this many seconds instead of checking.
        #[arg(long)]
        serve: Option<u64>,
        /// A broken test double: with --serve, the drive (none, no-boot-heartbeat,
        /// enables-from-safe-state, skips-replies, no-watchdog, accepts-bad-crc,
        /// accepts-refused-writes, ignores-estop); with --role master --bus in-process, the master
        /// (none, slow-clock, jitters, bad-crc, skips-counter, early-torque, holds-forever,
        /// ignores-faults, no-gain-check).
        #[arg(long, default_value = "none")]
        quirk: String,
        /// Role master: the shell command that starts the master for each session (it is killed at
        /// the session's end), e.g. "armbus control --bus vcan0 --scenario S --realtime
        /// --duration-s 60". Without it the checker asks on the terminal.
        #[arg(long)]
        master_cmd: Option<String>,
        /// Role master, in-process: the master's scenario (built-in name or TOML file).
        #[arg(long, default_value = "bus-fd-1khz")]
        scenario: String,
        /// Role master, in-process: the law (default: the scenario's first).
        #[arg(long)]
        law: Option<String>,
        /// Role master: operational cycles measured for the period and jitter.
        #[arg(long, default_value_t = 200)]
        cycles: u32,
        /// Role master: largest p99 |SYNC interval − T|, µs (default 10 % of T).
        #[arg(long)]
        jitter_us: Option<f64>,
        /// Print JSON instead of the report.
        #[arg(long)]
        json: bool,
    },
    /// Decode a candump log (`candump -L`, or a demo's bus.log; `-` for standard input).
    Decode {
        /// The log file, or `-`.
        file: String,
        /// Bus kind of the cyclic frames.
        #[arg(long, value_enum, default_value = "fd")]
        bus: Bus,
        /// Number of joints (the default arm's torque scales for 7, 2^-8 N·m otherwise).
        #[arg(long, default_value_t = 7)]
        joints: usize,
        /// JSON lines with the DBC's message and signal names (for comparing with a DBC decoder).
        #[arg(long)]
        json: bool,
    },
    /// Kinematics and dynamics of an arm at one state: tip pose, M, C q̇, g, J, J̇q̇, Λ.
    Dynamics {
        /// URDF file (default: the built-in arm, `r2_arm.urdf`).
        #[arg(long)]
        urdf: Option<PathBuf>,
        /// Tip frame (a link of the URDF); needed when the tree branches.
        #[arg(long)]
        tip: Option<String>,
        /// Freeze this movable joint at 0 (repeatable), e.g. the fingers of a hand.
        #[arg(long = "fix")]
        fix: Vec<String>,
        /// Joint positions, rad: v1,...,vN.
        #[arg(long, allow_hyphen_values = true)]
        q: String,
        /// Joint speeds, rad/s: v1,...,vN (default 0).
        #[arg(long, allow_hyphen_values = true)]
        qd: Option<String>,
        /// Gravity, m/s²: gx,gy,gz (default 0,0,-9.81).
        #[arg(long, allow_hyphen_values = true)]
        gravity: Option<String>,
        /// Print JSON (stable keys) instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Gain check: is the sampled loop of a scenario's laws, gains and period stable?
    Gains {
        /// Built-in scenario name (paper-sim1, paper-sim2) or a TOML file.
        #[arg(long)]
        scenario: String,
        /// Check at this control period instead of the scenario's, µs.
        #[arg(long)]
        period_us: Option<u32>,
        /// Command delay in periods (0: lockstep simulator, 1: bus runtime), instead of the scenario's.
        #[arg(long)]
        delay_periods: Option<u8>,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Print the DBC file of the bus (the committed docs/armbus.dbc is its output for the default arm).
    Dbc {
        /// Number of joints; the default arm's torque scales for 7, 2^-8 N·m for every joint otherwise.
        #[arg(long, default_value_t = 7)]
        joints: usize,
    },
}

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
    let cli = Cli::parse();
    match cli.command {
        Command::Budget {
            bus,
            nominal,
            data,
            no_brs,
            joints,
            rate_hz,
            compute_us,
            drive_latency_us,
            master_jitter_us,
            heartbeat_ms,
            json,
            check,
        } => {
            let kind = match bus {
                Bus::Classic => BusKind::Classic,
                Bus::Fd => BusKind::Fd { brs: !no_brs },
            };
            let cfg = BudgetConfig {
                kind,
                joints,
                rates: BitRates { nominal_bps: nominal, data_bps: data },
                rate_hz,
                compute_us,
                drive_latency_us,
                master_jitter_us,
                heartbeat_ms,
            };
            let b = match budget(&cfg) {
                Ok(b) => b,
                Err(e) => {
                    eprintln!("armbus budget: {e} (joints 1..=31, rates and heartbeat above 0)");
                    return ExitCode::from(2);
                }
            };
            if json {
                println!("{}", serde_json::to_string_pretty(&armbus_sim::budget::to_json(&b)).unwrap_or_default());
            } else {
                print!("{}", armbus_sim::budget::to_text(&b));
            }
            if check && !b.feasible {
                return ExitCode::from(1);
            }
            ExitCode::SUCCESS
        }
        Command::Demo { scenario, out } => demo(scenario, out),
        Command::Sim { bus, fd, scenario, law, out, realtime, duration_s, substep_us } => {
            let opts = Opts { substep_us, hold_cycles: 1, quirk: armbus_sim::conformance::MasterQuirk::None };
            two_programs(Role::Sim, &bus, fd, &scenario, law, Some(out), realtime, duration_s, None, opts)
        }
        Command::Control { bus, fd, scenario, law, out, realtime, duration_s, stats, hold_cycles, quirk } => {
            let Some(quirk) = armbus_sim::conformance::MasterQuirk::from_name(&quirk) else {
                return fail("control", format!("unknown quirk `{quirk}`"));
            };
            let opts = Opts { substep_us: 100, hold_cycles, quirk };
            two_programs(Role::Control, &bus, fd, &scenario, law, out, realtime, duration_s, stats, opts)
        }
        Command::Faults { out, json, socketcan: Some(iface) } => {
            let t0 = std::time::Instant::now();
            let rows = match armbus_sim::buserrors::run_all(&iface) {
                Ok(r) => r,
                Err(e) => return fail("faults", e),
            };
            let table = armbus_sim::buserrors::table(&iface, &rows);
            if json {
                println!("{}", serde_json::to_string_pretty(&rows).unwrap_or_default());
            } else {
                print!("{table}");
            }
            eprintln!("armbus faults: {} cases on {iface} in {:.1} s", rows.len(), t0.elapsed().as_secs_f64());
            if let Some(p) = out {
                if let Err(e) = std::fs::write(&p, &table) {
                    return fail("faults", format!("{}: {e}", p.display()));
                }
            }
            ExitCode::SUCCESS
        }
        Command::Faults { out, json, socketcan: None } => {
            let t0 = std::time::Instant::now();
            let (cases, outs) = armbus_sim::campaign::run_all();
            let table = armbus_sim::campaign::table(&outs, &cases);
            if json {
                let v: Vec<serde_json::Value> = outs
                    .iter()
                    .map(|o| match o {
                        Ok(o) => serde_json::json!(o),
                        Err(e) => serde_json::json!({ "error": e }),
                    })
                    .collect();
                println!("{}", serde_json::to_string_pretty(&v).unwrap_or_default());
            } else {
                print!("{table}");
            }
            eprintln!("armbus faults: {} cases in {:.1} s", cases.len(), t0.elapsed().as_secs_f64());
            if let Some(p) = out {
                if let Err(e) = armbus_sim::campaign::write_doc(&p, &table) {
                    return fail("faults", e);
                }
            }
            ExitCode::SUCCESS
        }
        Command::Fuzz { frames, seed } => {
            let t0 = std::time::Instant::now();
            let r = armbus_sim::fuzz::run(seed, frames, frames);
            println!("{}", serde_json::to_string_pretty(&r).unwrap_or_default());
            eprintln!(
                "armbus fuzz: {} + {} frames in {:.1} s",
                r.decoder_frames,
                r.system_frames,
                t0.elapsed().as_secs_f64()
            );
            if r.panics == 0 && r.reencode_mismatches == 0 && r.bad_torques == 0 {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            }
        }
        Command::Soak { seconds, seed } => match armbus_sim::soak::run(seconds, seed) {
            Ok(r) => {
                println!("{}", serde_json::to_string_pretty(&r).unwrap_or_default());
                if r.operational && r.anomalies == 0 {
                    ExitCode::SUCCESS
                } else {
                    ExitCode::from(1)
                }
            }
            Err(e) => fail("soak", e),
        },
        Command::Conformance {
            bus,
            role,
            fd,
            node,
            deadline_us,
            serve,
            quirk,
            master_cmd,
            scenario,
            law,
            cycles,
            jitter_us,
            json,
        } => conformance(ConformanceArgs {
            bus,
            role,
            fd,
            node,
            deadline_us,
            serve,
            quirk,
            master_cmd,
            scenario,
            law,
            cycles,
            jitter_us,
            json,
        }),
        Command::Decode { file, bus, joints, json } => decode(&file, bus, joints, json),
        Command::Dynamics { urdf, tip, fix, q, qd, gravity, json } => dynamics(urdf, tip, fix, q, qd, gravity, json),
        Command::Gains { scenario, period_us, delay_periods, json } => gains(scenario, period_us, delay_periods, json),
        Command::Dbc { joints } => {
            let layout = if joints == 7 {
                Ok(Layout::r2(BusKind::Fd { brs: true }))
            } else {
                Layout::uniform(BusKind::Fd { brs: true }, joints, -8)
            };
            match layout {
                Ok(l) => {
                    print!("{}", armbus_sim::dbc::generate(&l));
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("armbus dbc: {e}");
                    ExitCode::from(2)
                }
            }
        }
    }
}

fn fail(cmd: &str, msg: impl std::fmt::Display) -> ExitCode {
    eprintln!("armbus {cmd}: {msg}");
    ExitCode::from(2)
}

fn dynamics(
    urdf: Option<PathBuf>,
    tip: Option<String>,
    fix: Vec<String>,
    q: String,
    qd: Option<String>,
    gravity: Option<String>,
    json: bool,
) -> ExitCode {
    use armbus_sim::inspect::{arm, dynamics_report, dynamics_text, parse_list, MAX_JOINTS};
    let chain = match arm(urdf.as_deref(), tip.as_deref(), &fix) {
        Ok(c) => c,
        Err(e) => return fail("dynamics", e),
    };
    let n = chain.len();
    let q = match parse_list(&q) {
        Ok(v) if v.len() == n => v,
        Ok(v) => {
            return fail(
                "dynamics",
                format!("--q has {} values, the arm has {n} joints ({})", v.len(), chain.joint_names.join(", ")),
            )
        }
        Err(e) => return fail("dynamics", format!("--q: {e}")),
    };
    let qd = match qd.as_deref().map(parse_list) {
        None => vec![0.0; n],
        Some(Ok(v)) if v.len() == n => v,
        Some(Ok(v)) => return fail("dynamics", format!("--qd has {} values, the arm has {n} joints", v.len())),
        Some(Err(e)) => return fail("dynamics", format!("--qd: {e}")),
    };
    let gravity = match gravity.as_deref().map(parse_list) {
        None => nalgebra::Vector3::new(0.0, 0.0, -9.81),
        Some(Ok(v)) if v.len() == 3 => nalgebra::Vector3::new(v[0], v[1], v[2]),
        Some(Ok(_)) => return fail("dynamics", "--gravity takes three values gx,gy,gz"),
        Some(Err(e)) => return fail("dynamics", format!("--gravity: {e}")),
    };
    let report = armbus_sim::with_joints!(
        n,
        dynamics_report(&chain, gravity, &q, &qd),
        Err(format!("{n} joints: 1..={MAX_JOINTS} are supported"))
    );
    match report {
        Ok(r) => {
            if json {
                println!("{}", serde_json::to_string_pretty(&r).unwrap_or_default());
            } else {
                print!("{}", dynamics_text(&r));
            }
            ExitCode::SUCCESS
        }
        Err(e) => fail("dynamics", e),
    }
}

fn gains(scenario: String, period_us: Option<u32>, delay_periods: Option<u8>, json: bool) -> ExitCode {
    use armbus_sim::inspect::{arm, gains_report, gains_text, MAX_JOINTS};
    use armbus_sim::scenario::{Scenario, ScenarioError};
    let s = match Scenario::load(&scenario) {
        Ok(s) => s,
        Err(e) => return fail("gains", e),
    };
    let chain = match arm(s.arm.urdf.as_deref(), s.arm.tip.as_deref(), &s.arm.fix) {
        Ok(c) => c,
        Err(e) => return fail("gains", format!("arm: {e}")),
    };
    let n = chain.len();
    let report = armbus_sim::with_joints!(
        n,
        gains_report(&s, &chain, period_us, delay_periods),
        Err(ScenarioError { field: "arm".into(), reason: format!("{n} joints: 1..={MAX_JOINTS} are supported") })
    );
    match report {
        Ok(r) => {
            if json {
                println!("{}", serde_json::to_string_pretty(&r).unwrap_or_default());
            } else {
                print!("{}", gains_text(&r));
            }
            let stable = r["laws"].as_array().is_some_and(|l| l.iter().all(|x| x["stable"].as_bool() == Some(true)));
            if stable {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            }
        }
        Err(e) => fail("gains", e),
    }
}

fn demo(scenarios: Vec<String>, out: PathBuf) -> ExitCode {
    use armbus_sim::inspect::{arm, MAX_JOINTS};
    use armbus_sim::scenario::Scenario;
    let names = if scenarios.is_empty() { vec!["paper-sim1".to_string(), "paper-sim2".to_string()] } else { scenarios };
    let mut failed = false;
    for name in names {
        let s = match Scenario::load(&name) {
            Ok(s) => s,
            Err(e) => return fail("demo", e),
        };
        let chain = match arm(s.arm.urdf.as_deref(), s.arm.tip.as_deref(), &s.arm.fix) {
            Ok(c) => c,
            Err(e) => return fail("demo", format!("arm: {e}")),
        };
        if s.control.period_us <= 100 && s.name.starts_with("paper") {
            eprintln!(
                "{}: the paper's gains (K = 200, B = 80) are stable only below a {:.0} µs period: running at {} µs (armbus gains --scenario {} explains)",
                s.name, 141.0, s.control.period_us, s.name
            );
        }
        for law in &s.control.laws {
            let t0 = std::time::Instant::now();
            let n = chain.len();
            let r = armbus_sim::with_joints!(
                n,
                run_demo(&s, &chain, law, &out, std::io::IsTerminal::is_terminal(&std::io::stderr())),
                Err(format!("{n} joints: 1..={MAX_JOINTS} are supported"))
            );
            match r {
                Ok(summary) => {
                    let p = &summary["final"]["tip_position"];
                    println!(
                        "{}/{}: {:.1} s simulated in {:.2} s; tip at ({:.4}, {:.4}, {:.4}) m, {} missed cycles, stop: {} -> {}",
                        s.name,
                        law,
                        s.duration_s,
                        t0.elapsed().as_secs_f64(),
                        p[0].as_f64().unwrap_or(f64::NAN),
                        p[1].as_f64().unwrap_or(f64::NAN),
                        p[2].as_f64().unwrap_or(f64::NAN),
                        summary["runtime"]["missed_cycles"],
                        summary["runtime"]["stop_reason"],
                        out.join(&s.name).join(law).display()
                    );
                }
                Err(e) => {
                    eprintln!("armbus demo: {}/{law}: {e}", s.name);
                    failed = true;
                }
            }
        }
        if !failed {
            if let Err(e) = armbus_sim::demo::figures(&out, &s.name, &s.control.laws) {
                eprintln!("armbus demo: {}: figures: {e}", s.name);
                failed = true;
            }
        }
    }
    if failed {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    }
}

struct ConformanceArgs {
    bus: String,
    role: String,
    fd: bool,
    node: u8,
    deadline_us: u64,
    serve: Option<u64>,
    quirk: String,
    master_cmd: Option<String>,
    scenario: String,
    law: Option<String>,
    cycles: u32,
    jitter_us: Option<f64>,
    json: bool,
}

fn conformance(a: ConformanceArgs) -> ExitCode {
    use armbus_sim::conformance::{check_drive, report, serve_drive, Check, Quirk};
    use std::time::Duration;
    let in_process = a.bus == "in-process";
    let checks: Result<Vec<Check>, String> = match a.role.as_str() {
        "drive" => {
            let Some(n) = armbus_protocol::NodeId::new(a.node) else {
                return fail("conformance", "--node must be 1..=31");
            };
            let Some(q) = Quirk::from_name(&a.quirk) else {
                return fail("conformance", format!("unknown drive quirk `{}`", a.quirk));
            };
            let deadline = Duration::from_micros(a.deadline_us);
            if in_process {
                let (mut drive_end, mut end) = armbus_sim::transport::pair();
                let secs = a.serve.unwrap_or(600);
                let server = std::thread::spawn(move || serve_drive(&mut drive_end, n, q, Duration::from_secs(secs)));
                let r = check_drive(&mut end, n, deadline);
                drop(end);
                let _ = server.join();
                r
            } else {
                let mut bus = match armbus_sim::transport::SocketCanBus::open(&a.bus, a.fd) {
                    Ok(b) => b,
                    Err(e) => return fail("conformance", format!("{}: {e}", a.bus)),
                };
                if let Some(secs) = a.serve {
                    return match serve_drive(&mut bus, n, q, Duration::from_secs(secs)) {
                        Ok(()) => ExitCode::SUCCESS,
                        Err(e) => fail("conformance", e),
                    };
                }
                check_drive(&mut bus, n, deadline)
            }
        }
        "master" => {
            use armbus_sim::conformance::master::{CommandMaster, InProcessMaster, PromptedMaster};
            use armbus_sim::conformance::{check_master, MasterCheckOptions, MasterQuirk};
            let Some(q) = MasterQuirk::from_name(&a.quirk) else {
                return fail("conformance", format!("unknown master quirk `{}`", a.quirk));
            };
            let mut o = MasterCheckOptions::r2();
            o.cycles = a.cycles;
            o.jitter_us = a.jitter_us;
            if in_process {
                let s = match armbus_sim::scenario::Scenario::load(&a.scenario) {
                    Ok(s) => s,
                    Err(e) => return fail("conformance", e),
                };
                let law = a.law.clone().unwrap_or_else(|| s.control.laws.first().cloned().unwrap_or_default());
                let (mut m, mut end) = InProcessMaster::new(s, &law, q);
                check_master(&mut end, &mut m, &o)
            } else {
                if q != MasterQuirk::None {
                    return fail(
                        "conformance",
                        "--quirk breaks the in-process master; on a SocketCAN bus give it to `armbus control --quirk`",
                    );
                }
                let mut bus = match armbus_sim::transport::SocketCanBus::open(&a.bus, a.fd) {
                    Ok(b) => b,
                    Err(e) => return fail("conformance", format!("{}: {e}", a.bus)),
                };
                match &a.master_cmd {
                    Some(cmd) => check_master(&mut bus, &mut CommandMaster::new(cmd), &o),
                    None => {
                        o.bring_up_timeout = Duration::from_secs(120);
                        check_master(&mut bus, &mut PromptedMaster, &o)
                    }
                }
            }
        }
        other => return fail("conformance", format!("role `{other}`: `drive` or `master`")),
    };
    match checks {
        Ok(checks) => {
            if a.json {
                println!("{}", serde_json::to_string_pretty(&checks).unwrap_or_default());
            } else {
                print!("{}", report(&checks));
            }
            if checks.iter().all(|c| c.pass) {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            }
        }
        Err(e) => fail("conformance", e),
    }
}

#[derive(Clone, Copy)]
struct Opts {
    substep_us: u32,
    hold_cycles: u8,
    quirk: armbus_sim::conformance::MasterQuirk,
}

#[derive(Clone, Copy, PartialEq)]
enum Role {
    Sim,
    Control,
}

#[allow(clippy::too_many_arguments)]
fn two_programs(
    role: Role,
    iface: &str,
    fd: bool,
    scenario: &str,
    law: Option<String>,
    out: Option<PathBuf>,
    realtime: bool,
    duration_s: Option<f64>,
    stats: Option<PathBuf>,
    opts: Opts,
) -> ExitCode {
    use armbus_sim::inspect::{arm, MAX_JOINTS};
    use armbus_sim::scenario::Scenario;
    use armbus_sim::twoproc::Pace;
    let what = if role == Role::Sim { "sim" } else { "control" };
    let mut s = match Scenario::load(scenario) {
        Ok(s) => s,
        Err(e) => return fail(what, e),
    };
    if let Some(d) = duration_s {
        if !(d.is_finite() && d > 0.0) {
            return fail(what, "--duration-s must be a positive number of seconds");
        }
        s.duration_s = d;
    }
    let law = law.unwrap_or_else(|| s.control.laws.first().cloned().unwrap_or_default());
    if !s.control.laws.contains(&law) && armbus_sim::scenario::law::<7>(&law).is_none() {
        return fail(what, format!("unknown law `{law}`"));
    }
    if s.bus.kind == "fd" && !fd {
        return fail(what, format!("scenario {} uses CAN FD frames: add --fd (and an FD interface, MTU 72)", s.name));
    }
    let chain = match arm(s.arm.urdf.as_deref(), s.arm.tip.as_deref(), &s.arm.fix) {
        Ok(c) => c,
        Err(e) => return fail(what, format!("arm: {e}")),
    };
    let pace = if realtime {
        Pace::Realtime(std::time::Duration::from_secs_f64(duration_s.unwrap_or(s.duration_s).max(0.0)))
    } else {
        Pace::Lockstep
    };
    let mut bus = match armbus_sim::transport::SocketCanBus::open(iface, fd) {
        Ok(b) => b,
        Err(e) => {
            return fail(what, format!("{iface}: {e} (does the interface exist and is it up? see docs/runtime.md)"))
        }
    };
    let n = chain.len();
    let t0 = std::time::Instant::now();
    let r = if role == Role::Sim {
        let out = out.unwrap_or_else(|| PathBuf::from("armbus-out"));
        armbus_sim::with_joints!(
            n,
            run_sim(&mut bus, &s, &chain, &law, &out, pace, opts),
            Err(format!("{n} joints: 1..={MAX_JOINTS} are supported"))
        )
    } else {
        armbus_sim::with_joints!(
            n,
            run_control(&mut bus, &s, &chain, &law, out.as_deref(), pace, stats.as_deref(), fd, opts),
            Err(format!("{n} joints: 1..={MAX_JOINTS} are supported"))
        )
    };
    match r {
        Ok(v) => {
            eprintln!("armbus {what}: {}/{law} on {iface} done in {:.2} s", s.name, t0.elapsed().as_secs_f64());
            if role == Role::Control {
                println!("{}", serde_json::to_string_pretty(&v).unwrap_or_default());
            }
            ExitCode::SUCCESS
        }
        Err(e) => fail(what, e),
    }
}

#[allow(clippy::too_many_arguments)]
fn run_sim<const N: usize>(
    bus: &mut armbus_sim::transport::SocketCanBus,
    s: &armbus_sim::scenario::Scenario,
    chain: &armbus_sim::urdf::Chain,
    law: &str,
    out: &std::path::Path,
    pace: armbus_sim::twoproc::Pace,
    opts: Opts,
) -> Result<serde_json::Value, String> {
    let o = armbus_sim::twoproc::SimOptions { max_step_s: f64::from(opts.substep_us.max(1)) * 1e-6 };
    armbus_sim::twoproc::simulate::<_, N>(bus, s, chain, law, out, pace, o)
}

#[allow(clippy::too_many_arguments)]
fn run_control<const N: usize>(
    bus: &mut armbus_sim::transport::SocketCanBus,
    s: &armbus_sim::scenario::Scenario,
    chain: &armbus_sim::urdf::Chain,
    law: &str,
    out: Option<&std::path::Path>,
    pace: armbus_sim::twoproc::Pace,
    stats: Option<&std::path::Path>,
    fd: bool,
    opts: Opts,
) -> Result<serde_json::Value, String> {
    let o = armbus_sim::twoproc::ControlOptions {
        stats: stats.map(Into::into),
        fd,
        hold_cycles: opts.hold_cycles,
        quirk: opts.quirk,
    };
    armbus_sim::twoproc::control::<_, N>(bus, s, chain, law, out, pace, &o)
}

fn run_demo<const N: usize>(
    s: &armbus_sim::scenario::Scenario,
    chain: &armbus_sim::urdf::Chain,
    law: &str,
    out: &std::path::Path,
    progress: bool,
) -> Result<serde_json::Value, String> {
    armbus_sim::demo::run::<N>(s, chain, law, out, progress)
}

fn decode(file: &str, bus: Bus, joints: usize, json: bool) -> ExitCode {
    use std::io::Read as _;
    let kind = match bus {
        Bus::Classic => BusKind::Classic,
        Bus::Fd => BusKind::Fd { brs: true },
    };
    let layout = if joints == 7 { Ok(Layout::r2(kind)) } else { Layout::uniform(kind, joints, -8) };
    let layout = match layout {
        Ok(l) => l,
        Err(e) => return fail("decode", e),
    };
    let mut text = String::new();
    let read = if file == "-" {
        std::io::stdin().read_to_string(&mut text).map(|_| ())
    } else {
        std::fs::read_to_string(file).map(|t| text = t)
    };
    if let Err(e) = read {
        return fail("decode", format!("{file}: {e}"));
    }
    if json {
        print!("{}", armbus_sim::decode::decode_log_json(&layout, &text));
        return ExitCode::SUCCESS;
    }
    let (out, n, bad) = armbus_sim::decode::decode_log(&layout, &text);
    print!("{out}");
    eprintln!("armbus decode: {n} frames, {bad} malformed or unreadable lines");
    ExitCode::SUCCESS
}
