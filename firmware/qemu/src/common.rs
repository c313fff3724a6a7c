//! What both binaries share: halting, the panic handler, stack painting.

use cortex_m_semihosting::{debug, hprintln};

/// The word painted over the unused stack.
pub const PAINT: u32 = 0xA5A5_A5A5;

/// After a semihosting exit (which QEMU does not return from): wait for interrupts forever.
pub fn halt() -> ! {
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

/// Paints the unused stack (from the end of .bss to 256 bytes below the current SP); returns the
/// painted region's bottom and the stack's top.
pub fn paint_stack() -> (usize, usize) {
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

/// Bytes of stack used at the most since [`paint_stack`].
pub fn stack_high_water(lo: usize, top: usize) -> usize {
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
