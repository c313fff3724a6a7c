//! `paper-sim2` as `armbus demo` runs it (5 s at a 10 kHz loop, RK4 at 0.1 ms, every frame
//! encoded and decoded by the protocol crate, the firmware master, seven drives, the CSV recorder),
//! one law per iteration, without the files (`bus.log`, plots). Goal: ≤ 0.25 s per law run.
//!
//! `cargo bench -p armbus-sim --bench paper_sim2`

use armbus_sim::demo::{bus_for, configure_sim, drive_options, setup};
use armbus_sim::inspect::builtin_chain;
use armbus_sim::rig::Rig;
use armbus_sim::scenario::Scenario;
use criterion::{criterion_group, criterion_main, Criterion};

fn run(s: &Scenario, law: &str) -> u64 {
    let chain = builtin_chain();
    let st = setup::<7>(s, &chain, law).unwrap();
    let mut rig = Rig::with_drives(st.layout, st.controller, st.reference, st.config, st.q0, drive_options(s)).unwrap();
    configure_sim(&mut rig.sim, s, st.q0);
    rig.bus = bus_for(s, 7);
    while !rig.sim.recording_done() {
        rig.step().unwrap();
    }
    rig.sim.recorder.map(|r| r.rows).unwrap_or(0)
}

fn bench(c: &mut Criterion) {
    let s = Scenario::load("paper-sim2").unwrap();
    let mut g = c.benchmark_group("paper-sim2");
    g.sample_size(10);
    for law in ["gauss", "min-accel"] {
        g.bench_function(law, |b| b.iter(|| run(&s, law)));
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
