//! The armbus controller on an emulated Cortex-M7 (QEMU `mps2-an500`, semihosting).
//!
//! Runs Eq 19 and Eq 20 in f32 on the built-in arm at the eight reference states, compares every
//! actuator torque with the host's f64 value (`vectors.rs`) within `TOL`, measures the instructions
//! per control step (QEMU `-icount shift=0`: one instruction per ns of virtual time; SysTick at
//! 25 MHz ticks once per 40 instructions), and the stack high-water mark (the stack is painted
//! before the first step). Prints the results and exits 0 on success, 1 on any mismatch.
#![no_std]
#![no_main]

mod vectors;

use armbus_firmware::kinematics::Data;
use armbus_firmware::law::{Controller, Gains, Law, Measured, Reference};
use armbus_firmware::model::Model;
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hprintln};
use nalgebra::SVector;

/// Instructions per SysTick tick expected under `-icount shift=0` on mps2 (25 MHz SysTick, 1 GHz
/// virtual); checked at start-up against a loop of known length.
const INSNS_PER_TICK: u32 = 40;
const PAINT: u32 = 0xA5A5_A5A5;

/// After a semihosting exit (which QEMU does not return from): wait for interrupts forever.
fn halt() -> ! {
    loop {
        cortex_m::asm::wfi();
    }
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    hprintln!("panic: {}", info);
    debug::exit(debug::EXIT_FAILURE);
    halt()
}

extern "C" {
    static mut __ebss: u32;
    static _stack_start: u32;
}

/// Paints the unused stack (from the end of .bss to 256 bytes below the current SP).
fn paint_stack() -> (usize, usize) {
    let sp = cortex_m::register::msp::read() as usize;
    // SAFETY: the region between the end of .bss and (SP − 256) belongs to no live object: it is
    // the part of the stack that has not been used yet; words are written with volatile stores.
    #[allow(unsafe_code)]
    unsafe {
        let lo = core::ptr::addr_of_mut!(__ebss) as usize;
        let mut p = lo;
        while p + 4 <= sp - 256 {
            core::ptr::write_volatile(p as *mut u32, PAINT);
            p += 4;
        }
        (lo, core::ptr::addr_of!(_stack_start) as usize)
    }
}

/// Lowest address whose word was overwritten: the stack's high-water mark.
fn stack_high_water(lo: usize, top: usize) -> usize {
    let mut p = lo;
    // SAFETY: reads of the painted region only.
    #[allow(unsafe_code)]
    unsafe {
        while p < top && core::ptr::read_volatile(p as *const u32) == PAINT {
            p += 4;
        }
    }
    top - p
}

fn ticks_of(syst: &mut cortex_m::peripheral::SYST, f: impl FnOnce()) -> u32 {
    syst.clear_current();
    let start = cortex_m::peripheral::SYST::get_current();
    f();
    let end = cortex_m::peripheral::SYST::get_current();
    // SysTick counts down from the reload value.
    start.wrapping_sub(end) & 0x00FF_FFFF
}

#[entry]
fn main() -> ! {
    let (lo, top) = paint_stack();
    let mut cp = cortex_m::Peripherals::take().unwrap_or_else(|| {
        debug::exit(debug::EXIT_FAILURE);
        halt()
    });
    cp.SYST.set_clock_source(SystClkSource::Core);
    cp.SYST.set_reload(0x00FF_FFFF);
    cp.SYST.clear_current();
    cp.SYST.enable_counter();

    // Calibration: 2 instructions per iteration (subs, bne).
    let n = 100_000u32;
    let t = ticks_of(&mut cp.SYST, || {
        // SAFETY: a register-only countdown loop.
        #[allow(unsafe_code)]
        unsafe {
            core::arch::asm!("1:", "subs {0}, #1", "bne 1b", inout(reg) n => _);
        }
    });
    let measured = (2 * n + t / 2) / t.max(1);
    hprintln!("calibration: {} instructions in {} SysTick ticks: {} instructions per tick", 2 * n, t, measured);
    if measured.abs_diff(INSNS_PER_TICK) > 1 {
        hprintln!("result: FAIL (run under qemu -icount shift=0)");
        debug::exit(debug::EXIT_FAILURE);
    }

    let model = Model::<f32, 7>::r2();
    let q0 = SVector::<f32, 7>::from_column_slice(&[0.0, 0.0, 0.0, core::f32::consts::FRAC_PI_2, 0.0, 0.0, 0.0]);
    let mut data = Data::<f32, 7>::default();
    let reference = Reference::hold(&model, &mut data, &q0);
    let mut ok = true;
    for (name, law) in [("eq19", Law::MinAcceleration), ("eq20", Law::Gauss)] {
        let ctl = Controller::new(model, law, Gains::paper_sim2());
        let mut worst = 0.0f64;
        let mut ticks_total = 0u32;
        for case in vectors::CASES.iter() {
            let m = Measured::state(SVector::from_column_slice(&case.q), SVector::from_column_slice(&case.qd));
            let mut out = None;
            let t = ticks_of(&mut cp.SYST, || out = Some(ctl.step(&mut data, &m, &reference)));
            ticks_total += t;
            let want = if name == "eq19" { &case.eq19 } else { &case.eq20 };
            let scale = want.iter().fold(1.0f64, |a, x| a.max(if *x < 0.0 { -*x } else { *x }));
            match out {
                Some(Ok(c)) => {
                    for (got, w) in c.torque_nm.iter().zip(want.iter()) {
                        let e = (f64::from(*got) - w) / scale;
                        let e = if e < 0.0 { -e } else { e };
                        if e > worst {
                            worst = e;
                        }
                        if e > vectors::TOL {
                            ok = false;
                            hprintln!("MISMATCH {} {}: {} vs {}", name, case.name, got, w);
                        }
                    }
                }
                _ => {
                    ok = false;
                    hprintln!("ERROR {} {}: no torque", name, case.name);
                }
            }
        }
        let n = vectors::CASES.len() as u32;
        hprintln!(
            "{}: {} states, worst relative error {:e} (tolerance {:e}); {} instructions per step (mean, ±40)",
            name,
            n,
            worst,
            vectors::TOL,
            ticks_total * INSNS_PER_TICK / n
        );
    }
    let stack = stack_high_water(lo, top);
    hprintln!("stack high-water mark: {} bytes", stack);
    hprintln!("result: {}", if ok { "PASS" } else { "FAIL" });
    debug::exit(if ok { debug::EXIT_SUCCESS } else { debug::EXIT_FAILURE });
    halt()
}
