//! The footprint of the Damiao master (`armbus_firmware::runtime::damiao`, Gauss law, 7 joints, f32)
//! with the conforming drives' answers of `../damiao.rs` and nothing else: `run.sh` reports its
//! flash and RAM (static + stack high-water mark), as `footprint` does for the native master.
#![no_std]
#![no_main]

#[path = "../common.rs"]
mod common;
#[path = "../damiao.rs"]
mod damiao;
#[path = "../measure.rs"]
mod measure;

use common::{halt, paint_stack, stack_high_water};
use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hprintln};
use measure::{start_systick, ticks_of, Capture, INSNS_PER_TICK};

#[entry]
fn main() -> ! {
    let (lo, top) = paint_stack();
    let Some(mut cp) = cortex_m::Peripherals::take() else { halt() };
    start_systick(&mut cp.SYST);
    let ok = damiao::damiao(&mut cp.SYST);
    hprintln!("footprint_damiao: stack high-water mark {} bytes", stack_high_water(lo, top));
    debug::exit(if ok { debug::EXIT_SUCCESS } else { debug::EXIT_FAILURE });
    halt()
}
