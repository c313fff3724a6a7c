//! The fault campaign on the Damiao profile (`armbus faults --profile damiao`,
//! `docs/faults-damiao.md`): the native campaign's fault classes ([`crate::runs::campaign`], whose runner runs these too) injected
//! into `openarm-fd` (the firmware's Damiao master, the eight simulated motors of the OpenArm arm,
//! the arm with gravity, MIT frames on CAN FD at 1/5 Mbit/s on the timed in-process bus at
//! 565 Hz), one run per class, with the motor's own over-temperature for the native drive fault.
//! The same columns as the native table.
//!
//! What differs from the native profile is the protocol's contract (`docs/damiao.md`): a reply
//! carries no CRC and no counter of its own, so a flipped bit in a reply reaches the master as a
//! valid value and a repeated reply is the same as a joint at rest; and the motors have no brake,
//! so a disabled joint carries the arm's weight on nothing.

use armbus_firmware::runtime::damiao::{DamiaoConfig, DamiaoDiagnostics, DamiaoPhase};
use armbus_protocol::damiao::mit::MitCommandRepr;
use armbus_protocol::damiao::motor::MitScale;
use armbus_protocol::damiao::special::SpecialCommand;

use armbus_protocol::RawFrame;

use crate::formats::faults::FaultSpec;
use crate::profiles::damiao::rig::{Damiao, DamiaoRig};
use crate::runs::campaign::{
    bus_cases, count_states, lasting, spec, Case, Measured, Outcome, PlayedCampaign, Stage, ONSET_S, RUN_S,
};
use crate::runs::gravity::UnderGravity;
use crate::Error;

/// The scenario the campaign runs.
pub const SCENARIO: &str = "openarm-fd";

/// The MOS temperature of the injected motor fault, °C: above the motor's own over-temperature
/// register (100 °C in the simulated motors) and the master's limit (80 °C).
pub const OVER_TEMPERATURE_C: f64 = 120.0;

/// The campaign's cases.
pub fn cases() -> Vec<Case> {
    let c = Case::of;
    let d = lasting;
    // 1.5 periods of 1 770 µs.
    let mut all = bus_cases(2655);
    all.extend([
        c("stale reply (motor 3 repeats its state)", vec![d(FaultSpec { node: Some(3), ..spec("stale") }, 0.5)]),
        c("babbling node on 0x000", vec![d(FaultSpec { id: Some(0x000), ..spec("babble") }, 0.5)]),
        c("motor 4 goes silent", vec![FaultSpec { node: Some(4), ..spec("silent") }]),
        Case { drive_fault: Some(1), ..c("motor 2 over-temperature (MOS 120 °C)", Vec::new()) },
        c("motor 5 sensor reads NaN", vec![FaultSpec { node: Some(5), ..spec("sensor-nan") }]),
        c("motor 6 sensor reads ±1e6", vec![FaultSpec { node: Some(6), ..spec("sensor-extreme") }]),
        Case {
            start: Some([0.0; 7]),
            ..c("singular configuration (q = 0: J1 and J3 on one axis), 10 N push", Vec::new())
        },
    ]);
    all
}

/// The Damiao profile's campaign.
#[derive(Debug, Clone, Copy, Default)]
pub struct DamiaoCampaign;

