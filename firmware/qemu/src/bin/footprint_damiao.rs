//! The footprint of the Damiao master (`armbus_firmware::runtime::damiao`, Gauss law, 7 joints, f32)
//! with the conforming drives' answers of `../damiao.rs` and nothing else: `run.sh` reports its
//! flash and RAM (static + stack high-water mark), as `footprint` does for the native master.
#![no_std]
#![no_main]

#[path = "../footprint_main.rs"]
#[macro_use]
mod footprint_main;

#[path = "../common.rs"]
mod common;
#[path = "../damiao.rs"]
mod damiao;
#[path = "../measure.rs"]
mod measure;

footprint_main!(damiao::damiao, "footprint_damiao: stack high-water mark {} bytes");
