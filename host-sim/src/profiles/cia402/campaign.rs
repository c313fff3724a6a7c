//! The fault campaign on the CiA 402 profile (`armbus faults --profile cia402`, `docs/faults-cia402.md`):
//! the native campaign's fault classes ([`crate::runs::campaign`], whose runner runs these too) injected into `cia402-classic` (the
//! firmware's CiA 402 master, seven simulated CiA 402 drives, the arm, CANopen on the timed
//! in-process bus at 288 Hz), one run per class, with the CiA 402 drive's own fault (an EMCY and
//! the statusword's fault bit) for the native drive fault. The same columns as the native table.
//!
//! What differs from the native profile is the protocol's contract (`docs/cia402.md` §5): PDOs
//! carry no CRC and no counter beyond the SYNC's, so a flipped bit in a TPDO reaches the master as
//! a valid value and a repeated TPDO2 is the same as a joint at rest. The master catches what
//! changes the statusword, leaves a joint's limits or jumps further than its speed allows; the
//! rest it cannot see, and the table says so.

use armbus_firmware::runtime::cia402::{Cia402Diagnostics, Cia402Phase};
use armbus_protocol::canopen::{CobId, Function};
use armbus_protocol::RawFrame;

use crate::formats::faults::FaultSpec;
use crate::profiles::cia402::rig::{Cia402, Cia402Rig};
use crate::runs::campaign::{
    bus_cases, count_states, lasting, spec, Case, Measured, Outcome, PlayedCampaign, Stage, ONSET_S, RUN_S,
};
use crate::runs::gravity::UnderGravity;
use crate::Error;

/// The scenario the campaign runs.
pub const SCENARIO: &str = "cia402-classic";

/// The EMCY code of the injected drive fault: excess temperature of the device (CiA 301 Table 21).
pub const DRIVE_FAULT_CODE: u16 = armbus_protocol::canopen::emcy::code::OVER_TEMPERATURE;

/// The campaign's cases.
pub fn cases() -> Vec<Case> {
    let c = Case::of;
    let d = lasting;
    // 1.5 periods of 3 472 µs.
    let mut all = bus_cases(5208);
    all.extend([
        c("stale TPDO2 (drive 3 repeats its position)", vec![d(FaultSpec { node: Some(3), ..spec("stale") }, 0.5)]),
        c("babbling node on 0x001", vec![d(FaultSpec { id: Some(0x001), ..spec("babble") }, 0.5)]),
        c("drive 4 goes silent", vec![FaultSpec { node: Some(4), ..spec("silent") }]),
        Case { drive_fault: Some(1), ..c("drive 2 fault (EMCY 0x4210, over-temperature)", Vec::new()) },
        c("drive 5 sensor reads NaN", vec![FaultSpec { node: Some(5), ..spec("sensor-nan") }]),
        c("drive 6 sensor reads ±1e6", vec![FaultSpec { node: Some(6), ..spec("sensor-extreme") }]),
        Case { start: Some([0.0; 7]), ..c("singular configuration (elbow straight, 10 N push)", Vec::new()) },
    ]);
    all
}

/// The CiA 402 profile's campaign.
#[derive(Debug, Clone, Copy, Default)]
pub struct Cia402Campaign;

impl PlayedCampaign for Cia402Campaign {
    type Profile = Cia402;
    /// Each drive's rated torque (0x6076), N·m, by node − 1.
    type Decoder = Vec<f64>;
    const SCENARIO: &'static str = SCENARIO;
    const CATALOG: &'static crate::formats::scenario::Catalog = &crate::profiles::CATALOG;
    // The simulated joints' brakes hold a joint once its drive is off: that is still the stop.
    const HELD_WHEN_OFF: bool = true;
    fn cases() -> Vec<Case> {
        cases()
    }
    fn under_gravity() -> UnderGravity {
        under_gravity()
    }
    fn write_doc(path: &std::path::Path, table: &str, gravity_table: &str) -> Result<(), Error> {
        write_doc(path, table, gravity_table)
    }
    fn decoder(rig: &Cia402Rig<7>) -> Self::Decoder {
        rig.master.drives().iter().map(|d| f64::from(d.rated_torque_mnm) * 1e-3).collect()
    }
    fn torque_nm(rated_nm: &Self::Decoder, f: &RawFrame) -> Option<f64> {
        // RPDO1's target torque, per mille of the drive's rated torque.
        let c = CobId::classify(f.raw_id() as u16)?;
        if c.function != Function::Rpdo(1) || f.is_extended() {
            return None;
        }
        let (b, r) = (f.payload().get(2..4)?, rated_nm.get(usize::from(c.node).wrapping_sub(1))?);
        Some(f64::from(i16::from_le_bytes([b[0], b[1]])) * r * 1e-3)
    }
    fn stage(rig: &Cia402Rig<7>) -> Stage {
        match rig.master.phase() {
            Cia402Phase::WaitBoot { .. } | Cia402Phase::Configure { .. } | Cia402Phase::Enable { .. } => Stage::BringUp,
            Cia402Phase::Operational => Stage::Operational,
            Cia402Phase::SafeStop { .. } => Stage::Stopping,
            _ => Stage::Off,
        }
    }
    fn drive_fault(rig: &mut Cia402Rig<7>, j: usize) {
        if let Some(d) = rig.sim.drives.get_mut(j) {
            d.fault(DRIVE_FAULT_CODE);
        }
    }
    fn anomalies(rig: &Cia402Rig<7>) -> Vec<(u64, &'static str)> {
        let d: Cia402Diagnostics = rig.master.diagnostics();
        vec![
            (u64::from(d.missing_tpdos), "missing TPDO"),
            (u64::from(d.emcy_frames), "EMCY"),
            (u64::from(d.unexpected_frames), "unexpected frame"),
        ]
    }
    fn master_phase(rig: &Cia402Rig<7>) -> String {
        match rig.master.phase() {
            Cia402Phase::SafeStop { .. } => "SafeStop".into(),
            p => format!("{p:?}"),
        }
    }
    fn drive_states(rig: &Cia402Rig<7>) -> String {
        count_states(rig.sim.drives.iter().map(|d| format!("{:?}", d.state())))
    }
    /// The stop's words: a quick stop, then disable voltage.
    fn recovery(rig: &Cia402Rig<7>, _: &Measured, _: u64) -> String {
        match rig.master.phase() {
            Cia402Phase::Operational => {
                format!("rode through ({} missing TPDOs held)", rig.master.diagnostics().missing_tpdos)
            }
            Cia402Phase::Failed => "refused before enabling (nothing enabled)".into(),
            _ => "quick stop, then disable voltage (§11)".into(),
        }
    }
}

