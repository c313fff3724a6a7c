//! Damiao motor types and the ranges of their MIT-mode encodings (`docs/damiao.md` §2).
//!
//! An MIT frame carries each value as an unsigned code over a symmetric range: position 16 bits
//! over ±`P_MAX` rad, velocity 12 bits over ±`V_MAX` rad/s, torque 12 bits over ±`T_MAX` N·m,
//! `kp` 12 bits over 0..500 N·m/rad and `kd` 12 bits over 0..5 N·m·s/rad. The ranges belong to
//! the motor type and must equal the motor's `PMAX`, `VMAX`, `TMAX` registers (21–23): a master
//! that scales with other ranges commands another torque than it computed.

use crate::fixed::Real;
use crate::macros::code_enum;
use crate::Error;

code_enum! {
    /// The motor types with known MIT ranges (the numbering of `openarm_can`'s `MotorType`).
    pub enum MotorType: u8 {
        /// DM3507.
        Dm3507 = 0,
        /// DM4310 (24 V), the OpenArm wrist and gripper.
        Dm4310 = 1,
        /// DM4310 at 48 V.
        Dm4310V48 = 2,
        /// DM4340, the OpenArm J3 and J4.
        Dm4340 = 3,
        /// DM4340 at 48 V.
        Dm4340V48 = 4,
        /// DM6006.
        Dm6006 = 5,
        /// DM8006.
        Dm8006 = 6,
        /// DM8009, the OpenArm J1 and J2.
        Dm8009 = 7,
        /// DM10010L.
        Dm10010L = 8,
        /// DM10010.
        Dm10010 = 9,
    }
}

/// The ranges of one motor type's MIT encodings (each symmetric about zero, `kp` and `kd` from 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MitRanges {
    /// Position range ±`P_MAX`, rad (register 21).
    pub p_max_rad: f64,
    /// Velocity range ±`V_MAX`, rad/s (register 22).
    pub v_max_rad_s: f64,
    /// Torque range ±`T_MAX`, N·m (register 23).
    pub t_max_nm: f64,
    /// Stiffness range 0..`KP_MAX`, N·m/rad.
    pub kp_max_nm_rad: f64,
    /// Damping range 0..`KD_MAX`, N·m·s/rad.
    pub kd_max_nm_s_rad: f64,
}

/// `KP_MAX` of every type, N·m/rad.
pub const KP_MAX_NM_RAD: f64 = 500.0;
/// `KD_MAX` of every type, N·m·s/rad.
pub const KD_MAX_NM_S_RAD: f64 = 5.0;

impl MotorType {
    /// The type's MIT ranges (`docs/damiao.md` §2: `openarm_can`'s table; the DM4340's `V_MAX` is
    /// 10 rad/s since its July 2026 change, 8 before).
    pub const fn ranges(self) -> MitRanges {
        let (p, v, t) = match self {
            MotorType::Dm3507 => (12.5, 50.0, 5.0),
            MotorType::Dm4310 => (12.5, 30.0, 10.0),
            MotorType::Dm4310V48 => (12.5, 50.0, 10.0),
            MotorType::Dm4340 | MotorType::Dm4340V48 => (12.5, 10.0, 28.0),
            MotorType::Dm6006 => (12.5, 45.0, 20.0),
            MotorType::Dm8006 => (12.5, 45.0, 40.0),
            MotorType::Dm8009 => (12.5, 45.0, 54.0),
            MotorType::Dm10010L => (12.5, 25.0, 200.0),
            MotorType::Dm10010 => (12.5, 20.0, 200.0),
        };
        MitRanges {
            p_max_rad: p,
            v_max_rad_s: v,
            t_max_nm: t,
            kp_max_nm_rad: KP_MAX_NM_RAD,
            kd_max_nm_s_rad: KD_MAX_NM_S_RAD,
        }
    }

    /// The type's name as the motors' tools write it (`DM4310`, `DM4310_48V`, ...).
    pub const fn name(self) -> &'static str {
        match self {
            MotorType::Dm3507 => "DM3507",
            MotorType::Dm4310 => "DM4310",
            MotorType::Dm4310V48 => "DM4310_48V",
            MotorType::Dm4340 => "DM4340",
            MotorType::Dm4340V48 => "DM4340_48V",
            MotorType::Dm6006 => "DM6006",
            MotorType::Dm8006 => "DM8006",
            MotorType::Dm8009 => "DM8009",
            MotorType::Dm10010L => "DM10010L",
            MotorType::Dm10010 => "DM10010",
        }
    }

    /// The type of a name (case-insensitive, as [`MotorType::name`] writes it).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|t| t.name().eq_ignore_ascii_case(name))
    }
}