impl PlayedCampaign for DamiaoCampaign {
    type Profile = Damiao;
    /// Each motor's MIT scale, by its command identifier.
    type Decoder = Vec<(u16, MitScale)>;
    const SCENARIO: &'static str = SCENARIO;
    const CATALOG: &'static crate::formats::scenario::Catalog = &crate::profiles::CATALOG;
    // The motors have no brake: once disabled they do not hold the arm (`when_off`).
    const HELD_WHEN_OFF: bool = false;
    fn cases() -> Vec<Case> {
        cases()
    }
    fn under_gravity() -> UnderGravity {
        under_gravity()
    }
    fn write_doc(path: &std::path::Path, table: &str, gravity_table: &str) -> Result<(), Error> {
        write_doc(path, table, gravity_table)
    }
    fn decoder(rig: &DamiaoRig<7>) -> Self::Decoder {
        rig.sim.drives.iter().map(|m| (m.motor().ids.send, m.scale())).collect()
    }
    fn torque_nm(scales: &Self::Decoder, f: &RawFrame) -> Option<f64> {
        let (_, scale) = scales.iter().find(|(id, _)| u32::from(*id) == f.raw_id() && !f.is_extended())?;
        // Enable, disable and clear error share the identifier and carry no torque.
        if SpecialCommand::parse(f.payload()).is_some() {
            return None;
        }
        MitCommandRepr::parse(f.raw_id() as u16, f.payload()).ok().map(|c| c.decode::<f64>(scale).torque_nm)
    }
    fn stage(rig: &DamiaoRig<7>) -> Stage {
        match rig.master.phase() {
            DamiaoPhase::Configure { .. } | DamiaoPhase::Enable { .. } => Stage::BringUp,
            DamiaoPhase::Operational => Stage::Operational,
            DamiaoPhase::SafeStop { .. } => Stage::Stopping,
            DamiaoPhase::Stopped | DamiaoPhase::Failed => Stage::Off,
        }
    }
    fn drive_fault(rig: &mut DamiaoRig<7>, j: usize) {
        if let Some(m) = rig.sim.drives.get_mut(j) {
            m.set_temperatures_c(OVER_TEMPERATURE_C, 60.0);
        }
    }
    fn anomalies(rig: &DamiaoRig<7>) -> Vec<(u64, &'static str)> {
        let d: DamiaoDiagnostics = rig.master.diagnostics();
        vec![
            (u64::from(d.missing_replies), "missing reply"),
            (u64::from(d.duplicate_replies), "second reply in a cycle"),
            (u64::from(d.unexpected_frames), "unexpected frame"),
        ]
    }
    fn master_phase(rig: &DamiaoRig<7>) -> String {
        match rig.master.phase() {
            DamiaoPhase::SafeStop { .. } => "SafeStop".into(),
            p => format!("{p:?}"),
        }
    }
    fn drive_states(rig: &DamiaoRig<7>) -> String {
        count_states(rig.sim.drives.iter().map(|m| format!("{:?}", m.status())))
    }
    /// The stop's words: damping only, then disable, and how far the arm fell after it.
    fn recovery(rig: &DamiaoRig<7>, m: &Measured, period_us: u64) -> String {
        match (rig.master.phase(), m.when_off) {
            (DamiaoPhase::Operational, _) => {
                format!("rode through ({} missing replies held)", rig.master.diagnostics().missing_replies)
            }
            (DamiaoPhase::Failed, _) => "refused before enabling (nothing enabled)".into(),
            (_, Some(f)) => format!(
                "damping-only commands for {:.2} s, then disable: no brake holds the arm, which falls (largest \\|q̇\\|/limit after the disable {f:.2})",
                f64::from(DamiaoConfig::default().stop_cycles) * period_us as f64 * 1e-6
            ),
            (_, None) => "damping-only commands, then disable (docs/damiao.md §14)".into(),
        }
    }
}

/// Under gravity: the motors have no brake (SS2); with the master gone, what the motors allow
/// (measured).
pub fn under_gravity() -> UnderGravity {
    UnderGravity::brakeless(None)
}

/// Runs every case.
pub fn run_all() -> (Vec<Case>, Vec<Result<Outcome, Error>>) {
    crate::runs::campaign::run_all(&DamiaoCampaign)
}

/// Runs every case under gravity ([`crate::runs::gravity`]).
pub fn run_all_under_gravity() -> (Vec<Case>, Vec<Result<Outcome, Error>>) {
    crate::runs::gravity::run_all(&DamiaoCampaign)
}

