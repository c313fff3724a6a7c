//! Any bytes as a scenario file: parsed and checked against the built-in arm. A refusal is fine;
//! a panic, an abort or a hang is the bug.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::sync::OnceLock;

static CHAIN: OnceLock<armbus_sim::formats::urdf::Chain> = OnceLock::new();

fuzz_target!(|data: &[u8]| {
    let chain = CHAIN.get_or_init(armbus_sim::rig::assemble::builtin_chain);
    let text = String::from_utf8_lossy(data);
    let _ = armbus_sim::runs::fuzz::scenario_input(&armbus_sim::profiles::CATALOG, &text, chain);
});