/// The five values of an MIT command or the three of a state reply, as unsigned codes.
pub mod bits {
    /// Position code width.
    pub const POSITION: u32 = 16;
    /// Velocity code width.
    pub const VELOCITY: u32 = 12;
    /// Torque code width.
    pub const TORQUE: u32 = 12;
    /// `kp` code width.
    pub const KP: u32 = 12;
    /// `kd` code width.
    pub const KD: u32 = 12;
}

/// One linear encoding: `code = trunc((clamp(x) − min) · (2^bits − 1) / (max − min))` and
/// `x = code · (max − min) / (2^bits − 1) + min`, as the motors' reference code (the MIT
/// cheetah's `float_to_uint`) computes them, in the scalar `S`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Linear {
    /// Lower end.
    pub min: f64,
    /// Upper end.
    pub max: f64,
    /// Code width, bits (1..=16).
    pub bits: u32,
}

impl Linear {
    /// The largest code.
    pub const fn max_code(&self) -> u16 {
        ((1u32 << self.bits) - 1) as u16
    }

    /// The code of `x`, clamped to the range first; `saturated` when the clamp changed it.
    ///
    /// # Errors
    /// [`Error::NonFinite`] for NaN or an infinity (nothing is encoded).
    pub fn encode<S: Real>(&self, x: S, field: &'static str) -> Result<(u16, bool), Error> {
        self.code_of(x, S::from_f64(0.0), field)
    }

    /// The code nearest to `x` (clamped first), `saturated` as for [`Linear::encode`]: what a
    /// master sends to remove the truncation's bias of half a step (the motor decodes either the
    /// same way).
    ///
    /// # Errors
    /// [`Error::NonFinite`] for NaN or an infinity.
    pub fn encode_nearest<S: Real>(&self, x: S, field: &'static str) -> Result<(u16, bool), Error> {
        self.code_of(x, S::from_f64(0.5), field)
    }

    /// `trunc((clamp(x) − min) · (2^bits − 1) / (max − min) + offset)`, and whether the clamp
    /// changed `x`.
    fn code_of<S: Real>(&self, x: S, offset: S, field: &'static str) -> Result<(u16, bool), Error> {
        if !x.finite() {
            return Err(Error::NonFinite { field });
        }
        let (lo, hi) = (S::from_f64(self.min), S::from_f64(self.max));
        let clamped = if x < lo {
            lo
        } else if x > hi {
            hi
        } else {
            x
        };
        let steps = S::from_i64(i64::from(self.max_code()));
        let code = ((clamped - lo) * steps / (hi - lo) + offset).trunc_i64();
        Ok((code.clamp(0, i64::from(self.max_code())) as u16, clamped != x))
    }

    /// The middle of the values that truncate to `code` (the top code: the range's end, the only
    /// value it holds): the unbiased reading of a truncated code.
    pub fn decode_midpoint<S: Real>(&self, code: u16) -> S {
        let c = code & self.max_code();
        if c == self.max_code() {
            return self.decode(c);
        }
        let (lo, hi) = (S::from_f64(self.min), S::from_f64(self.max));
        let x = S::from_i64(i64::from(c)) + S::from_f64(0.5);
        x * (hi - lo) / S::from_i64(i64::from(self.max_code())) + lo
    }

    /// The value of `code` (only its low `bits` bits are read).
    pub fn decode<S: Real>(&self, code: u16) -> S {
        let (lo, hi) = (S::from_f64(self.min), S::from_f64(self.max));
        let c = S::from_i64(i64::from(code & self.max_code()));
        c * (hi - lo) / S::from_i64(i64::from(self.max_code())) + lo
    }

    /// The value of one code step (the encoding's resolution).
    pub fn step(&self) -> f64 {
        (self.max - self.min) / f64::from(self.max_code())
    }
}

/// The encodings of one motor type: what the master and the simulated motor scale with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MitScale {
    /// Position, rad.
    pub position: Linear,
    /// Velocity, rad/s.
    pub velocity: Linear,
    /// Torque, N·m.
    pub torque: Linear,
    /// Stiffness, N·m/rad.
    pub kp: Linear,
    /// Damping, N·m·s/rad.
    pub kd: Linear,
}

