//! The CiA 402 master (`armbus_firmware::runtime::cia402`) in f32 on the MCU: brought up against
//! drives answered here (each SDO as a conforming drive answers it, boot-up after the reset, the
//! 402 state machine on the RPDO's controlword, TPDO1 and TPDO2 at every SYNC), then operational
//! cycles at the held pose. Measures the instructions of an operational `end_cycle` (14 TPDOs
//! checked, the law, seven target torques rounded to per mille) and checks that every RPDO1 of
//! an operational cycle carries enable operation; bring-up includes the gain check at the measured
//! pose. In CST with cia402-classic's gains, then on the damping path (CSV: the velocity gains
//! computed at bring-up, RPDO1 with the target velocity and the torque offset) with the paper's.

use armbus_firmware::kinematics::Data;
use armbus_firmware::law::{Controller, Gains, Law, Reference};
use armbus_firmware::model::Model;
use armbus_firmware::runtime::cia402::{Cia402Config, Cia402Drive, Cia402Master, Cia402Phase};
use armbus_protocol::canopen::cia402::{next_state, settle, State};
use armbus_protocol::canopen::nmt::{NmtCommand, NmtRepr};
use armbus_protocol::canopen::sdo::{Data as SdoData, SdoRequest, SdoResponse};
use armbus_protocol::canopen::{CobId, Function};
use armbus_protocol::RawFrame;
use cortex_m_semihosting::hprintln;
use nalgebra::{Matrix6, SVector, Vector6};

use crate::{ticks_of, Capture, INSNS_PER_TICK};

const RATED_MNM: u32 = 40_000;

/// The drives' side, as small as a conforming drive can be.
struct Drives {
    /// The mode the drives report (0x6061): 10 CST, 9 CSV.
    mode: u32,
    state: [State; 7],
    cw: [u16; 7],
    q_inc: [i32; 7],
}

impl Drives {
    /// The answers to `f`, into `out`.
    fn answer(&mut self, f: &RawFrame, out: &mut heapless::Vec<RawFrame, 32>) {
        let Some(cob) = CobId::classify(f.raw_id() as u16) else { return };
        let k = usize::from(cob.node).wrapping_sub(1);
        let frame = |id: u16, d: &[u8]| RawFrame::new_standard(id, d, false, false);
        match cob.function {
            Function::Nmt => {
                if let Some(NmtRepr { command: NmtCommand::ResetCommunication, .. }) = NmtRepr::parse(f.payload()) {
                    for n in 1..=7u16 {
                        let _ = out.push(frame(0x700 + n, &[0]).unwrap());
                    }
                }
            }
            Function::SdoRx if k < 7 => {
                let r = match SdoRequest::parse(f.payload()) {
                    Some(SdoRequest::Upload(a)) => {
                        let v = match (a.index, a.sub) {
                            (0x1000, 0) => 0x0002_0192,
                            (0x6502, 0) => 0x300,
                            (0x6076, 0) => RATED_MNM,
                            (0x608F, 1) => 1 << 20,
                            (0x608F, 2) => 1,
                            (0x6061, 0) => self.mode,
                            _ => 0,
                        };
                        SdoResponse::Upload(a, SdoData::of(v, 4))
                    }
                    Some(SdoRequest::Download(a, _)) => SdoResponse::Download(a),
                    _ => return,
                };
                let _ = out.push(frame(0x580 + cob.node as u16, &r.emit()).unwrap());
            }
            Function::Rpdo(1) if k < 7 => {
                let cw = u16::from_le_bytes([f.payload()[0], f.payload()[1]]);
                self.state[k] = settle(next_state(self.state[k], self.cw[k], cw, false), false);
                self.cw[k] = cw;
            }
            Function::Sync => {
                for k in 0..7 {
                    let n = k as u16 + 1;
                    let sw = self.state[k].statusword() | 0x0210;
                    let [s0, s1] = sw.to_le_bytes();
                    let _ = out.push(frame(0x180 + n, &[s0, s1, 0, 0, 10]).unwrap());
                    let [p0, p1, p2, p3] = self.q_inc[k].to_le_bytes();
                    let _ = out.push(frame(0x280 + n, &[p0, p1, p2, p3, 0, 0, 0, 0]).unwrap());
                    // A heartbeat with every SYNC (more often than the 100 ms asked: harmless).
                    let _ = out.push(frame(0x700 + n, &[5]).unwrap());
                }
            }
            _ => {}
        }
    }
}

