//! `sin` and `cos` of all N joint angles at once, for the forward kinematics; and `atan2` in the
//! upper half plane, for the rotation error ([`angle_upper_half`]).
//!
//! One call per evaluation instead of N calls into libm: every angle goes through the same
//! straight-line code (no branch on the data), so the compiler can run several angles in one
//! vector register, and nothing leaves the firmware (on the MCU, `libm`'s `sinf`/`cosf`).
//!
//! The method is the classical one (Cody–Waite, the kernels of fdlibm):
//!
//! * `n = round(x · 2/π)` (by adding and subtracting `1.5 · 2^p`, p the mantissa width), and
//!   `r = x − n·(π/2)` with π/2 split into three parts whose products with `n` are exact, so
//!   `|r| ≤ π/4` carries the error of one rounding;
//! * `sin r = r + r³ P(r²)`, `cos r = 1 − r²/2 + r⁴ Q(r²)` (fdlibm's minimax coefficients; in
//!   `f32` the first four of each);
//! * the quadrant `n mod 4` picks `±sin r` or `±cos r`, by arithmetic rather than a branch.
//!
//! Accurate to about one unit in the last place for `|x| ≤ 10⁵` (f64) or `|x| ≤ 100` (f32).
//! When an angle is beyond that, every angle is first reduced to `x mod 2π̂` (the exact float
//! remainder by 2π̂, the float nearest 2π): that is the angle `x − k(2π̂ − 2π)`, within one unit in
//! the last place of `x` itself, so the result is the sine and cosine of an angle that rounds to
//! the input. No call leaves the firmware (libm's `sincosf`, with its table for huge arguments,
//! was 6.8 KiB of the controller's flash). A non-finite angle gives NaN.

// Every index below is a loop counter bounded by the const length of the arrays it indexes.
#![allow(clippy::indexing_slicing)]
// The constants keep the digits they are published with (each is the nearest f64 either way).
#![allow(clippy::excessive_precision)]

use nalgebra::RealField;

/// fdlibm's `__kernel_sin` coefficients S1…S6.
const SIN: [f64; 6] = [
    -1.666_666_666_666_663_2e-1,
    8.333_333_333_322_489e-3,
    -1.984_126_982_985_795e-4,
    2.755_731_370_707_006_8e-6,
    -2.505_076_025_340_686_3e-8,
    1.589_690_995_211_55e-10,
];

/// fdlibm's `__kernel_cos` coefficients C1…C6.
const COS: [f64; 6] = [
    4.166_666_666_666_660_2e-2,
    -1.388_888_888_887_411e-3,
    2.480_158_728_947_673e-5,
    -2.755_731_435_139_066_3e-7,
    2.087_572_321_298_175e-9,
    -1.135_964_755_778_819_5e-11,
];

/// π/2 in three parts of 33 bits (f64): `n · part` is exact for |n| < 2²⁰.
const PIO2_F64: [f64; 3] = [1.570_796_326_734_125_6, 6.077_100_506_303_966e-11, 2.022_266_248_711_166_5e-21];

/// π/2 in three parts for f32 (Cephes' split): `n · part` is exact for the small n used.
const PIO2_F32: [f64; 3] = [1.570_312_5, 4.837_512_969_970_703e-4, 7.549_789_954_891_882e-8];

/// `2/π`.
const TWO_OVER_PI: f64 = core::f64::consts::FRAC_2_PI;

