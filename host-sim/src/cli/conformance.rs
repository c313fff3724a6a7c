//! `armbus conformance`: a drive or a master against `docs/protocol.md`, one PASS/FAIL line per
//! rule; `--serve` puts the simulated drive on a bus instead.

use crate::profiles::LoadScenario as _;
use std::process::ExitCode;
use std::time::Duration;

use armbus_protocol::NodeId;
use clap::ValueEnum;

use super::print_json;
use crate::bus::transport::SocketCanBus;
use crate::conformance::{
    parse_quirk as quirk, report, Check, CommandMaster, PromptedMaster, SteppedMaster, MAX_DEADLINE_US,
};
use crate::formats::scenario::Scenario;
use crate::profiles::cia402::conformance as cia402;
use crate::profiles::damiao::conformance as damiao;
use crate::profiles::native::conformance::{
    check_drive, check_master, check_sessions, plan, serve_drive, MasterCheckOptions, MasterQuirk, Quirk,
    VirtualDriveBus, VirtualMaster,
};
use crate::Error;

/// What is under test.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Role {
    /// A joint drive: the checker plays the master.
    Drive,
    /// A bus master: the checker plays every drive, in sessions (see `--master-cmd`).
    Master,
}

/// Protocol conformance of a drive or a master.
#[derive(clap::Args)]
pub struct Args {
    /// SocketCAN interface, or `in-process` (the simulated drive, or the firmware master, in this
    /// program on a virtual clock: verdicts that do not depend on the machine's load).
    #[arg(long)]
    pub bus: String,
    /// What is under test.
    #[arg(long, value_enum, default_value = "drive")]
    pub role: Role,
    /// Open a CAN FD socket (a master that cycles in CAN FD, on an FD interface).
    #[arg(long)]
    pub fd: bool,
    /// Node id of the drive (default 1); with `--profile damiao --serve`, the one motor to serve
    /// (default: all eight).
    #[arg(long)]
    pub node: Option<u8>,
    /// Deadline for a state reply and every other answer of the drive, µs (protocol §3.3:
    /// T − compute = 900 µs at 1 kHz); at most 20 000 (two of the checker's 10 ms periods).
    #[arg(long, default_value_t = 900)]
    pub deadline_us: u64,
    /// Serve the simulated drive on the interface for this many seconds instead of checking.
    #[arg(long)]
    pub serve: Option<u64>,
    /// Role drive on an interface that is not virtual (not `vcan*`): the motor under test is free
    /// to turn (the checker enables it and sends torques of up to 0.25 N·m, after lowering its
    /// torque limit to 0.5 N·m). Without it the checker refuses to run there.
    #[arg(long)]
    pub motor_free_to_turn: bool,
    /// A broken test double: with --serve or --bus in-process, the drive (none, no-boot-heartbeat,
    /// enables-from-safe-state, skips-replies, no-watchdog, accepts-bad-crc,
    /// accepts-refused-writes, ignores-estop, ignores-damping-max; or slow: conforming, answers
    /// 6 ms late); with --role master --bus in-process, the master (none, slow-clock, jitters,
    /// bad-crc, skips-counter, early-torque, holds-forever, ignores-faults, no-gain-check,
    /// exceeds-damping-max; with --profile damiao: ignores-scale, skips-watchdog,
    /// starves-in-bring-up, no-disable, double-command, ignores-faults, ignores-silence; with
    /// --profile cia402: skips-device-type, skips-heartbeat, skips-max-torque, skips-mode-readback,
    /// ignores-rated-torque, no-disable, drops-sync, double-command, long-rpdo, ignores-faults,
    /// ignores-silence, ignores-heartbeat).
    #[arg(long, default_value = "none")]
    pub quirk: String,
    /// Role master: the shell command that starts the master for each session (it is killed at
    /// the session's end), e.g. "armbus control --bus vcan0 --scenario S --realtime
    /// --duration-s 60". Without it the checker asks on the terminal.
    #[arg(long)]
    pub master_cmd: Option<String>,
    /// Role master, in-process: the master's scenario (built-in name or TOML file; with `--profile
    /// cia402` the default is `cia402-classic`).
    #[arg(long, default_value = "bus-fd-1khz")]
    pub scenario: String,
    /// Role master, in-process: the law (default: the scenario's first).
    #[arg(long)]
    pub law: Option<String>,
    /// Role master: operational cycles measured for the period and jitter.
    #[arg(long, default_value_t = 200)]
    pub cycles: u32,
    /// Role master: largest p99 |SYNC interval − T|, µs (default 10 % of T).
    #[arg(long)]
    pub jitter_us: Option<f64>,
    /// Role master: the `damping_max` the played drives keep, N·m·s/rad (0 < x ≤ 10 000): a
    /// master with drive-local damping must read it and clamp its codes at it (§3.4).
    #[arg(long, default_value_t = 20.0)]
    pub damping_max_nm_s_rad: f64,
    /// Print JSON instead of the report.
    #[arg(long)]
    pub json: bool,
    /// The drives' protocol. With `damiao` and `--serve`, the simulated Damiao motors of the OpenArm
    /// arm (send ids 1..=8, replies 0x11..=0x18; only motor `--node N` when given) on the
    /// interface, for other software to talk to (`docs/damiao.md`). With `cia402` and `--serve`, a
    /// simulated CiA 402 drive (node `--node N`, default 1; `docs/cia402.md`, its EDS from
    /// `armbus eds`).
    #[arg(long, value_enum, default_value = "armbus")]
    pub profile: super::ProfileArg,
}

