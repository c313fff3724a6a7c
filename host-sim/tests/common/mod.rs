//! What the integration tests share: running the `armbus` binary, a scratch folder, a demo run's
//! `trajectory.csv` and `summary.json`.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

/// Runs `armbus` with `args`.
pub fn armbus(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_armbus")).args(args).output().unwrap()
}

/// An empty scratch folder of this test process, named by `tag`.
pub fn out_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("armbus-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// A run's `summary.json`.
pub fn summary(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// A `trajectory.csv`.
pub struct Csv {
    /// Column names.
    pub header: Vec<String>,
    /// Rows.
    pub rows: Vec<Vec<f64>>,
}

impl Csv {
    /// Reads the file.
    pub fn read(p: &Path) -> Self {
        let text = std::fs::read_to_string(p).unwrap();
        let mut lines = text.lines();
        let header = lines.next().unwrap().split(',').map(String::from).collect();
        let rows = lines.map(|l| l.split(',').map(|x| x.parse().unwrap()).collect()).collect();
        Self { header, rows }
    }

    /// Column `name`.
    pub fn col(&self, name: &str) -> Vec<f64> {
        let i = self.header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name}"));
        self.rows.iter().map(|r| r[i]).collect()
    }

    /// The value of column `name` at the first row at or after `t` s.
    pub fn at(&self, name: &str, t: f64) -> f64 {
        let ts = self.col("t");
        let k = ts.iter().position(|x| *x >= t - 1e-9).unwrap();
        self.col(name)[k]
    }

    /// How far the tool is at `t` from where it was at 0, m.
    pub fn tip_offset_m(&self, t: f64) -> f64 {
        ["x", "y", "z"].iter().map(|k| (self.at(k, t) - self.at(k, 0.0)).powi(2)).sum::<f64>().sqrt()
    }

    /// The largest |τ| of joint `j` (1-based) over the run, N·m.
    pub fn peak_torque_nm(&self, j: usize) -> f64 {
        self.col(&format!("tau{j}")).iter().fold(0.0f64, |m, x| m.max(x.abs()))
    }
}
