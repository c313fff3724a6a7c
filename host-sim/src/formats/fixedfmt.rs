//! Fixed-point decimal text of an `f64`, byte for byte what `format!("{v:.D$}")` writes, for the
//! recorder's CSV (31 numbers per row): the standard formatter's exact path costs ~60 ns a number.
//!
//! `|v| = i + f` splits exactly (the fraction f keeps v's binary exponent); f is exact in binary,
//! `f = m · 2^e`, so `f · 10^D = m · 10^D · 2^e` is an integer below 2⁸³ (`D ≤ 9`) shifted right
//! by `−e`, and the rounding — half to even, as the standard library rounds — is decided exactly
//! on the bits shifted out (a carry goes to i). Anything else (a larger
//! magnitude, a non-finite value, more decimals) goes to the standard formatter.

use std::fmt::Write;

/// `10^d` for `d ≤ 9`.
const POW10: [u64; 10] = [1, 10, 100, 1_000, 10_000, 100_000, 1_000_000, 10_000_000, 100_000_000, 1_000_000_000];

/// Appends `v` with `decimals` digits after the point, as `write!(out, "{v:.decimals$}")`.
pub fn push_fixed(out: &mut String, v: f64, decimals: usize) {
    let Some(&scale) = POW10.get(decimals) else {
        let _ = write!(out, "{v:.decimals$}");
        return;
    };
    if decimals == 0 || !v.is_finite() || v.abs() >= 9_007_199_254_740_992.0 {
        let _ = write!(out, "{v:.decimals$}");
        return;
    }
    // |v| = int + frac with both parts exact (the fraction keeps v's binary exponent); only the
    // fraction needs the wide product, and no 128-bit division is needed.
    let a = v.abs();
    let int_part = a.trunc();
    let mut int = int_part as u64;
    let mut digits = round_scaled(a - int_part, scale);
    if digits == scale {
        int += 1;
        digits = 0;
    }
    if v.is_sign_negative() {
        out.push('-');
    }
    push_u64(out, int, 1);
    out.push('.');
    push_u64(out, digits, decimals);
}

/// `round_half_even(f · scale)` for `0 ≤ f < 1` exactly, from the bits of `f`.
fn round_scaled(f: f64, scale: u64) -> u64 {
    let bits = f.to_bits();
    let exp_bits = ((bits >> 52) & 0x7ff) as i32;
    let frac = bits & ((1u64 << 52) - 1);
    let (m, e) = if exp_bits == 0 { (frac, -1074) } else { (frac | (1u64 << 52), exp_bits - 1075) };
    // f < 1, so e < 0; m · scale < 2⁸³.
    let s = e.unsigned_abs();
    if s >= 128 {
        return 0;
    }
    let p = u128::from(m) * u128::from(scale);
    let q = (p >> s) as u64;
    let r = p & ((1u128 << s) - 1);
    let half = 1u128 << (s - 1);
    if r > half || (r == half && q & 1 == 1) {
        q + 1
    } else {
        q
    }
}

/// Decimal digits of `x`, zero-padded to at least `width`.
fn push_u64(out: &mut String, mut x: u64, width: usize) {
    let mut buf = [b'0'; 24];
    let mut i = buf.len();
    while x > 0 || buf.len() - i < width {
        i -= 1;
        if let Some(b) = buf.get_mut(i) {
            *b = b'0' + (x % 10) as u8;
        }
        x /= 10;
    }
    for &b in buf.get(i..).unwrap_or(&[]) {
        out.push(char::from(b));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(v: f64, d: usize) {
        let mut have = String::new();
        push_fixed(&mut have, v, d);
        assert_eq!(have, format!("{v:.d$}"), "{v:e} ({:#x}) .{d}", v.to_bits());
    }

    #[test]
    fn ties_signs_and_edges_as_the_standard_formatter() {
        for v in [
            0.0,
            -0.0,
            0.0009765625,
            0.0029296875,
            -0.0029296875,
            2.5,
            3.5,
            0.25,
            1.0000005,
            -1e-12,
            5e-324,
            -5e-324,
            1e-300,
            0.999_999_999_5,
            9.999_999_999_5,
            123_456.789_012_345,
            9_007_199_254_740_991.0,
            9_007_199_254_740_992.0,
            1e300,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ] {
            for d in [1, 3, 6, 9, 12] {
                check(v, d);
            }
        }
    }

    #[test]
    fn random_values_as_the_standard_formatter() {
        let mut x: u64 = 0x2545_f491_4f6c_dd1d;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        for _ in 0..300_000 {
            let r = next();
            // Uniform bit patterns (every exponent) and values of the recorder's magnitudes.
            let v = if r & 1 == 0 {
                f64::from_bits(next())
            } else {
                ((next() >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 10f64.powi((r >> 1) as i32 % 8)
            };
            check(v, 6);
            check(v, 9);
        }
        // Exact ties of 9 decimals: odd multiples of 2^-10 … 2^-30 over 10^-9 steps.
        for k in 0..20_000u64 {
            let v = (2 * k + 1) as f64 / 1024.0 / 1_000_000_000.0 * 1e9 / 1024.0;
            check(v, 9);
            check(-v, 6);
        }
    }
}
