//! The armbus bus master on an STM32H743 (NUCLEO-H743ZI2): the firmware runtime (bring-up,
//! 1 kHz cycle, Gauss law in f32, hold and safe stop) on FDCAN1, CAN FD at 1 Mbit/s nominal and
//! 5 Mbit/s data with bit-rate switch, seven drives of the default arm, defmt log over RTT.
//!
//! A board with other pins changes [`can_pins`]; another clock tree changes the bit timing in
//! [`NOMINAL_1M`] / [`DATA_5M`] (worked out below for an 80 MHz FDCAN kernel clock).
//!
//! `cargo run --release` (probe-rs) flashes it and prints the log; `cargo build --release` is
//! what CI does (no board here).

#![no_std]
#![no_main]

use core::num::{NonZeroU16, NonZeroU8};

use armbus_firmware::bus::{BusError, CanBus, Clock};
use armbus_firmware::kinematics::Data;
use armbus_firmware::law::{Controller, Gains, Law, Reference};
use armbus_firmware::model::Model;
use armbus_firmware::runtime::{ActiveLevel, Master, Phase, RuntimeConfig, SafetyIo};
use armbus_protocol::{BusKind, FdFrame as _, Layout, RawFrame};
use cortex_m_rt::entry;
use defmt_rtt as _;
use fdcan::config::{DataBitTiming, FrameTransmissionConfig, NominalBitTiming};
use fdcan::filter::{StandardFilter, StandardFilterSlot};
use fdcan::frame::{FrameFormat, TxFrameHeader};
use fdcan::{FdCan, NormalOperationMode};
use nalgebra::{Matrix6, SMatrix, SVector};
use panic_probe as _;
use stm32h7xx_hal::can::{Can, CanExt as _};
use stm32h7xx_hal::gpio::Speed;
use stm32h7xx_hal::prelude::*;
use stm32h7xx_hal::{pac, rcc, rcc::rec};

/// System clock, Hz.
const SYS_HZ: u32 = 400_000_000;
/// FDCAN kernel clock (PLL1 Q), Hz.
const FDCAN_HZ: u32 = 80_000_000;

/// Nominal (arbitration) phase, 1 Mbit/s from 80 MHz: prescaler 1 → 80 time quanta per bit =
/// 1 (sync) + 63 (seg1 = propagation + phase 1) + 16 (seg2); sample point 64/80 = 80 %;
/// resynchronisation jump width 16 tq.
const NOMINAL_1M: (u16, u8, u8, u8) = (1, 63, 16, 16);

/// Data phase, 5 Mbit/s from 80 MHz: prescaler 1 → 16 time quanta per bit = 1 + 11 (seg1) +
/// 4 (seg2); sample point 12/16 = 75 %; jump width 4 tq; transmitter delay compensation on (needed
/// above ~1 Mbit/s: the transceiver loop delay is a large part of a 200 ns bit).
const DATA_5M: (u8, u8, u8, u8) = (1, 11, 4, 4);

/// Control period, µs (protocol `control_period`).
const PERIOD_US: u32 = 1000;
/// The master's deadline inside a period: T − compute (protocol §3.3).
const DEADLINE_US: u64 = 900;

/// The FDCAN1 pins of the NUCLEO-H743ZI2 (PD0 = RX, PD1 = TX, alternate function 9): the only
/// board-specific lines besides the clock.
macro_rules! can_pins {
    ($dp:expr, $ccdr:expr) => {{
        let gpiod = $dp.GPIOD.split($ccdr.peripheral.GPIOD);
        (gpiod.pd1.into_alternate().speed(Speed::VeryHigh), gpiod.pd0.into_alternate().speed(Speed::VeryHigh))
    }};
}

/// [`CanBus`] over an FDCAN peripheral (the `fdcan` crate, through the HAL).
struct Fdcan1(FdCan<Can<pac::FDCAN1>, NormalOperationMode>);

fn fdcan_id(f: &RawFrame) -> Option<fdcan::id::Id> {
    if f.is_extended() {
        fdcan::id::ExtendedId::new(f.raw_id()).map(fdcan::id::Id::Extended)
    } else {
        fdcan::id::StandardId::new(f.raw_id() as u16).map(fdcan::id::Id::Standard)
    }
}

fn embedded_id(id: fdcan::id::Id) -> Option<embedded_can::Id> {
    match id {
        fdcan::id::Id::Standard(s) => embedded_can::StandardId::new(s.as_raw()).map(embedded_can::Id::Standard),
        fdcan::id::Id::Extended(e) => embedded_can::ExtendedId::new(e.as_raw()).map(embedded_can::Id::Extended),
    }
}

