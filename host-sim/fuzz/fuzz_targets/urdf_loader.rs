//! Any bytes as a URDF file: parsed, its chain extracted and turned into a model. A refusal is
//! fine; a panic, an abort (a stack overflow in a tree walk or in the XML parser) or a hang is the
//! bug.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let _ = armbus_sim::runs::fuzz::urdf_input(&text);
});
