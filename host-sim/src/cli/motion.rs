//! `armbus motion`: plans one move with the firmware's reference generator
//! (`armbus_firmware::motion::sync::plan_synchronised`, the function the master runs) and prints
//! its duration and phases; `--csv` samples it, `--json` gives both with stable keys.

use std::fmt::Write as _;
use std::process::ExitCode;

use armbus_firmware::motion::profile::{Limits, PlanError, Profile, State, PHASES};
use armbus_firmware::motion::sync::{plan_synchronised, AxisTarget, SyncError};
use serde::Serialize;

use super::print_json;
use crate::reports::inspect::parse_list;
use crate::Error;

/// The most samples `--csv` or `--json` writes (duration / period).
const MAX_SAMPLES: f64 = 10_000_000.0;

/// Plans one jerk-limited move (one or more synchronised axes) and prints its duration and phases.
#[derive(clap::Args)]
pub struct Args {
    /// Target position per axis: p1,...,pN (the number of values is the number of axes).
    #[arg(long, allow_hyphen_values = true)]
    pub target: String,
    /// Start position per axis (default 0).
    #[arg(long, allow_hyphen_values = true)]
    pub position: Option<String>,
    /// Start velocity per axis, per s (default 0).
    #[arg(long, allow_hyphen_values = true)]
    pub velocity: Option<String>,
    /// Start acceleration per axis, per s² (default 0).
    #[arg(long, allow_hyphen_values = true)]
    pub acceleration: Option<String>,
    /// Target velocity per axis, per s (default 0: arrive at rest).
    #[arg(long, allow_hyphen_values = true)]
    pub target_velocity: Option<String>,
    /// Velocity limit: one value for every axis, or one per axis.
    #[arg(long, default_value = "0.25")]
    pub max_velocity: String,
    /// Acceleration limit: one value, or one per axis.
    #[arg(long, default_value = "1")]
    pub max_acceleration: String,
    /// Jerk limit: one value, or one per axis.
    #[arg(long, default_value = "10")]
    pub max_jerk: String,
    /// Print the samples as CSV (t_s, then position, velocity, acceleration, jerk of each axis).
    #[arg(long, conflicts_with = "json")]
    pub csv: bool,
    /// Print JSON: `duration_s`, `axes[]` (`duration_s`, `phases`, start, target, limits), `samples`.
    #[arg(long)]
    pub json: bool,
    /// Sampling period of `--csv` and `--json`, s.
    #[arg(long, default_value_t = 0.001, allow_negative_numbers = true)]
    pub period_s: f64,
}

/// One phase in the JSON.
#[derive(Serialize)]
struct PhaseJson {
    jerk: f64,
    duration_s: f64,
}

/// One axis in the JSON.
#[derive(Serialize)]
struct AxisJson {
    duration_s: f64,
    phases: Vec<PhaseJson>,
    start: [f64; 3],
    target: [f64; 2],
    limits: [f64; 3],
}

/// One sample in the JSON: per axis.
#[derive(Serialize)]
struct SampleJson {
    t_s: f64,
    position: Vec<f64>,
    velocity: Vec<f64>,
    acceleration: Vec<f64>,
    jerk: Vec<f64>,
}

/// The JSON report.
#[derive(Serialize)]
struct Report {
    duration_s: f64,
    axes: Vec<AxisJson>,
    samples: Vec<SampleJson>,
}

/// A list of `n` values from `flag`: `None` → `default`; one value → repeated.
fn per_axis(s: Option<&str>, flag: &str, n: usize, default: f64) -> Result<Vec<f64>, Error> {
    let Some(s) = s else { return Ok(vec![default; n]) };
    let v = parse_list(s, flag)?;
    match v.len() {
        1 => Ok(vec![v[0]; n]),
        k if k == n => Ok(v),
        k => Err(Error::invalid(flag, format!("{k} values: one, or one per axis ({n}, as --target)"))),
    }
}

/// What a refused plan means, with the flag to change.
fn plan_error(axis: usize, e: PlanError) -> Error {
    let (flag, why) = match e {
        PlanError::NotFinite => ("input", "a value is not finite"),
        PlanError::LimitsNotPositive => ("--max-velocity/--max-acceleration/--max-jerk", "limits must be above 0"),
        PlanError::StateBeyondLimits => (
            "--velocity/--acceleration",
            "the start cannot be kept within the limits (|v0| > v_max, |a0| > a_max or \
             |v0 + a0|a0|/(2 j_max)| > v_max)",
        ),
        PlanError::TargetVelocityBeyondLimit => ("--target-velocity", "above the velocity limit"),
    };
    Error::invalid(flag, format!("axis {}: {why}", axis + 1))
}

