//! The reference generator (`armbus_firmware::motion`) in f32 on the Cortex-M7: the instructions
//! of planning a target (from rest: the tool's line and geodesic, the seven joints; from a moving
//! state: the tool's six coordinates by root finding) and of one cycle's evaluation (`advance` +
//! `fill`: the tool's pose, twist, acceleration and the seven joints), mean and worst over a move.

use armbus_firmware::kinematics::Data;
use armbus_firmware::law::Reference;
use armbus_firmware::model::Model;
use armbus_firmware::motion::generator::{Config, Generator, PostureTarget, Target, ToolLimits, ToolTarget};
use armbus_firmware::motion::profile::Limits;
use cortex_m_semihosting::hprintln;
use nalgebra::{SVector, Vector3};

use crate::measure::{ticks_of, INSNS_PER_TICK};

/// Measures and prints; false if a plan is refused or a reference is not finite.
pub fn motion(syst: &mut cortex_m::peripheral::SYST) -> bool {
    let model = Model::<f32, 7>::r2();
    let q0 = SVector::<f32, 7>::from_column_slice(&[0.0, 0.0, 0.0, core::f32::consts::FRAC_PI_2, 0.0, 0.0, 0.0]);
    let mut reference = Reference::hold(&model, &mut Data::default(), &q0);
    let lim = |v, a, j| Limits { velocity: v, acceleration: a, jerk: j };
    let config = Config {
        tool_max: ToolLimits { linear: lim(0.25, 1.0, 10.0), angular: lim(1.0, 4.0, 40.0) },
        joint_max: [lim(1.0, 5.0, 50.0); 7],
        box_min_m: Vector3::new(-1.0, -1.0, -1.0),
        box_max_m: Vector3::new(1.0, 1.0, 2.0),
        q_min_rad: SVector::repeat(-3.0),
        q_max_rad: SVector::repeat(3.0),
        joint_margin_rad: 0.05,
    }
    .with_model_joint_limits(&model);
    let Ok(mut g) = Generator::new(config, &reference) else {
        hprintln!("ERROR motion: configuration refused");
        return false;
    };
    let p = reference.position_m + Vector3::new(0.1, -0.05, -0.1);
    let tool = Target::Tool(ToolTarget::at_rest(p, Vector3::new(0.0, 1.5707964, 0.0)));
    let mut q = q0;
    q[2] += 0.5;
    let posture = Target::Posture(PostureTarget::at_rest(q));
    let mut ok = true;
    let mut r = Ok(());
    let plan_tool = ticks_of(syst, || r = g.set_target(&tool));
    ok &= r.is_ok();
    let plan_posture = ticks_of(syst, || r = g.set_target(&posture));
    ok &= r.is_ok();
    // One cycle's evaluation, over the move: (total, worst, cycles) in ticks.
    let mut stats = (0u32, 0u32, 0u32);
    let eval = |syst: &mut cortex_m::peripheral::SYST,
                g: &mut Generator<f32, 7>,
                reference: &mut Reference<f32, 7>,
                stats: &mut (u32, u32, u32),
                cycles: u32| {
        for _ in 0..cycles {
            let t = ticks_of(syst, || {
                g.advance(1e-3);
                g.fill(reference);
            });
            stats.0 += t;
            stats.1 = stats.1.max(t);
            stats.2 += 1;
        }
    };
    eval(syst, &mut g, &mut reference, &mut stats, 700);
    // A re-target while moving: per coordinate, root finding.
    let moving = Target::Tool(ToolTarget::at_rest(p + Vector3::new(-0.05, 0.1, 0.05), Vector3::new(0.3, 1.2, 0.1)));
    let mut syst2 = ticks_of(syst, || r = g.set_target(&moving));
    ok &= r.is_ok();
    // The worst of a few more re-targets along the way.
    for k in 0..4 {
        eval(syst, &mut g, &mut reference, &mut stats, 100);
        let off = 0.02 * k as f32;
        let t = Target::Tool(ToolTarget::at_rest(p + Vector3::new(off, -off, 0.0), Vector3::new(0.0, 1.0 + off, off)));
        let ticks = ticks_of(syst, || r = g.set_target(&t));
        ok &= r.is_ok();
        syst2 = syst2.max(ticks);
    }
    eval(syst, &mut g, &mut reference, &mut stats, 2000);
    let (total, worst, n) = stats;
    hprintln!(
        "motion: plan from rest: the tool (line + geodesic) {} instructions, the posture (7 joints) {}; re-plan of the tool while moving (6 coordinates) worst {}; evaluation per cycle (advance + fill) mean {} worst {} instructions over {} cycles",
        plan_tool * INSNS_PER_TICK,
        plan_posture * INSNS_PER_TICK,
        syst2 * INSNS_PER_TICK,
        total * INSNS_PER_TICK / n.max(1),
        worst * INSNS_PER_TICK,
        n
    );
    if !ok {
        hprintln!("ERROR motion: a target was refused or the reference is not finite");
    }
    ok
}
