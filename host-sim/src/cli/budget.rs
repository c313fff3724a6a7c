//! `armbus budget`: what fits on the bus.

use std::process::ExitCode;

use armbus_protocol::timing::{budget, BitRates, BudgetConfig};

use super::{print_json, BusArg, DriveArgs};
use crate::reports::budget::{to_json, to_text};
use crate::Error;

/// Bus budget: each frame's bits and duration, load, worst-case response times, verdict.
#[derive(clap::Args)]
#[command(mut_arg("local_damping", |a| a.help(LOCAL_DAMPING_HELP)), mut_arg("profile", |a| a.help(PROFILE_HELP)))]
pub struct Args {
    /// Bus kind.
    #[arg(long, value_enum, default_value = "fd")]
    pub bus: BusArg,
    /// Nominal (arbitration) bit rate, bit/s.
    #[arg(long, default_value_t = 1_000_000)]
    pub nominal: u32,
    /// Data bit rate of CAN FD frames, bit/s.
    #[arg(long, default_value_t = 5_000_000)]
    pub data: u32,
    /// Turn the CAN FD bit-rate switch off.
    #[arg(long)]
    pub no_brs: bool,
    /// Number of joints (drives), 1..=31.
    #[arg(long, default_value_t = 7)]
    pub joints: usize,
    /// Control rate, Hz.
    #[arg(long, default_value_t = 1000)]
    pub rate_hz: u32,
    /// Time kept at the end of each period for the control law, µs.
    #[arg(long, default_value_t = 100)]
    pub compute_us: u32,
    /// Largest delay from SYNC reception to queueing the state reply, µs.
    #[arg(long, default_value_t = 50)]
    pub drive_latency_us: u32,
    /// Release jitter of the master's cycle frames, µs.
    #[arg(long, default_value_t = 10)]
    pub master_jitter_us: u32,
    /// Heartbeat period, ms.
    #[arg(long, default_value_t = 100)]
    pub heartbeat_ms: u32,
    /// Print JSON instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Exit with status 1 if the configuration does not fit.
    #[arg(long)]
    pub check: bool,
    /// The drives' protocol and the damping codes.
    #[command(flatten)]
    pub drive: DriveArgs,
}

/// `--local-damping`'s help.
const LOCAL_DAMPING_HELP: &str = "The cycle frames with each joint's damping code (drive-local damping, protocol §3.4)";

/// `--profile`'s help.
const PROFILE_HELP: &str =
    "The drives' protocol: `damiao` budgets one MIT command and one reply per motor (`--joints` \
    motors, 1..=15; `docs/damiao.md` §8); `cia402` budgets SYNC, RPDO1, TPDO1 and TPDO2 per drive and heartbeats on \
    classic CAN (`--joints` drives, 1..=15; with `--local-damping` the damping path's 8-byte RPDO1; `docs/cia402.md` \
    §8)";

impl Args {
    /// Prints the budget; exit 1 with `--check` when it does not fit.
    ///
    /// # Errors
    /// A configuration the timing model refuses.
    pub fn run(self) -> Result<ExitCode, Error> {
        let cfg = BudgetConfig {
            kind: self.bus.kind(!self.no_brs),
            joints: self.joints,
            rates: BitRates { nominal_bps: self.nominal, data_bps: self.data },
            rate_hz: self.rate_hz,
            compute_us: self.compute_us,
            drive_latency_us: self.drive_latency_us,
            master_jitter_us: self.master_jitter_us,
            heartbeat_ms: self.heartbeat_ms,
            local_damping: self.drive.local_damping,
            profile: self.drive.profile.budget_profile(),
        };
        self.drive.profile.check_budget(self.joints, self.bus == BusArg::Classic, self.drive.local_damping)?;
        use armbus_protocol::timing::budget::{MAX_DATA_BPS, MAX_NOMINAL_BPS, MAX_RATE_HZ, MIN_BIT_RATE_BPS};
        use armbus_protocol::Error as E;
        let b = budget(&cfg).map_err(|e| match e {
            E::OutOfRange { field: "rate_hz" } => Error::invalid(
                "--rate-hz",
                format!("{} Hz: 1..={MAX_RATE_HZ} Hz (a period of at least 50 µs)", self.rate_hz),
            ),
            E::OutOfRange { field: "nominal_bps" } => Error::invalid(
                "--nominal",
                format!("{} bit/s: {MIN_BIT_RATE_BPS}..={MAX_NOMINAL_BPS} bit/s", self.nominal),
            ),
            E::OutOfRange { field: "data_bps" } => {
                Error::invalid("--data", format!("{} bit/s: {MIN_BIT_RATE_BPS}..={MAX_DATA_BPS} bit/s", self.data))
            }
            E::OutOfRange { field: "heartbeat_ms" } => Error::invalid("--heartbeat-ms", "must be above 0"),
            E::BadLayout if self.drive.local_damping => Error::invalid(
                "--joints",
                format!("{}: 1..=20 on CAN FD, 1..=26 on classic with --local-damping", self.joints),
            ),
            E::BadLayout => Error::invalid("--joints", format!("{}: 1..=31", self.joints)),
            other => Error::invalid("configuration", other.to_string()),
        })?;
        if self.json {
            print_json(&to_json(&b));
        } else {
            print!("{}", to_text(&b));
        }
        Ok(super::verdict(!self.check || b.feasible))
    }
}
