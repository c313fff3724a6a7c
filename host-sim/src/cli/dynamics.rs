//! `armbus dynamics`: kinematics and dynamics of an arm at one state.

use std::path::PathBuf;
use std::process::ExitCode;

use super::print_json;
use crate::reports::inspect::{dynamics_report, dynamics_text, parse_list};
use crate::rig::assemble::arm;
use crate::Error;

/// Kinematics and dynamics of an arm at one state: tip pose, M, C q̇, g, J, J̇q̇, Λ.
#[derive(clap::Args)]
pub struct Args {
    /// URDF file (default: the built-in arm, `r2_arm.urdf`).
    #[arg(long)]
    pub urdf: Option<PathBuf>,
    /// Tip frame (a link of the URDF); needed when the tree branches.
    #[arg(long)]
    pub tip: Option<String>,
    /// Freeze this movable joint at 0 (repeatable), e.g. the fingers of a hand.
    #[arg(long = "fix")]
    pub fix: Vec<String>,
    /// Joint positions, rad: v1,...,vN.
    #[arg(long, allow_hyphen_values = true)]
    pub q: String,
    /// Joint speeds, rad/s: v1,...,vN (default 0).
    #[arg(long, allow_hyphen_values = true)]
    pub qd: Option<String>,
    /// Gravity, m/s²: gx,gy,gz (default 0,0,-9.81).
    #[arg(long, allow_hyphen_values = true)]
    pub gravity: Option<String>,
    /// Print JSON (stable keys) instead of text.
    #[arg(long)]
    pub json: bool,
}

impl Args {
    /// Prints the report.
    ///
    /// # Errors
    /// The URDF, or a list with the wrong number of values.
    pub fn run(self) -> Result<ExitCode, Error> {
        let chain = arm(self.urdf.as_deref(), self.tip.as_deref(), &self.fix)?;
        let n = chain.len();
        let q = parse_list(&self.q, "--q")?;
        if q.len() != n {
            return Err(Error::invalid(
                "--q",
                format!("{} values, the arm has {n} joints ({})", q.len(), chain.joint_names.join(", ")),
            ));
        }
        let qd = match self.qd.as_deref() {
            None => vec![0.0; n],
            Some(s) => {
                let v = parse_list(s, "--qd")?;
                if v.len() != n {
                    return Err(Error::invalid("--qd", format!("{} values, the arm has {n} joints", v.len())));
                }
                v
            }
        };
        let gravity = match self.gravity.as_deref() {
            None => nalgebra::Vector3::new(0.0, 0.0, -9.81),
            Some(s) => match parse_list(s, "--gravity")?[..] {
                [x, y, z] => nalgebra::Vector3::new(x, y, z),
                _ => return Err(Error::invalid("--gravity", "takes three values gx,gy,gz")),
            },
        };
        let r = crate::with_joints!(n, dynamics_report(&chain, gravity, &q, &qd), Err(Error::Joints(n)))?;
        if self.json {
            print_json(&r);
        } else {
            print!("{}", dynamics_text(&r));
        }
        Ok(ExitCode::SUCCESS)
    }
}