/// Runs the CiA 402 master in CST, then on the damping path; prints their figures; `false` on a
/// failure.
pub fn cia402(syst: &mut cortex_m::peripheral::SYST) -> bool {
    run(syst, false) & run(syst, true)
}

fn run(syst: &mut cortex_m::peripheral::SYST, damping_path: bool) -> bool {
    let model = Model::<f32, 7>::r2();
    let q = [0.0, 0.0, 0.0, core::f32::consts::FRAC_PI_2, 0.0, 0.0, 0.0];
    let q0 = SVector::<f32, 7>::from_column_slice(&q);
    let reference = Reference::hold(&model, &mut Data::default(), &q0);
    // The paper's gains need the damping path at this period (the master's gain check refuses
    // them in CST); in CST, cia402-classic's gains.
    let gains = if damping_path {
        Gains::paper_sim2()
    } else {
        let mut g = Gains::isotropic(200.0, 40.0, 0.25);
        g.stiffness = Matrix6::from_diagonal(&Vector6::new(200.0, 200.0, 200.0, 10.0, 10.0, 10.0));
        g.damping = Matrix6::from_diagonal(&Vector6::new(40.0, 40.0, 40.0, 0.25, 0.25, 0.25));
        g.joint_stiffness[(2, 2)] = 10.0;
        g.joint_damping[(2, 2)] = 0.5;
        g
    };
    let ctl = Controller::new(model, Law::Gauss, gains);
    let drives: [Cia402Drive; 7] =
        core::array::from_fn(|k| Cia402Drive { node: k as u8 + 1, rated_torque_mnm: RATED_MNM, peak_permille: 3000 });
    let config = Cia402Config { damping_path, period_us: 3472, ..Cia402Config::default() };
    let mut m = Cia402Master::new(ctl, reference, config, drives);
    let per_rad = (1u32 << 20) as f32 / core::f32::consts::TAU;
    let mut d = Drives {
        mode: if damping_path { 9 } else { 10 },
        state: [State::SwitchOnDisabled; 7],
        cw: [0; 7],
        q_inc: core::array::from_fn(|k| (q[k] * per_rad) as i32),
    };
    let mut bus = Capture(heapless::Deque::new());
    let (mut ticks, mut measured, mut bad) = (0u32, 0u32, 0u32);
    let mut answers: heapless::Vec<RawFrame, 32> = heapless::Vec::new();
    for c in 0..160u64 {
        let t = c * 3472;
        m.start_cycle(t);
        m.flush(&mut bus);
        let operational = m.phase() == Cia402Phase::Operational;
        while let Some(f) = bus.0.pop_front() {
            if operational && (0x201..=0x207).contains(&f.raw_id()) {
                bad += u32::from(f.payload().get(..2) != Some(&[0x0F, 0x00]));
            }
            answers.clear();
            d.answer(&f, &mut answers);
            for a in &answers {
                m.handle_frame(t + 500, a);
            }
        }
        if operational {
            ticks += ticks_of(syst, || m.end_cycle(t + 3372));
            measured += 1;
        } else {
            m.end_cycle(t + 3372);
        }
    }
    let gains_set = !damping_path || m.velocity_gains_unm_s().iter().all(|g| *g > 0);
    let ok = m.phase() == Cia402Phase::Operational && measured > 0 && bad == 0 && gains_set;
    hprintln!(
        "{}: phase {:?} after 160 cycles ({} operational, {} bad RPDOs); operational end_cycle (14 TPDOs, Eq 20, 7 per-mille torques) {} instructions (mean, ±40)",
        if damping_path { "cia402 damping path" } else { "cia402" },
        m.phase(),
        measured,
        bad,
        ticks * INSNS_PER_TICK / measured.max(1)
    );
    ok
}
