//! The fault campaign on the native profile (`armbus faults`, `docs/faults.md`): every fault class
//! injected into `bus-fd-1khz` (Gauss law, 1 kHz, CAN FD on the timed in-process bus: the
//! firmware master, seven simulated drives, the arm), one run per class, by the one runner of
//! [`crate::runs::campaign`].

use armbus_firmware::runtime::{Diagnostics, Phase};
use armbus_protocol::{Layout, RawFrame};

use super::rig::{rig_for, Rig};
use crate::formats::faults::FaultSpec;
use crate::rig::assemble::builtin_chain;
use crate::rig::assemble::layout_for_kind;
use crate::runs::campaign::{
    self, bus_cases, count_states, lasting, spec, Campaign, CampaignRig, Case, Measured, Stage, ONSET_S, RUN_S,
};
use crate::runs::gravity::UnderGravity;
use crate::sim::plant::PlantError;
use crate::Error;

/// The scenario the campaign runs.
pub const SCENARIO: &str = "bus-fd-1khz";

/// The native profile's campaign.
#[derive(Debug, Clone, Copy, Default)]
pub struct NativeCampaign;

/// The campaign's cases: every class the issue lists.
pub fn cases() -> Vec<Case> {
    let c = Case::of;
    let mut all = bus_cases(1500);
    all.extend([
        c(
            "stale counter (drive 3 repeats its state)",
            vec![lasting(FaultSpec { node: Some(3), ..spec("stale") }, 0.5)],
        ),
        c("babbling node on 0x001", vec![lasting(FaultSpec { id: Some(0x001), ..spec("babble") }, 0.5)]),
        c("drive 4 goes silent", vec![FaultSpec { node: Some(4), ..spec("silent") }]),
        c("drive 2 fault (over-temperature)", vec![FaultSpec { node: Some(2), code: Some(6), ..spec("drive-fault") }]),
        c("drive 5 sensor reads NaN", vec![FaultSpec { node: Some(5), ..spec("sensor-nan") }]),
        c("drive 6 sensor reads ±1e6", vec![FaultSpec { node: Some(6), ..spec("sensor-extreme") }]),
        Case {
            start: Some([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
            ..c("singular configuration (elbow straight, 20 N push)", Vec::new())
        },
        Case { socketcan_only: true, ..c("error frames and bus-off", Vec::new()) },
    ]);
    all
}

/// A native rig, as the campaign's runner reads it.
pub struct CaseRig {
    rig: Rig<7>,
    /// The bus layout, to decode the cycle frames' torques.
    layout: Layout,
}

impl CampaignRig for CaseRig {
    // Every phase but operational commands the drives' safe state, which holds the arm.
    const HELD_WHEN_OFF: bool = true;
    type Inner = Rig<7>;
    fn inner(&self) -> &Rig<7> {
        &self.rig
    }
    fn inner_mut(&mut self) -> &mut Rig<7> {
        &mut self.rig
    }
    fn stage(&self) -> Stage {
        match self.rig.master.phase() {
            Phase::WaitBoot | Phase::Configure | Phase::Enable => Stage::BringUp,
            Phase::Operational => Stage::Operational,
            Phase::SafeStop => Stage::Stopping,
            Phase::Failed => Stage::Off,
        }
    }
    fn anomalies(&self) -> Vec<(u64, &'static str)> {
        let d: Diagnostics = self.rig.master.diagnostics();
        vec![
            (d.missing_replies, "missing reply"),
            (d.stale_replies, "stale reply"),
            (d.malformed_frames, "malformed frame"),
            (d.law_errors, "law error"),
            (d.drive_faults, "drive fault frame"),
        ]
    }
    fn torques(&self, f: &RawFrame, each: &mut dyn FnMut(f64)) {
        for (_, tau) in crate::formats::candump::cycle_torques(&self.layout, f) {
            each(tau);
        }
    }
    fn non_finite_commands(&self) -> u64 {
        self.rig.master.last_command().map_or(0, |c| c.torque_nm.iter().filter(|x| !x.is_finite()).count() as u64)
    }
    fn after_refusal(&mut self) -> Result<(), PlantError> {
        // Let the go-safe command reach the drives.
        for _ in 0..3 {
            self.rig.step()?;
        }
        Ok(())
    }
    fn drive_states(&self) -> String {
        count_states(self.rig.sim.drives.iter().map(|d| {
            if d.fault() == armbus_protocol::node::FaultCode::None {
                format!("{:?}", d.state())
            } else {
                format!("{:?} ({})", d.state(), d.fault().name())
            }
        }))
    }
    fn recovery(&self, _: &Measured, _: u64) -> String {
        if self.rig.master.phase() == Phase::Operational {
            format!("rode through ({} held states)", self.rig.master.diagnostics().held_states)
        } else {
            "safe stop; drives hold safe state until an operator reset (§6.2)".into()
        }
    }
}

impl Campaign for NativeCampaign {
    type Rig = CaseRig;
    fn cases(&self) -> Vec<Case> {
        cases()
    }
    fn rig(&self, case: &Case) -> Result<(CaseRig, u64), Error> {
        let s = campaign::scenario(&crate::profiles::CATALOG, SCENARIO, case)?;
        let chain = builtin_chain();
        let mut rig: Rig<7> = rig_for(&s, &chain, "gauss")?;
        let layout = layout_for_kind(7, armbus_protocol::BusKind::Fd { brs: true })?;
        rig.sim.recorder = None;
        rig.bus.log = Some(Vec::new());
        Ok((CaseRig { rig, layout }, s.period().clock_us()))
    }
    fn under_gravity(&self) -> UnderGravity {
        under_gravity()
    }
    fn write_doc(&self, path: &std::path::Path, table: &str, gravity_table: &str) -> Result<(), Error> {
        write_doc(path, table, gravity_table)
    }
}

/// Under gravity: the default arm has no brakes (SS2); with the master gone, issue 38 asks the
/// native drives to hold the tool within 10 mm for 10 s.
pub fn under_gravity() -> UnderGravity {
    UnderGravity::brakeless(Some(10.0))
}

/// Runs every case.
pub fn run_all() -> (Vec<Case>, Vec<Result<crate::runs::campaign::Outcome, Error>>) {
    crate::runs::campaign::run_all(&NativeCampaign)
}

/// Runs every case under gravity ([`crate::runs::gravity`]).
pub fn run_all_under_gravity() -> (Vec<Case>, Vec<Result<crate::runs::campaign::Outcome, Error>>) {
    crate::runs::gravity::run_all(&NativeCampaign)
}

/// Writes `docs/faults.md`: a header saying how the table was made, then the table, then the
/// campaign under gravity (`gravity_table`).
///
/// # Errors
/// The file cannot be written.
pub fn write_doc(path: &std::path::Path, table: &str, gravity_table: &str) -> Result<(), Error> {
    let text = format!(
        "# Fault campaign\n\n\
         Produced by `armbus faults --out docs/faults.md` (do not edit by hand; `tests/faults.rs` checks \
         that this file is what the command prints). Each row is one run of `bus-fd-1khz` (Gauss law, \
         1 kHz, CAN FD 1/5 Mbit/s on the timed in-process bus, firmware master, seven simulated drives, \
         the arm), the fault from {ONSET_S} s after the first operational cycle (0.5 s long for the \
         rate faults, the babbler and the stale counter; to the end for the others), {RUN_S} s in all. \
         Seeded (seed 20261213): the same table every time. Definitions in `host-sim/src/profiles/native/campaign.rs`; \
         the runtime's reactions in `docs/runtime.md`. The last column is the largest joint speed, as a \
         fraction of that joint's velocity limit, from the moment the master left operational to the \
         end: the drives' safe damping, sized by the master from the arm's inertia at the held pose \
         (`safe_damping = M_jj(q*) / 10 ms`, docs/runtime.md), holds the arm under the scenario's \
         20 N push (with the drives' old fixed 1 N·m·s/rad, five of the seven reached their velocity \
         limit after the stop).\n\n{table}\n{}",
        crate::runs::gravity::doc_section(SCENARIO, &under_gravity(), gravity_table)
    );
    std::fs::write(path, text).map_err(|e| Error::io(path, e))
}