impl CanBus for Fdcan1 {
    fn transmit(&mut self, frame: &RawFrame) -> nb::Result<Option<RawFrame>, BusError> {
        let id = fdcan_id(frame).ok_or(nb::Error::Other(BusError::Unsupported))?;
        let header = TxFrameHeader {
            len: frame.payload().len() as u8,
            frame_format: if frame.fd() { FrameFormat::Fdcan } else { FrameFormat::Standard },
            id,
            bit_rate_switching: frame.brs(),
            marker: None,
        };
        // A full mailbox set: the controller replaces a pending frame of lower priority and hands
        // it back, to be queued again (the runtime's outbox does that).
        let mut displaced = |_mb, h: TxFrameHeader, words: &[u32]| {
            let mut bytes = [0u8; 64];
            for (chunk, w) in bytes.chunks_mut(4).zip(words) {
                chunk.copy_from_slice(&w.to_le_bytes());
            }
            let len = usize::from(h.len).min(64);
            let id = embedded_id(h.id)?;
            RawFrame::new_frame(id, bytes.get(..len)?, h.frame_format == FrameFormat::Fdcan, h.bit_rate_switching)
        };
        match self.0.transmit_preserve(header, frame.payload(), &mut displaced) {
            Ok(Some(back)) => Ok(back),
            Ok(None) => Ok(None),
            Err(nb::Error::WouldBlock) => Err(nb::Error::WouldBlock),
            Err(nb::Error::Other(never)) => match never {},
        }
    }

    fn receive(&mut self) -> nb::Result<RawFrame, BusError> {
        let mut buf = [0u8; 64];
        loop {
            let info = match self.0.receive0(&mut buf) {
                Ok(r) => r.unwrap(),
                Err(nb::Error::WouldBlock) => return Err(nb::Error::WouldBlock),
                Err(nb::Error::Other(never)) => match never {},
            };
            let len = usize::from(info.len).min(64);
            let fd = info.frame_format == FrameFormat::Fdcan;
            let frame = embedded_id(info.id)
                .and_then(|id| RawFrame::new_frame(id, buf.get(..len).unwrap_or(&[]), fd, info.bit_rate_switching));
            // Remote frames and odd lengths are dropped here (the decoder would refuse them).
            if let (Some(f), false) = (frame, info.rtr) {
                return Ok(f);
            }
        }
    }
}

/// Microseconds from the core's cycle counter (400 MHz; extended past its 10.7 s wrap).
struct CycleClock {
    last: u32,
    high: u64,
}

impl Clock for CycleClock {
    fn now_us(&mut self) -> u64 {
        let c = cortex_m::peripheral::DWT::cycle_count();
        if c < self.last {
            self.high += 1 << 32;
        }
        self.last = c;
        (self.high + u64::from(c)) / u64::from(SYS_HZ / 1_000_000)
    }
}

fn diag(v: &[f32; 6]) -> Matrix6<f32> {
    Matrix6::from_diagonal(&nalgebra::Vector6::from_column_slice(v))
}

/// The gains of the `bus-fd-1khz` scenario: they pass the gain check at 1 kHz with the bus's
/// one-period delay (`docs/runtime.md`).
fn gains() -> Gains<f32, 7> {
    let joint = |v: [f32; 7]| SMatrix::<f32, 7, 7>::from_diagonal(&SVector::from_column_slice(&v));
    Gains {
        stiffness: diag(&[200.0, 200.0, 200.0, 20.0, 20.0, 20.0]),
        damping: diag(&[80.0, 80.0, 80.0, 1.0, 1.0, 1.0]),
        joint_stiffness: joint([0.0, 0.0, 20.0, 0.0, 0.0, 0.0, 0.0]),
        joint_damping: joint([0.5, 0.5, 1.0, 0.5, 0.5, 0.5, 0.5]),
    }
}

/// The brake / safe-torque-off stand-in (PB14), as an `embedded-hal` 1.0 output for
/// [`SafetyIo`] (the HAL implements the 0.2 traits; this is the thin adapter).
struct BrakeLine(stm32h7xx_hal::gpio::Pin<'B', 14, stm32h7xx_hal::gpio::Output>);

impl embedded_hal::digital::ErrorType for BrakeLine {
    type Error = core::convert::Infallible;
}

impl embedded_hal::digital::OutputPin for BrakeLine {
    fn set_low(&mut self) -> Result<(), Self::Error> {
        self.0.set_low();
        Ok(())
    }
    fn set_high(&mut self) -> Result<(), Self::Error> {
        self.0.set_high();
        Ok(())
    }
}

/// The user button B1 (PC13) as the emergency-stop input, an `embedded-hal` 1.0 input.
struct StopButton(stm32h7xx_hal::gpio::Pin<'C', 13, stm32h7xx_hal::gpio::Input>);

impl embedded_hal::digital::ErrorType for StopButton {
    type Error = core::convert::Infallible;
}

impl embedded_hal::digital::InputPin for StopButton {
    fn is_high(&mut self) -> Result<bool, Self::Error> {
        Ok(self.0.is_high())
    }
    fn is_low(&mut self) -> Result<bool, Self::Error> {
        Ok(self.0.is_low())
    }
}

