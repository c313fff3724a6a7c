//! Outside the bus: an optional brake or safe-torque-off output and an optional emergency-stop
//! input, through `embedded-hal`'s digital traits, so that a master whose bus is gone can still
//! act on the arm.
//!
//! The platform calls [`SafetyIo::poll`] once per control period, before
//! [`BusMaster::start_cycle`]: a pressed input is an emergency stop
//! ([`BusMaster::emergency_stop_input`]), on any profile's master;
//! once the master has stopped (safe stop or failed bring-up) the output is engaged and stays
//! engaged, whatever happens on the bus, until the board is reset. The output is driven to its
//! engaged level at construction too (a brake holds until the master is running) and released
//! only while the master is in operation. A pin error is itself a reason to stop.

use armbus_protocol::fixed::Real;
use embedded_hal::digital::{InputPin, OutputPin};
use nalgebra::RealField;

use super::master::BusMaster;
use super::profile::Profile;
use super::vocabulary::Stage;

/// Which level of a pin means "active" (brake engaged, emergency stop pressed).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ActiveLevel {
    /// High is active.
    High,
    /// Low is active (a normally-closed stop button pulled up, a brake released by a high line).
    Low,
}

/// What [`SafetyIo::poll`] saw and did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SafetyState {
    /// The emergency-stop input reads pressed (or could not be read).
    pub estop_pressed: bool,
    /// The brake / safe-torque-off output is engaged.
    pub engaged: bool,
    /// Pin errors so far.
    pub pin_errors: u32,
}

/// An optional brake / safe-torque-off output `B` and an optional emergency-stop input `E`.
#[derive(Debug)]
pub struct SafetyIo<B, E> {
    brake: Option<(B, ActiveLevel)>,
    estop: Option<(E, ActiveLevel)>,
    state: SafetyState,
}

impl<B: OutputPin, E: InputPin> SafetyIo<B, E> {
    /// The pins, each with its active level; the output is engaged at once.
    pub fn new(brake: Option<(B, ActiveLevel)>, estop: Option<(E, ActiveLevel)>) -> Self {
        let mut io = Self { brake, estop, state: SafetyState::default() };
        io.drive_output(true);
        io
    }

    /// What the last poll saw.
    pub fn state(&self) -> SafetyState {
        self.state
    }

    fn drive_output(&mut self, engage: bool) {
        if let Some((pin, level)) = &mut self.brake {
            let high = engage == (*level == ActiveLevel::High);
            let r = if high { pin.set_high() } else { pin.set_low() };
            if r.is_err() {
                self.state.pin_errors = self.state.pin_errors.saturating_add(1);
            }
        }
        self.state.engaged = engage;
    }

    fn pressed(&mut self) -> bool {
        let Some((pin, level)) = &mut self.estop else { return false };
        let r = match level {
            ActiveLevel::High => pin.is_high(),
            ActiveLevel::Low => pin.is_low(),
        };
        r.unwrap_or_else(|_| {
            // An input that cannot be read is taken as pressed.
            self.state.pin_errors = self.state.pin_errors.saturating_add(1);
            true
        })
    }

    /// Once per period, before [`BusMaster::start_cycle`]: a pressed input stops the master; a
    /// stopped master engages the output for good; a master in operation releases it.
    pub fn poll<P: Profile<S, N>, S: RealField + Copy + Real, const N: usize>(
        &mut self,
        master: &mut BusMaster<P, S, N>,
    ) -> SafetyState {
        self.state.estop_pressed = self.pressed();
        let errors_before = self.state.pin_errors;
        if self.state.estop_pressed {
            master.emergency_stop_input();
        }
        let stopped = matches!(master.stage(), Stage::Stopping { .. } | Stage::Stopped | Stage::Failed);
        let engage = stopped || self.state.engaged && master.stage() != Stage::Operational;
        if engage != self.state.engaged || stopped {
            self.drive_output(engage);
        }
        if self.state.pin_errors > errors_before && !stopped {
            master.emergency_stop_input();
            self.drive_output(true);
        }
        self.state
    }
}