/// `(sin x_i, cos x_i)` for every element of `x`.
#[inline]
pub fn sin_cos_all<S: RealField + Copy, const N: usize>(x: &[S; N]) -> ([S; N], [S; N]) {
    let c = |v: f64| -> S { nalgebra::convert(v) };
    let wide = S::default_epsilon() < c(1e-10);
    // 1.5 · 2^p rounds to an integer when added and subtracted (p = 52 or 23): 1.5 / ε.
    let magic = c(1.5) / S::default_epsilon();
    let (pio2, limit, terms) = if wide { (PIO2_F64, c(1e5), 6) } else { (PIO2_F32, c(100.0), 4) };
    let (p1, p2, p3) = (c(pio2[0]), c(pio2[1]), c(pio2[2]));
    let two_over_pi = c(TWO_OVER_PI);
    let (half, quarter, one, two) = (c(0.5), c(0.25), S::one(), c(2.0));
    // `!(|x| <= limit)` is also true for NaN. One test for all: a branch per angle would let the
    // compiler sink each angle's arithmetic into its own branch, one angle at a time.
    let reduced;
    let x = if x.iter().any(|&xi| !(xi.abs() <= limit)) {
        reduced = reduce(x);
        &reduced
    } else {
        x
    };
    // Each step is one pass over all N angles, so that N independent chains of arithmetic are in
    // flight at once (and neighbouring angles can share a vector register), rather than one angle
    // at a time with each step waiting for the last.
    let n = x.map(|xi| (xi * two_over_pi + magic) - magic);
    let mut r = *x;
    for (ri, &ni) in r.iter_mut().zip(&n) {
        *ri = ((*ri - ni * p1) - ni * p2) - ni * p3;
    }
    let z = r.map(|ri| ri * ri);
    let mut ps = [c(SIN[terms - 1]); N];
    let mut pc = [c(COS[terms - 1]); N];
    for k in (0..terms - 1).rev() {
        let (sk, ck) = (c(SIN[k]), c(COS[k]));
        for ((p, q), &zi) in ps.iter_mut().zip(pc.iter_mut()).zip(&z) {
            *p = *p * zi + sk;
            *q = *q * zi + ck;
        }
    }
    let mut sin = [S::zero(); N];
    let mut cos = [S::zero(); N];
    for i in 0..N {
        let (ni, ri, zi) = (n[i], r[i], z[i]);
        let sin_r = ri + ri * zi * ps[i];
        // fdlibm's cos kernel: 1 − z/2 rounded, plus what that rounding lost, plus z² Q(z).
        let hz = half * zi;
        let w = one - hz;
        let cos_r = w + (((one - w) - hz) + zi * zi * pc[i]);
        // The quadrant n mod 4 as two bits, without a branch (the angles are data: a branch on
        // them would be mispredicted): floor(n/2) = round(n/2 − 1/4) exactly for an integer n.
        let h = ((ni * half - quarter) + magic) - magic;
        let bit0 = ni - two * h;
        let bit1 = h - two * (((h * half - quarter) + magic) - magic);
        let sign = one - two * bit1;
        // Products with the exact 0, 1 and ±1 are exact.
        sin[i] = ((one - bit0) * sin_r + bit0 * cos_r) * sign;
        cos[i] = ((one - bit0) * cos_r - bit0 * sin_r) * sign;
    }
    (sin, cos)
}

/// fdlibm's `atan` coefficients aT[0…10], for |u| < 7/16.
const ATAN: [f64; 11] = [
    3.333_333_333_333_293_2e-1,
    -1.999_999_999_987_648_3e-1,
    1.428_571_427_250_346_6e-1,
    -1.111_111_040_546_235_6e-1,
    9.090_887_133_436_506_6e-2,
    -7.691_876_205_044_83e-2,
    6.661_073_137_387_531e-2,
    -5.833_570_133_790_573_5e-2,
    4.976_877_994_615_932_4e-2,
    -3.653_157_274_421_691_6e-2,
    1.628_582_011_536_578_2e-2,
];

/// The angle `θ ∈ [0, π]` with `(sin θ, cos θ) ∝ (y, x)`, for `y ≥ 0`: `atan2(y, x)` in the upper
/// half plane, without a call into `libm` and without a branch on the data.
///
/// `t = min(y, |x|) / max(y, |x|) ∈ [0, 1]`; `atan t = 2 atan u` with `u = t / (1 + √(1 + t²)) ≤
/// tan(π/8)`, where fdlibm's polynomial holds; then `θ` from `atan t` by the octant. About two ulp.
/// `y = x = 0` gives 0.
#[inline]
pub fn angle_upper_half<S: RealField + Copy>(y: S, x: S) -> S {
    let c = |v: f64| -> S { nalgebra::convert(v) };
    let one = S::one();
    let ax = x.abs();
    let (lo, hi) = (y.min(ax), y.max(ax));
    let t = if hi > S::zero() { lo / hi } else { S::zero() };
    let u = t / (one + (one + t * t).sqrt());
    let z = u * u;
    let w = z * z;
    // fdlibm: the odd and even halves of the polynomial in w.
    let s1 =
        z * (c(ATAN[0]) + w * (c(ATAN[2]) + w * (c(ATAN[4]) + w * (c(ATAN[6]) + w * (c(ATAN[8]) + w * c(ATAN[10]))))));
    let s2 = w * (c(ATAN[1]) + w * (c(ATAN[3]) + w * (c(ATAN[5]) + w * (c(ATAN[7]) + w * c(ATAN[9])))));
    let atan_t = c(2.0) * (u - u * (s1 + s2));
    let half_pi = c(core::f64::consts::FRAC_PI_2);
    // atan(y/|x|): the angle itself below the diagonal, its complement above.
    let first = if y <= ax { atan_t } else { half_pi - atan_t };
    if x >= S::zero() {
        first
    } else {
        c(core::f64::consts::PI) - first
    }
}