fn open(iface: &str, fd: bool) -> Result<SocketCanBus, Error> {
    SocketCanBus::open(iface, fd).map_err(|e| Error::from(e).context(iface))
}

impl Args {
    /// The report (or JSON with `--json`), and the exit code: 1 on a failed rule.
    fn finish(&self, checks: &[Check]) -> ExitCode {
        if self.json {
            print_json(&checks);
        } else {
            print!("{}", report(checks));
        }
        super::verdict(checks.iter().all(|c| c.pass))
    }

    /// `--deadline-us` for a profile's drive checker: 1..=[`MAX_DEADLINE_US`].
    fn deadline(&self) -> Result<Duration, Error> {
        let deadline = Duration::from_micros(self.deadline_us);
        if deadline.is_zero() || deadline > Duration::from_micros(MAX_DEADLINE_US) {
            return Err(Error::invalid("--deadline-us", format!("must be 1..={MAX_DEADLINE_US} µs")));
        }
        Ok(deadline)
    }

    /// Refuses a drive check on an interface that is not virtual without `--motor-free-to-turn`;
    /// `what` says what the checker does to the motor.
    fn free_to_turn(&self, what: &str) -> Result<(), Error> {
        if self.bus.starts_with("vcan") || self.motor_free_to_turn {
            return Ok(());
        }
        Err(Error::invalid(
            "--bus",
            format!("{} is not a virtual interface: {what}, then pass --motor-free-to-turn", self.bus),
        ))
    }

    /// A profile whose master checks run in process only.
    fn master_in_process(in_process: bool, profile: &str, flag: &str) -> Result<(), Error> {
        if in_process {
            return Ok(());
        }
        Err(Error::invalid(
            "--bus",
            format!(
                "the {profile} master checks run the firmware's master in process, on a virtual clock (--bus {flag}); \
                 a master on a SocketCAN bus is not checked on this profile yet"
            ),
        ))
    }

    /// `--profile damiao`: serves the simulated motors, or checks one motor (`--role drive`).
    /// `--profile damiao --role drive --node N`: the bench-safe checks of one motor of the OpenArm
    /// bus (its ids and type from the OpenArm table).
    fn check_damiao(&self, in_process: bool) -> Result<ExitCode, Error> {
        if self.role == Role::Master {
            Self::master_in_process(in_process, "Damiao", "virtual")?;
            let q: damiao::DamiaoMasterQuirk = quirk(&self.quirk, "damiao master")?;
            let (classic, fd) = (Scenario::load("openarm-classic")?, Scenario::load("openarm-fd")?);
            let chain = crate::rig::assemble::builtin_arm("openarm", None, &[])?;
            let mut make = |period_us: u64| -> Result<Box<dyn damiao::DamiaoMasterPort>, Error> {
                let s = if u64::from(fd.control.period_us) == period_us { &fd } else { &classic };
                let m = crate::profiles::damiao::rig::damiao_master_for::<7>(s, &chain, "gauss", 1.0, true)?;
                Ok(Box::new(damiao::Quirked::new(m, q)))
            };
            let checks = damiao::check_damiao_master(&mut make)?;
            // The report whatever `--json` says (as it has always been on this profile).
            print!("{}", report(&checks));
            return Ok(super::verdict(checks.iter().all(|c| c.pass)));
        }
        let k = usize::from(self.node.unwrap_or(1));
        let all = armbus_protocol::damiao::OPENARM_V10;
        let motor =
            *all.get(k.wrapping_sub(1)).ok_or_else(|| Error::invalid("--node", "the OpenArm bus has motors 1..=8"))?;
        let deadline = self.deadline()?;
        let checks = if in_process {
            damiao::check_motor(&mut damiao::VirtualMotorBus::new(&all), motor, deadline)?
        } else {
            self.free_to_turn(
                "the checker enables the motor (damping only, kd 0.2 N·m·s/rad); make sure it is free to turn",
            )?;
            let mut bus = open(&self.bus, self.fd)?;
            damiao::check_motor(&mut bus, motor, deadline)?
        };
        Ok(self.finish(&checks))
    }

