//! One `paper-sim2` law run as the `paper_sim2` bench times it, for a profiler:
//! `valgrind --tool=callgrind target/release/examples/profile_sim2 [gauss|min-accel]`.
use armbus_sim::formats::scenario::Scenario;
use armbus_sim::profiles::native::rig::{rig_for, Rig};
use armbus_sim::profiles::LoadScenario as _;
use armbus_sim::rig::assemble::builtin_chain;

fn main() {
    let law = std::env::args().nth(1).unwrap_or_else(|| "gauss".into());
    let s = Scenario::load("paper-sim2").expect("built-in scenario");
    let mut rig: Rig<7> = rig_for(&s, &builtin_chain(), &law).expect("rig");
    while !rig.sim.recording_done() {
        rig.step().expect("step");
    }
    println!("{} rows", rig.sim.recorder.map(|r| r.rows).unwrap_or(0));
}