/// Every angle as `x mod 2π̂`, in `(−2π̂, 2π̂)` (the rare path: an angle out of range; see the
/// module docs). The remainder of floats is exact; NaN and ±∞ give NaN.
#[cold]
#[inline(never)]
fn reduce<S: RealField + Copy, const N: usize>(x: &[S; N]) -> [S; N] {
    let two_pi: S = nalgebra::convert(core::f64::consts::TAU);
    x.map(|xi| xi % two_pi)
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use std::vec::Vec;

    fn sweep(lo: f64, hi: f64, n: usize) -> impl Iterator<Item = f64> {
        (0..=n).map(move |k| lo + (hi - lo) * k as f64 / n as f64)
    }

    #[test]
    fn f64_matches_libm_to_an_ulp_or_two() {
        let mut worst = 0.0f64;
        let xs: Vec<f64> = sweep(-20.0, 20.0, 40_001)
            .chain(sweep(-1e5, 1e5, 10_001))
            .chain([0.0, -0.0, 1e-300, -1e-12, core::f64::consts::FRAC_PI_2, core::f64::consts::PI, 1e5])
            .collect();
        for chunk in xs.chunks_exact(7) {
            let a: [f64; 7] = chunk.try_into().unwrap();
            let (s, c) = sin_cos_all(&a);
            for i in 0..7 {
                let (ws, wc) = a[i].sin_cos();
                worst = worst.max((s[i] - ws).abs()).max((c[i] - wc).abs());
            }
        }
        assert!(worst <= 4.0 * f64::EPSILON, "worst {worst:e}");
    }

    #[test]
    fn f32_matches_libm() {
        let mut worst = 0.0f32;
        let xs: Vec<f32> = sweep(-100.0, 100.0, 70_001).map(|x| x as f32).collect();
        for chunk in xs.chunks_exact(7) {
            let a: [f32; 7] = chunk.try_into().unwrap();
            let (s, c) = sin_cos_all(&a);
            for i in 0..7 {
                let (ws, wc) = (f64::from(a[i])).sin_cos();
                worst = worst.max((s[i] - ws as f32).abs()).max((c[i] - wc as f32).abs());
            }
        }
        assert!(worst <= 4.0 * f32::EPSILON, "worst {worst:e}");
    }

    #[test]
    fn angle_upper_half_is_atan2() {
        let mut worst = 0.0f64;
        for k in 0..=20_000 {
            let th = core::f64::consts::PI * k as f64 / 20_000.0;
            for r in [1.0, 1e-3, 7.5] {
                let (y, x) = (r * th.sin(), r * th.cos());
                let y = y.max(0.0);
                worst = worst.max((angle_upper_half(y, x) - y.atan2(x)).abs());
            }
        }
        assert!(worst <= 4.0 * f64::EPSILON, "worst {worst:e}");
        assert_eq!(angle_upper_half(0.0, 0.0), 0.0);
        assert_eq!(angle_upper_half(0.0, -1.0), core::f64::consts::PI);
        assert!((angle_upper_half(1e-300f64, 1.0) - 1e-300).abs() < 1e-310);
        let f = angle_upper_half(0.6f32, -0.8f32);
        assert!((f - 0.6f32.atan2(-0.8)).abs() <= 2.0 * f32::EPSILON);
    }

    #[test]
    fn out_of_range_angles_are_reduced_within_an_ulp_of_the_input_and_non_finite_ones_give_nan() {
        let a = [1e6, -3e7, f64::NAN, f64::INFINITY, 0.5, 1e300, -1e5 - 1.0];
        let (s, c) = sin_cos_all(&a);
        // The angle used is within one ulp of the input: sin and cos move by at most that much.
        for i in [0, 1, 6] {
            let (ws, wc) = a[i].sin_cos();
            let tol = a[i].abs() * f64::EPSILON + 4.0 * f64::EPSILON;
            assert!((s[i] - ws).abs() <= tol && (c[i] - wc).abs() <= tol, "{}: {} {} vs {ws} {wc}", a[i], s[i], c[i]);
        }
        // Each is the kernel's answer for the exact remainder.
        for i in [0, 1, 5, 6] {
            let r = a[i] % core::f64::consts::TAU;
            assert!(r.abs() < core::f64::consts::TAU);
            let (rs, rc) = r.sin_cos();
            assert!((s[i] - rs).abs() <= 4.0 * f64::EPSILON && (c[i] - rc).abs() <= 4.0 * f64::EPSILON, "{}", a[i]);
        }
        // The angles in range are unchanged by the others' reduction.
        assert!((s[4] - 0.5f64.sin()).abs() < 1e-16 && (c[4] - 0.5f64.cos()).abs() < 1e-16);
        assert!(s[2].is_nan() && c[2].is_nan() && s[3].is_nan() && c[3].is_nan());
        let (s, c) = sin_cos_all(&[1e3f32, f32::NAN, -f32::INFINITY, f32::MAX]);
        let (ws, wc) = f64::from(1e3f32).sin_cos();
        assert!((f64::from(s[0]) - ws).abs() <= 1e-4 && (f64::from(c[0]) - wc).abs() <= 1e-4);
        assert!(s[1].is_nan() && c[1].is_nan() && s[2].is_nan() && c[2].is_nan());
        assert!(s[3].is_finite() && c[3].is_finite() && (s[3] * s[3] + c[3] * c[3] - 1.0).abs() < 1e-6);
    }
}