    fn serve_damiao(&self, in_process: bool) -> Result<ExitCode, Error> {
        let Some(secs) = self.serve else {
            return self.check_damiao(in_process);
        };
        if in_process {
            return Err(Error::invalid("--bus", "--serve needs a SocketCAN interface"));
        }
        let all = armbus_protocol::damiao::OPENARM_V10;
        let motors: Vec<_> = match self.node {
            Some(k) => vec![*all
                .get(usize::from(k).wrapping_sub(1))
                .ok_or_else(|| Error::invalid("--node", "the OpenArm bus has motors 1..=8"))?],
            None => all.to_vec(),
        };
        let mut bus = open(&self.bus, self.fd)?;
        damiao::serve_damiao(&mut bus, &motors, Duration::from_secs(secs))?;
        Ok(ExitCode::SUCCESS)
    }

    /// `--profile cia402`: `--serve SECONDS` puts a simulated CiA 402 drive (node `--node N`,
    /// default 1) on the interface; `--role drive --node N` runs the bench-safe checks of one drive
    /// (`docs/cia402.md` §15), on an interface or against a simulated drive in process.
    fn serve_cia402(&self, in_process: bool) -> Result<ExitCode, Error> {
        let n = self.node.unwrap_or(1);
        if !(1..=armbus_protocol::canopen::MAX_NODE).contains(&n) {
            return Err(Error::invalid("--node", format!("{n}: a CANopen node id is 1..=127")));
        }
        if self.fd {
            return Err(Error::invalid("--fd", "CANopen (CiA 301) runs on classic CAN"));
        }
        if self.role == Role::Master {
            return self.check_cia402_master(in_process);
        }
        let Some(secs) = self.serve else {
            let deadline = self.deadline()?;
            let checks = if in_process {
                cia402::check_cia402_drive(&mut cia402::VirtualCia402Bus::new(&[n]), n, deadline)?
            } else {
                self.free_to_turn(
                    "the checker enables the drive in CST at target torque 0 with its max torque lowered to 10 per \
                     mille; make sure its motor is free to turn",
                )?;
                let mut bus = open(&self.bus, false)?;
                cia402::check_cia402_drive(&mut bus, n, deadline)?
            };
            return Ok(self.finish(&checks));
        };
        if in_process {
            return Err(Error::invalid("--bus", "--serve needs a SocketCAN interface"));
        }
        let mut bus = open(&self.bus, false)?;
        let options =
            crate::profiles::cia402::drive::Cia402Options { boot_us: cia402::SERVED_BOOT_US, ..Default::default() };
        cia402::serve_cia402(&mut bus, &[n], options, Duration::from_secs(secs))?;
        Ok(ExitCode::SUCCESS)
    }

