//! The control period: held in µs, as the bus carries it (`control_period_us`), converted to the
//! clocks' µs (`u64`) and to seconds here and nowhere else.

use nalgebra::RealField;

/// A control period, µs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Period {
    us: u32,
}

impl Period {
    /// A period of `us` µs.
    pub const fn from_us(us: u32) -> Self {
        Self { us }
    }

    /// µs, as the parameter carries it.
    pub const fn us(self) -> u32 {
        self.us
    }

    /// µs on the clocks' scale (timestamps are `u64` µs).
    pub const fn clock_us(self) -> u64 {
        self.us as u64
    }

    /// Seconds, in f64.
    pub fn seconds_f64(self) -> f64 {
        f64::from(self.us) * 1e-6
    }

    /// Seconds, in the scalar of the controller.
    pub fn seconds<S: RealField + Copy>(self) -> S {
        nalgebra::convert(self.seconds_f64())
    }

    /// The number of whole periods nearest to `duration_s` seconds (0 for a non-finite or negative
    /// duration, and for a zero period; saturating at `u64::MAX`).
    pub fn cycles_in(self, duration_s: f64) -> u64 {
        let n = nalgebra::ComplexField::round(duration_s * 1e6 / f64::from(self.us));
        if n.is_finite() && n > 0.0 {
            n as u64
        } else {
            0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn converts_once() {
        let p = Period::from_us(1000);
        assert_eq!((p.us(), p.clock_us()), (1000, 1000));
        assert_eq!(p.seconds_f64(), 1e-3);
        assert_eq!(p.seconds::<f32>(), 1e-3f32);
        assert_eq!(p.cycles_in(5.0), 5000);
        assert_eq!(Period::from_us(0).cycles_in(1.0), 0);
        assert_eq!(p.cycles_in(f64::NAN), 0);
        assert_eq!(p.cycles_in(-1.0), 0);
    }
}
