//! The footprint of the CiA 402 master (`armbus_firmware::runtime::cia402`, Gauss law, 7 joints, f32)
//! with the conforming drives' answers of `../cia402.rs` and nothing else: `run.sh` reports its
//! flash and RAM (static + stack high-water mark), as `footprint` does for the native master.
#![no_std]
#![no_main]

#[path = "../footprint_main.rs"]
#[macro_use]
mod footprint_main;

#[path = "../cia402.rs"]
mod cia402;
#[path = "../common.rs"]
mod common;
#[path = "../measure.rs"]
mod measure;

footprint_main!(cia402::cia402, "footprint_cia402: stack high-water mark {} bytes");