    /// `--profile cia402 --role master --bus in-process`: the firmware's CiA 402 master of
    /// `--scenario` (default `cia402-classic`), broken by `--quirk` or not, against seven played
    /// drives on a virtual clock (`docs/cia402.md` §16).
    fn check_cia402_master(&self, in_process: bool) -> Result<ExitCode, Error> {
        use cia402::{check_cia402_master, Bench, Cia402MasterQuirk, Quirked, CHECK_DRIVES};
        Self::master_in_process(in_process, "CiA 402", "in-process")?;
        let q: Cia402MasterQuirk = quirk(&self.quirk, "cia402 master")?;
        // The native profile's default scenario stands for "not given".
        let name = if self.scenario == "bus-fd-1khz" { "cia402-classic" } else { self.scenario.as_str() };
        let s = Scenario::load(name)?;
        if s.bus.profile != "cia402" {
            return Err(Error::invalid("--scenario", format!("{name} is not on the cia402 profile ([bus] profile)")));
        }
        let law = self.law.clone().unwrap_or_else(|| s.control.laws.first().cloned().unwrap_or_default());
        let chain = super::scenario_arm(&s)?;
        let start = s.start::<CHECK_DRIVES>()?;
        let bench = Bench {
            period_us: u64::from(s.control.period_us),
            rated_mnm: crate::profiles::cia402::rig::rated_mnm::<CHECK_DRIVES>(&s)?,
            pose_rad: core::array::from_fn(|j| start[j]),
        };
        let mut make = || -> Result<Box<dyn SteppedMaster>, Error> {
            let m = crate::profiles::cia402::rig::cia402_master_holding::<CHECK_DRIVES>(&s, &chain, &law, 1.0, true)?;
            Ok(Box::new(Quirked::new(m, q)))
        };
        let checks = check_cia402_master(&bench, &mut make)?;
        Ok(self.finish(&checks))
    }

    /// Runs the checks (exit 1 on a failed rule), or serves the simulated drive.
    ///
    /// # Errors
    /// Bad arguments, the interface, or a check that could not run.
    pub fn run(self) -> Result<ExitCode, Error> {
        let in_process = self.bus == "in-process";
        if self.profile == super::ProfileArg::Damiao {
            return self.serve_damiao(in_process);
        }
        if self.profile == super::ProfileArg::Cia402 {
            return self.serve_cia402(in_process);
        }
        let checks: Vec<Check> = match self.role {
            Role::Drive => {
                let n =
                    NodeId::new(self.node.unwrap_or(1)).ok_or_else(|| Error::invalid("--node", "must be 1..=31"))?;
                let q: Quirk = quirk(&self.quirk, "drive")?;
                let deadline = Duration::from_micros(self.deadline_us);
                if in_process {
                    // The simulated drive on a virtual clock: the verdicts do not depend on the load.
                    check_drive(&mut VirtualDriveBus::new(n, q), n, deadline)?
                } else {
                    if self.serve.is_none() {
                        self.free_to_turn(
                            "the checker enables the drive and sends torques; make sure its motor is free to turn",
                        )?;
                    }
                    let mut bus = open(&self.bus, self.fd)?;
                    if let Some(secs) = self.serve {
                        serve_drive(&mut bus, n, q, Duration::from_secs(secs))?;
                        return Ok(ExitCode::SUCCESS);
                    }
                    eprint!("{}", plan(n));
                    check_drive(&mut bus, n, deadline)?
                }
            }
            Role::Master => {
                let q: MasterQuirk = quirk(&self.quirk, "master")?;
                let mut o = MasterCheckOptions::r2();
                o.cycles = self.cycles;
                o.jitter_us = self.jitter_us;
                let d = self.damping_max_nm_s_rad;
                if !(d.is_finite() && d > 0.0 && d <= 1.0e4) {
                    return Err(Error::invalid("--damping-max-nm-s-rad", format!("{d}: must be in (0, 10000]")));
                }
                o.damping_max_nm_s_rad = d;
                if in_process {
                    let s = Scenario::load(&self.scenario)?;
                    let law = self.law.clone().unwrap_or_else(|| s.control.laws.first().cloned().unwrap_or_default());
                    check_sessions(&mut VirtualMaster::new(s, &law, q.tamper())?, &o)?
                } else {
                    if q != MasterQuirk::None {
                        return Err(Error::invalid(
                            "--quirk",
                            "breaks the in-process master; on a SocketCAN bus give it to `armbus control --quirk`",
                        ));
                    }
                    let mut bus = open(&self.bus, self.fd)?;
                    eprint!("{}", crate::profiles::native::conformance::master::plan(&o));
                    match &self.master_cmd {
                        Some(cmd) => check_master(&mut bus, &mut CommandMaster::new(cmd), &o)?,
                        None => {
                            o.bring_up_timeout = Duration::from_secs(120);
                            check_master(&mut bus, &mut PromptedMaster, &o)?
                        }
                    }
                }
            }
        };
        Ok(self.finish(&checks))
    }
}
