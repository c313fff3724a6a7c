//! The `main` of a profile master's footprint binary (`bin/footprint_<profile>.rs`, which declares
//! `common`, `measure` and the profile's exchange beside this module): paint the stack, start
//! SysTick, run the exchange with the conforming answers once, print the stack's high-water mark,
//! exit with the exchange's verdict.

/// The binary's `main`, and the crate-root names the profile's exchange takes from `measure`:
/// `$run(&mut SYST) -> bool` is the exchange (true when it conformed), `$line` the report line's
/// format with the high-water mark in bytes as its one argument.
macro_rules! footprint_main {
    ($run:path, $line:literal) => {
        use common::{halt, paint_stack, stack_high_water};
        use cortex_m_rt::entry;
        use cortex_m_semihosting::{debug, hprintln};
        use measure::{start_systick, ticks_of, Capture, INSNS_PER_TICK};

        #[entry]
        fn main() -> ! {
            let (lo, top) = paint_stack();
            let Some(mut cp) = cortex_m::Peripherals::take() else { halt() };
            start_systick(&mut cp.SYST);
            let ok = $run(&mut cp.SYST);
            hprintln!($line, stack_high_water(lo, top));
            debug::exit(if ok { debug::EXIT_SUCCESS } else { debug::EXIT_FAILURE });
            halt()
        }
    };
}