/// Writes `docs/faults-damiao.md`: how the table was made, then the table.
///
/// # Errors
/// The file cannot be written.
pub fn write_doc(path: &std::path::Path, table: &str, gravity_table: &str) -> Result<(), Error> {
    let stop_s = f64::from(DamiaoConfig::default().stop_cycles) * 1770e-6;
    let text = format!(
        "# Fault campaign on the Damiao profile\n\n\
         Produced by `armbus faults --profile damiao --out docs/faults-damiao.md` (do not edit by hand; \
         `host-sim/tests/faults.rs` checks that this file is what the command prints). Each row is one run of \
         `{SCENARIO}` (Gauss law, 565 Hz, Damiao MIT frames on CAN FD at 1/5 Mbit/s on the timed in-process bus, \
         the firmware's Damiao master, the eight simulated motors of the OpenArm v1.0 arm: seven joints and the \
         gripper, the arm with gravity), the fault from {ONSET_S} s after the first operational cycle (0.5 s long \
         for the rate faults, the babbler and the stale reply; to the end for the others), {RUN_S} s in all. \
         Seeded (seed 20261213): the same table every time. The motor fault is the motor's own: its MOS \
         temperature set to {OVER_TEMPERATURE_C} °C, above its over-temperature register (100 °C) and the \
         master's limit (80 °C). Definitions in `host-sim/src/profiles/damiao/campaign.rs`; the master's reactions \
         in `docs/damiao.md` §14 and §17. The largest torque is decoded from the MIT commands on the bus (12-bit codes, \
         so none can be non-finite). The last column is the largest joint speed over its limit while the \
         master's stop commands damping only ({stop_s:.2} s); what follows its disable is in the recovery \
         column.\n\n{table}\n\
         What the rows say (docs/damiao.md §17):\n\n\
         - **The motors have no brake.** The stop is the issue's: damping-only commands (kp 0, τ 0, kd 0.4 of \
         KD_MAX) for {stop_s:.2} s, then disable. Under damping the arm sinks slowly (the joints stay below a \
         third of their speed limits in every row the bus still carries); once disabled, nothing holds it and \
         it falls (the simulated arm has no hard stops either, so it falls past its limits). On a real OpenArm \
         the arm must be supported, or the stop left in damping (`stop_cycles`).\n\
         - **A reply carries no CRC and no counter.** A reply that would stop (a fault status, a temperature at \
         the limit, a reading outside its joint's limits, at the frame's range end or farther than the joint's \
         speed allows) is taken as missing and stops only when the motor's next reply says the same: a bit \
         flipped past the CAN CRC is one reply, counted as a missing reply and ridden through (it stopped the \
         arm before: a speed's top bit at rest reads ±VMAX); one that leaves a plausible value is taken as it \
         is. A repeated reply is a joint at rest: not seen at all within the run. What armbus does against it \
         and what stays undetectable: docs/damiao.md §9 and §14.\n\
         - **A sensor at the end of the frame's range is no reading** (±1e6 reads as ±PMAX): taken as missing, \
         that motor's next command without gains (its own loop would act on the bad reading); two in a row stop \
         (a missing reply) and the master disables that motor at once instead of damping it (before this rule \
         that joint reached 13 times its speed limit under the stop). A NaN reading makes the motor fall silent \
         (no reply) and limp; the limp joint swings freely.\n\
         - **A babbler at the highest priority (0x000) starves the bus**: the stop's commands do not get through \
         either, the motors' own watchdog (TIMEOUT, 20 ms) disables them, and the arm falls.\n\
         - **One lost reply is held, two in a row stop** (`hold_cycles` = 1): with eight motors and two frames \
         each per cycle, a drop rate of 1 % stops the arm within 0.5 s.\n\n{}",
        crate::runs::gravity::doc_section(SCENARIO, &under_gravity(), gravity_table)
    );
    std::fs::write(path, text).map_err(|e| Error::io(path, e))
}