/// Under gravity: the simulated joints have holding brakes (SS1, then the brakes); with the
/// master gone, issue 38 asks the brakes to hold the tool within 1 mm.
pub fn under_gravity() -> UnderGravity {
    UnderGravity::braked(Some(1.0))
}

/// Runs every case.
pub fn run_all() -> (Vec<Case>, Vec<Result<Outcome, Error>>) {
    crate::runs::campaign::run_all(&Cia402Campaign)
}

/// Runs every case under gravity ([`crate::runs::gravity`]).
pub fn run_all_under_gravity() -> (Vec<Case>, Vec<Result<Outcome, Error>>) {
    crate::runs::gravity::run_all(&Cia402Campaign)
}

/// Writes `docs/faults-cia402.md`: how the table was made, then the table.
///
/// # Errors
/// The file cannot be written.
pub fn write_doc(path: &std::path::Path, table: &str, gravity_table: &str) -> Result<(), Error> {
    let text = format!(
        "# Fault campaign on the CiA 402 profile\n\n\
         Produced by `armbus faults --profile cia402 --out docs/faults-cia402.md` (do not edit by hand; \
         `host-sim/tests/faults.rs` checks that this file is what the command prints). Each row is one run of \
         `{SCENARIO}` (Gauss law, 288 Hz, CANopen on classic CAN at 1 Mbit/s on the timed in-process bus, the \
         firmware's CiA 402 master, seven simulated CiA 402 drives, the arm), the fault from {ONSET_S} s after the \
         first operational cycle (0.5 s long for the rate faults, the babbler and the stale TPDO; to the end for \
         the others), {RUN_S} s in all. Seeded (seed 20261213): the same table every time. The drive fault is the \
         CiA 402 drive's own: an EMCY and the statusword's fault bit. Definitions in \
         `host-sim/src/profiles/cia402/campaign.rs`; the master's reactions in `docs/cia402.md` §11; what CANopen \
         cannot show the master (a bit flipped in a PDO's data, a repeated TPDO) in §5 and below the table. The \
         largest torque is decoded from the RPDO1 target torques on the bus (per mille of each drive's rated \
         torque); they are integers, so none can be non-finite. The simulated joints have holding brakes that \
         hold a joint once its drive leaves its torque states (docs/cia402.md §18).\n\n{table}\n\
         What the rows say about CANopen's contract (docs/cia402.md §5, §18):\n\n\
         - **Corruption past the CAN CRC** (a residual error the CAN CRC misses, here at a rate no real bus has): \
         a PDO carries no CRC of its own, so a flipped bit is a valid value to its receiver. A flipped target \
         torque reaches the drive (which clamps it at its max torque, 0x6072: the largest |τ| column is the \
         decoded frame, not what the joint got); a flipped position or velocity reaches the law. The master \
         stops only when a flip changes the statusword or makes a position jump further than the joint's \
         speed allows.\n\
         - **Stale TPDO2**: CANopen has no counter on a PDO, and a repeated position and velocity is what a \
         joint at rest sends. The master cannot tell; the law acts on the frozen joint until a joint leaves \
         its limits. Against both, a drive would have to put a counter or a time stamp (0x1013) into its \
         TPDOs, which CiA 402 does not ask of it: not built.\n\n{}",
        crate::runs::gravity::doc_section(SCENARIO, &under_gravity(), gravity_table)
    );
    std::fs::write(path, text).map_err(|e| Error::io(path, e))
}