impl MitScale {
    /// The encodings over `r`.
    pub const fn new(r: MitRanges) -> Self {
        Self {
            position: Linear { min: -r.p_max_rad, max: r.p_max_rad, bits: bits::POSITION },
            velocity: Linear { min: -r.v_max_rad_s, max: r.v_max_rad_s, bits: bits::VELOCITY },
            torque: Linear { min: -r.t_max_nm, max: r.t_max_nm, bits: bits::TORQUE },
            kp: Linear { min: 0.0, max: r.kp_max_nm_rad, bits: bits::KP },
            kd: Linear { min: 0.0, max: r.kd_max_nm_s_rad, bits: bits::KD },
        }
    }

    /// The encodings of a motor type.
    pub const fn of(t: MotorType) -> Self {
        Self::new(t.ranges())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_codes_and_midpoint_readings_have_no_bias() {
        let s = MitScale::of(MotorType::Dm8009);
        let step = s.torque.step();
        // 0 N·m: truncation gives 2047 (−step/2), the nearest code is 2048 (+step/2).
        assert_eq!(s.torque.encode(0.0f64, "t"), Ok((2047, false)));
        assert_eq!(s.torque.encode_nearest(0.0f64, "t"), Ok((2048, false)));
        assert_eq!(s.torque.encode_nearest(54.0f64, "t"), Ok((4095, false)));
        assert_eq!(s.torque.encode_nearest(-60.0f64, "t"), Ok((0, true)));
        assert_eq!(s.torque.encode_nearest(f64::INFINITY, "t"), Err(Error::NonFinite { field: "t" }));
        // Over many values the nearest code is within half a step, both ways; truncation is always
        // below by up to a step (its mean error −step/2).
        let (mut sum_near, mut sum_trunc) = (0.0, 0.0);
        for i in 0..1000 {
            let x = -20.0 + 0.0371 * f64::from(i);
            let (n, _) = s.torque.encode_nearest(x, "t").unwrap();
            let (t, _) = s.torque.encode(x, "t").unwrap();
            let (dn, dt) = (s.torque.decode::<f64>(n) - x, s.torque.decode::<f64>(t) - x);
            assert!(dn.abs() <= 0.5 * step + 1e-12 && dt <= 1e-12 && dt > -step - 1e-12);
            // The midpoint reading of a truncated code is within half a step.
            assert!((s.torque.decode_midpoint::<f64>(t) - x).abs() <= 0.5 * step + 1e-12);
            sum_near += dn;
            sum_trunc += dt;
        }
        assert!((sum_near / 1000.0).abs() < 0.05 * step, "{}", sum_near / 1000.0);
        assert!((sum_trunc / 1000.0 + 0.5 * step).abs() < 0.05 * step, "{}", sum_trunc / 1000.0);
        // The top code holds only the range's end; the midpoint of code 2047 is 0.
        assert_eq!(s.torque.decode_midpoint::<f64>(4095), 54.0);
        assert!(s.velocity.decode_midpoint::<f64>(2047).abs() < 1e-12);
    }

    #[test]
    fn truncation_and_range_ends() {
        let s = MitScale::of(MotorType::Dm4310);
        // The range ends are the code ends, and the clamp is flagged.
        assert_eq!(s.torque.encode(10.0f64, "t"), Ok((4095, false)));
        assert_eq!(s.torque.encode(-10.0f64, "t"), Ok((0, false)));
        assert_eq!(s.torque.encode(11.0f64, "t"), Ok((4095, true)));
        assert_eq!(s.torque.encode(f64::NAN, "t"), Err(Error::NonFinite { field: "t" }));
        // Zero is not a code: 2047.5 truncates to 2047, which decodes to −step/2.
        assert_eq!(s.torque.encode(0.0f64, "t"), Ok((2047, false)));
        let z: f64 = s.torque.decode(2047);
        assert!((z + s.torque.step() / 2.0).abs() < 1e-12, "{z}");
        // Truncation, not rounding: just under a code boundary stays below it.
        let x = s.kd.decode::<f64>(100) - 1e-9;
        assert_eq!(s.kd.encode(x, "kd"), Ok((99, false)));
        // Decoding reads only the code's bits.
        assert_eq!(s.kd.decode::<f64>(0xF000), 0.0);
    }

    #[test]
    fn names_round_trip() {
        for t in MotorType::ALL {
            assert_eq!(MotorType::from_name(t.name()), Some(*t));
            assert_eq!(MotorType::from_raw(*t as u8), Some(*t));
        }
        assert_eq!(MotorType::from_name("dm8009"), Some(MotorType::Dm8009));
        assert_eq!(MotorType::from_name("DM9999"), None);
    }
}