#[entry]
fn main() -> ! {
    let (Some(dp), Some(mut cp)) = (pac::Peripherals::take(), cortex_m::Peripherals::take()) else {
        defmt::panic!("peripherals taken twice");
    };
    let pwrcfg = dp.PWR.constrain().freeze();
    // NUCLEO: 8 MHz from the ST-LINK's MCO into HSE (bypass).
    let ccdr = dp
        .RCC
        .constrain()
        .use_hse(8.MHz())
        .bypass_hse()
        .sys_ck(SYS_HZ.Hz())
        .pll1_strategy(rcc::PllConfigStrategy::Iterative)
        .pll1_q_ck(FDCAN_HZ.Hz())
        .freeze(pwrcfg, &dp.SYSCFG);
    cp.DCB.enable_trace();
    cp.DWT.enable_cycle_counter();
    let fdcan_prec = ccdr.peripheral.FDCAN.kernel_clk_mux(rec::FdcanClkSel::Pll1Q);

    let (tx, rx) = can_pins!(dp, ccdr);
    let mut can = dp.FDCAN1.fdcan(tx, rx, fdcan_prec);
    can.set_protocol_exception_handling(false);
    let nz16 = |v: u16| NonZeroU16::new(v).unwrap_or(NonZeroU16::MIN);
    let nz8 = |v: u8| NonZeroU8::new(v).unwrap_or(NonZeroU8::MIN);
    can.set_nominal_bit_timing(NominalBitTiming {
        prescaler: nz16(NOMINAL_1M.0),
        seg1: nz8(NOMINAL_1M.1),
        seg2: nz8(NOMINAL_1M.2),
        sync_jump_width: nz8(NOMINAL_1M.3),
    });
    can.set_data_bit_timing(DataBitTiming {
        prescaler: nz8(DATA_5M.0),
        seg1: nz8(DATA_5M.1),
        seg2: nz8(DATA_5M.2),
        sync_jump_width: nz8(DATA_5M.3),
        transceiver_delay_compensation: true,
    });
    can.set_standard_filter(StandardFilterSlot::_0, StandardFilter::accept_all_into_fifo0());
    let config = can.get_config().set_frame_transmit(FrameTransmissionConfig::AllowFdCanAndBRS);
    can.apply_config(config);
    let mut bus = Fdcan1(can.into_normal());
    defmt::info!("FDCAN1 up: 1 Mbit/s nominal, 5 Mbit/s data (kernel clock {} Hz)", FDCAN_HZ);

    // The controller: the default arm in f32, Gauss law (Eq 20), hold the start pose.
    let model = Model::<f32, 7>::r2();
    let q0 = SVector::<f32, 7>::from_column_slice(&[0.0, 0.0, 0.0, core::f32::consts::FRAC_PI_2, 0.0, 0.0, 0.0]);
    let reference = Reference::hold(&model, &mut Data::default(), &q0);
    let controller = Controller::new(model, Law::Gauss, gains());
    let config = RuntimeConfig { period_us: PERIOD_US, command_delay_periods: 1, ..Default::default() };
    let Ok(mut master) = Master::new(Layout::r2(BusKind::Fd { brs: true }), controller, reference, config) else {
        defmt::panic!("layout");
    };
    // Outside the bus: the blue user button B1 (PC13, high while pressed) is the emergency-stop
    // input, and PB14 (the red LED LD3, high = engaged) stands in for a brake or safe-torque-off
    // line. Engaged from here until the master is operational, and for good once it has stopped.
    let gpioc = dp.GPIOC.split(ccdr.peripheral.GPIOC);
    let gpiob = dp.GPIOB.split(ccdr.peripheral.GPIOB);
    let estop = StopButton(gpioc.pc13.into_pull_down_input());
    let brake = BrakeLine(gpiob.pb14.into_push_pull_output());
    let mut safety = SafetyIo::new(Some((brake, ActiveLevel::High)), Some((estop, ActiveLevel::High)));

    let mut clock = CycleClock { last: 0, high: 0 };
    let mut release = clock.now_us();
    let mut last_phase = master.phase();
    loop {
        // Start of the period: cycle frame(s) with the torques computed last period.
        while clock.now_us() < release {}
        safety.poll(&mut master);
        master.start_cycle(release);
        master.flush(&mut bus);
        // Replies until the deadline (or all in), then the law.
        let deadline = release + DEADLINE_US;
        loop {
            let now = clock.now_us();
            master.receive_all(now, &mut bus);
            master.flush(&mut bus);
            if now >= deadline || (master.phase() == Phase::Operational && master.replies_received() == 7) {
                break;
            }
        }
        master.end_cycle(clock.now_us());
        if master.phase() != last_phase {
            last_phase = master.phase();
            defmt::info!("phase {} (stop: {})", last_phase, master.stop_reason());
        }
        release += u64::from(PERIOD_US);
        // An overrun skips the releases it missed rather than bursting to catch up.
        let now = clock.now_us();
        if now > release {
            release = now + u64::from(PERIOD_US) - (now - release) % u64::from(PERIOD_US);
            defmt::warn!("overrun; diagnostics {}", master.diagnostics());
        }
    }
}