impl Args {
    /// Plans and prints the move.
    ///
    /// # Errors
    /// A flag with a bad value or the wrong number of values, or a move the generator refuses.
    pub fn run(self) -> Result<ExitCode, Error> {
        let target = parse_list(&self.target, "--target")?;
        let n = target.len();
        let p0 = per_axis(self.position.as_deref(), "--position", n, 0.0)?;
        let v0 = per_axis(self.velocity.as_deref(), "--velocity", n, 0.0)?;
        let a0 = per_axis(self.acceleration.as_deref(), "--acceleration", n, 0.0)?;
        let vf = per_axis(self.target_velocity.as_deref(), "--target-velocity", n, 0.0)?;
        let vm = per_axis(Some(&self.max_velocity), "--max-velocity", n, 0.0)?;
        let am = per_axis(Some(&self.max_acceleration), "--max-acceleration", n, 0.0)?;
        let jm = per_axis(Some(&self.max_jerk), "--max-jerk", n, 0.0)?;
        let starts: Vec<_> = (0..n).map(|i| State { position: p0[i], velocity: v0[i], acceleration: a0[i] }).collect();
        let targets: Vec<_> = (0..n).map(|i| AxisTarget { position: target[i], velocity: vf[i] }).collect();
        let limits: Vec<_> = (0..n).map(|i| Limits { velocity: vm[i], acceleration: am[i], jerk: jm[i] }).collect();
        let mut profiles = vec![Profile::rest(0.0); n];
        let duration = plan_synchronised(&starts, &targets, &limits, &mut profiles).map_err(|e| match e {
            SyncError::Axis { axis, error } => plan_error(axis, error),
            SyncError::Lengths => Error::invalid("--target", "the lists differ in length"),
        })?;
        let sampled = self.csv || self.json;
        if sampled && !(self.period_s.is_finite() && self.period_s > 0.0) {
            return Err(Error::invalid("--period-s", format!("{}: must be above 0", self.period_s)));
        }
        if sampled && duration / self.period_s > MAX_SAMPLES {
            return Err(Error::invalid(
                "--period-s",
                format!("{} s over a {duration:.6} s move: more than {MAX_SAMPLES:e} samples", self.period_s),
            ));
        }
        let times = if sampled { sample_times(duration, self.period_s) } else { Vec::new() };
        if self.csv {
            print!("{}", csv(&profiles, &times));
        } else if self.json {
            let axes = profiles
                .iter()
                .zip(starts.iter().zip(&targets).zip(&limits))
                .map(|(p, ((s, t), l))| AxisJson {
                    duration_s: p.duration_s(),
                    phases: p
                        .phases()
                        .iter()
                        .map(|ph| PhaseJson { jerk: ph.jerk, duration_s: ph.duration_s })
                        .collect(),
                    start: [s.position, s.velocity, s.acceleration],
                    target: [t.position, t.velocity],
                    limits: [l.velocity, l.acceleration, l.jerk],
                })
                .collect();
            let samples = times
                .iter()
                .map(|&t| {
                    let s: Vec<_> = profiles.iter().map(|p| p.at(t)).collect();
                    SampleJson {
                        t_s: t,
                        position: s.iter().map(|x| x.position).collect(),
                        velocity: s.iter().map(|x| x.velocity).collect(),
                        acceleration: s.iter().map(|x| x.acceleration).collect(),
                        jerk: s.iter().map(|x| x.jerk).collect(),
                    }
                })
                .collect();
            print_json(&Report { duration_s: duration, axes, samples });
        } else {
            print!("{}", text(&profiles, duration));
        }
        Ok(ExitCode::SUCCESS)
    }
}

/// The duration and each axis's phases.
fn text(profiles: &[Profile<f64>], duration: f64) -> String {
    let n = profiles.len();
    let mut s = format!("duration {duration:.9} s ({n} {})\n", if n == 1 { "axis" } else { "axes" });
    for (i, p) in profiles.iter().enumerate() {
        let _ = writeln!(s, "axis {}: {:.9} s", i + 1, p.duration_s());
        for (k, ph) in p.phases().iter().enumerate() {
            let _ = writeln!(s, "  phase {}: jerk {:+.6}  for {:.9} s", k + 1, ph.jerk, ph.duration_s);
        }
    }
    debug_assert!(profiles.iter().all(|p| p.phases().len() == PHASES));
    s
}

/// Every `period_s` from 0, and the end.
fn sample_times(duration_s: f64, period_s: f64) -> Vec<f64> {
    let count = (duration_s / period_s).floor() as usize;
    let mut t: Vec<f64> = (0..=count).map(|k| k as f64 * period_s).collect();
    if t.last().is_some_and(|&last| last < duration_s) {
        t.push(duration_s);
    }
    t
}

/// The samples at `times` as CSV.
fn csv(profiles: &[Profile<f64>], times: &[f64]) -> String {
    let mut s = String::from("t_s");
    for i in 1..=profiles.len() {
        let _ = write!(s, ",position_{i},velocity_{i},acceleration_{i},jerk_{i}");
    }
    s.push('\n');
    for &t in times {
        let _ = write!(s, "{t:.6}");
        for p in profiles {
            let x = p.at(t);
            let _ = write!(s, ",{:.9},{:.9},{:.9},{:.6}", x.position, x.velocity, x.acceleration, x.jerk);
        }
        s.push('\n');
    }
    s
}
