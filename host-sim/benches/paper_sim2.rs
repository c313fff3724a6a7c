//! `paper-sim2` as `armbus demo` runs it (5 s at a 10 kHz loop, RK4 at 0.1 ms, every frame
//! encoded and decoded by the protocol crate, the firmware master, seven drives, the CSV recorder),
//! one law per iteration, without the files (`bus.log`, plots). Goal: ≤ 0.25 s per law run.
//! And `paper-sim2-fd-1khz` (issue 17): 5 s on the timed CAN FD bus at 1 kHz with the drives' local
//! damping loops at 20 kHz (100 000 drive ticks, one arm step each), same goal.
//!
//! `cargo bench -p armbus-sim --bench paper_sim2`

use armbus_sim::formats::scenario::Scenario;
use armbus_sim::profiles::native::rig::{rig_for, Rig};
use armbus_sim::profiles::LoadScenario as _;
use armbus_sim::rig::assemble::builtin_chain;
use criterion::{criterion_group, criterion_main, Criterion};

fn run(s: &Scenario, law: &str) -> u64 {
    let mut rig: Rig<7> = rig_for(s, &builtin_chain(), law).unwrap();
    while !rig.sim.recording_done() {
        rig.step().unwrap();
    }
    rig.sim.recorder.map(|r| r.rows).unwrap_or(0)
}

fn bench(c: &mut Criterion) {
    for name in ["paper-sim2", "paper-sim2-fd-1khz"] {
        let s = Scenario::load(name).unwrap();
        let mut g = c.benchmark_group(name);
        g.sample_size(10);
        for law in ["gauss", "min-accel"] {
            g.bench_function(law, |b| b.iter(|| run(&s, law)));
        }
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
