//! The native profile's part of `armbus fuzz` ([`crate::runs::fuzz::ProfileFuzz::system`]): the
//! running system, the firmware master and seven armbus drives of a bus-rate run on the
//! in-process bus, with 20 random frames per control period on top of its traffic.

use std::panic::{catch_unwind, AssertUnwindSafe};

use crate::profiles::LoadScenario as _;
use crate::runs::fuzz::{random_frame, FuzzReport};
use crate::sim::rand::SplitMix64;

/// `frames` random frames into a running system of the built-in scenario `scenario` (see
/// [`crate::runs::fuzz`]), counted in `rep`.
pub fn system(rep: &mut FuzzReport, rng: &mut SplitMix64, scenario: &str, frames: u64) {
    let Ok(mut s) = crate::formats::scenario::Scenario::load(scenario) else { return };
    s.duration_s = 1e9;
    let chain = crate::rig::assemble::builtin_chain();
    let Ok(st) = crate::rig::assemble::setup::<7>(&s, &chain, "gauss") else { return };
    let layout = st.layout;
    let limits: Vec<f64> = st.controller.model().joints.iter().map(|j| j.torque_limit_nm).collect();
    let make = || {
        let mut rig: super::rig::Rig<7> = super::rig::rig_for(&s, &chain, "gauss").ok()?;
        rig.sim.recorder = None;
        rig.bus.log = Some(Vec::new());
        Some(rig)
    };
    let Some(mut rig) = make() else { return };
    let per_period = 20u64;
    let mut stopped_for = 0u64;
    let mut sent = 0u64;
    let before = rep.system_frames;
    while sent < frames {
        let r = catch_unwind(AssertUnwindSafe(|| {
            for _ in 0..per_period {
                let f = random_frame(rng);
                let now = rig.t_us();
                rig.master.handle_frame(now, &f);
                let _ = rig.sim.receive(now, &f, None);
            }
            let stepped = rig.step().is_ok();
            let mut checked = (0u64, 0u64);
            for (_, f) in rig.bus.log.as_mut().map(std::mem::take).unwrap_or_default() {
                for (j, tau) in crate::formats::candump::cycle_torques(&layout, &f) {
                    let lim = limits.get(j).copied().unwrap_or(0.0);
                    checked.0 += 1;
                    checked.1 += u64::from(!tau.is_finite() || tau.abs() > lim * 1.0001);
                }
            }
            (stepped, checked)
        }));
        sent += per_period;
        rep.system_periods += 1;
        match r {
            Ok((stepped, (c, b))) => {
                rep.torques_checked += c;
                rep.bad_torques += b;
                // A state the garbage cannot bring back (a stop, a diverged arm): start afresh.
                let stopped = matches!(
                    rig.master.phase(),
                    armbus_firmware::runtime::Phase::SafeStop | armbus_firmware::runtime::Phase::Failed
                );
                stopped_for = if stopped { stopped_for + 1 } else { 0 };
                if !stepped || stopped_for > 100 {
                    stopped_for = 0;
                    if let Some(r) = make() {
                        rig = r;
                    }
                }
            }
            Err(_) => {
                rep.panics += 1;
                if let Some(r) = make() {
                    rig = r;
                }
            }
        }
    }
    rep.system_frames = before + sent;
}
