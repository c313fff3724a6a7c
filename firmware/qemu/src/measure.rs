//! What the binaries share for measuring: SysTick ticks of a closure, the instructions per tick,
//! an in-memory bus that keeps what the master transmits.

/// Instructions per SysTick tick expected under `-icount shift=0` on mps2 (25 MHz SysTick, 1 GHz
/// virtual); checked at start-up against a loop of known length.
pub const INSNS_PER_TICK: u32 = 40;

/// SysTick ticks `f` takes (SysTick running from the core clock with the full reload).
pub fn ticks_of(syst: &mut cortex_m::peripheral::SYST, f: impl FnOnce()) -> u32 {
    syst.clear_current();
    let start = cortex_m::peripheral::SYST::get_current();
    f();
    let end = cortex_m::peripheral::SYST::get_current();
    // SysTick counts down from the reload value.
    start.wrapping_sub(end) & 0x00FF_FFFF
}

/// Starts SysTick from the core clock with the full reload, for [`ticks_of`].
pub fn start_systick(syst: &mut cortex_m::peripheral::SYST) {
    syst.set_clock_source(cortex_m::peripheral::syst::SystClkSource::Core);
    syst.set_reload(0x00FF_FFFF);
    syst.clear_current();
    syst.enable_counter();
}

/// The controller's side of an in-memory bus: what the master transmits.
pub struct Capture(pub heapless::Deque<armbus_protocol::RawFrame, 64>);

impl armbus_firmware::bus::CanBus for Capture {
    fn transmit(
        &mut self,
        frame: &armbus_protocol::RawFrame,
    ) -> nb::Result<Option<armbus_protocol::RawFrame>, armbus_firmware::bus::BusError> {
        self.0.push_back(*frame).map_err(|_| nb::Error::WouldBlock)?;
        Ok(None)
    }
    fn receive(&mut self) -> nb::Result<armbus_protocol::RawFrame, armbus_firmware::bus::BusError> {
        Err(nb::Error::WouldBlock)
    }
}
