//! Worst-case response-time analysis of CAN frames: the revised analysis of Davis, Burns, Bril and
//! Lukkien, "Controller Area Network (CAN) schedulability analysis: Refuted, revisited and revised",
//! Real-Time Systems 35(3), 2007 (§4, eqs. 12–17), which examines every instance in the level-m
//! busy period instead of only the first (the flaw of the 1994 analysis).
//!
//! For frame `m` with worst-case transmission time `C_m`, period `T_m`, release jitter `J_m`:
//!
//! * blocking `B_m = max_{k ∈ lp(m)} C_k` (a lower-priority frame already on the bus);
//! * busy period `t_m = B_m + Σ_{k ∈ hep(m)} ⌈(t_m + J_k)/T_k⌉ C_k`;
//! * instances `Q_m = ⌈(t_m + J_m)/T_m⌉`;
//! * queueing delay of instance `q`: `w_m(q) = B_m + q C_m + Σ_{k ∈ hp(m)} ⌈(w_m(q) + J_k + τ_bit)/T_k⌉ C_k`;
//! * response time `R_m = max_q (J_m + w_m(q) − q T_m + C_m)`.
//!
//! Priority is the identifier: lower wins.

/// One periodic or sporadic frame stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Stream {
    /// Identifier (priority: lower wins).
    pub id: u32,
    /// Worst-case transmission time, ns.
    pub c_ns: u64,
    /// Period or minimum inter-arrival time, ns.
    pub t_ns: u64,
    /// Release jitter, ns.
    pub j_ns: u64,
}

/// Iterations after which a fixed point is declared divergent.
const MAX_ITER: u32 = 10_000;

/// Worst-case response time of every stream, written to `out[i]` (`None` if the level-i busy period
/// does not end, i.e. the higher-or-equal-priority load is 100 % or more, or `limit_ns` is exceeded).
/// `tau_bit_ns` is one nominal bit time. `out` shorter than `streams` gets the first results only.
pub fn response_times(streams: &[Stream], tau_bit_ns: u64, limit_ns: u64, out: &mut [Option<u64>]) {
    for (m, slot) in streams.iter().zip(out.iter_mut()) {
        *slot = response_time(streams, m, tau_bit_ns, limit_ns);
    }
}

fn ceil_div(a: u64, b: u64) -> u64 {
    if b == 0 {
        u64::MAX / 8
    } else {
        a.div_ceil(b)
    }
}

/// The least fixed point of `x = f(x)` from `start`, iterated (every `f` here is monotone); `None`
/// past `limit_ns` or [`MAX_ITER`] iterations.
fn fixed_point(start: u64, limit_ns: u64, f: impl Fn(u64) -> u64) -> Option<u64> {
    let mut x = start;
    for _ in 0..=MAX_ITER {
        let next = f(x);
        if next == x {
            return Some(x);
        }
        if next > limit_ns {
            return None;
        }
        x = next;
    }
    None
}

/// Interference of `streams` matching `which` in a window of `w` ns (each with its release jitter,
/// plus `extra_ns` of blocking slack): `Σ ⌈(w + J_k + extra) / T_k⌉ C_k`, saturating.
fn interference(streams: &[Stream], which: impl Fn(&Stream) -> bool, w: u64, extra_ns: u64) -> u64 {
    streams
        .iter()
        .filter(|k| which(k))
        .map(|k| ceil_div(w.saturating_add(k.j_ns).saturating_add(extra_ns), k.t_ns).saturating_mul(k.c_ns))
        .fold(0u64, u64::saturating_add)
}

/// Worst-case response time of stream `m` among `streams`.
pub fn response_time(streams: &[Stream], m: &Stream, tau_bit_ns: u64, limit_ns: u64) -> Option<u64> {
    let lp = |k: &Stream| k.id > m.id;
    let hp = |k: &Stream| k.id < m.id;
    let b = streams.iter().filter(|k| lp(k)).map(|k| k.c_ns).max().unwrap_or(0);
    // Level-m busy period (streams of equal identifier count as m itself).
    let t = fixed_point(m.c_ns, limit_ns, |t| b.saturating_add(interference(streams, |k| !lp(k), t, 0)))?;
    let q_max = ceil_div(t.saturating_add(m.j_ns), m.t_ns).max(1);
    let mut r_max = 0u64;
    for q in 0..q_max {
        let base = b.saturating_add(q.saturating_mul(m.c_ns));
        let w = fixed_point(base, limit_ns, |w| base.saturating_add(interference(streams, hp, w, tau_bit_ns)))?;
        let r = m.j_ns.saturating_add(w).saturating_add(m.c_ns).saturating_sub(q.saturating_mul(m.t_ns));
        r_max = r_max.max(r);
    }
    Some(r_max)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The example of Davis et al. 2007, §3 (Table 1), in bit times: three frames of 125 bits with
    /// periods 2.5, 3.5 and 3.5 ms at 125 kbit/s (τ = 8 µs, C = 1 ms). The 1994 analysis gives frame 3
    /// a response time of 3 ms; the revised analysis finds its second instance at 3.5 ms, past the
    /// 3.25 ms deadline.
    #[test]
    fn davis_example() {
        let ms = 1_000_000u64;
        let s = [
            Stream { id: 1, c_ns: ms, t_ns: 2_500_000, j_ns: 0 },
            Stream { id: 2, c_ns: ms, t_ns: 3_500_000, j_ns: 0 },
            Stream { id: 3, c_ns: ms, t_ns: 3_500_000, j_ns: 0 },
        ];
        let mut r = [None; 3];
        response_times(&s, 8_000, 100 * ms, &mut r);
        assert_eq!(r[0], Some(2 * ms));
        assert_eq!(r[1], Some(3 * ms));
        assert_eq!(r[2], Some(3_500_000));
    }

    #[test]
    fn overload_diverges() {
        let s = [Stream { id: 1, c_ns: 600, t_ns: 1000, j_ns: 0 }, Stream { id: 2, c_ns: 600, t_ns: 1000, j_ns: 0 }];
        assert_eq!(response_time(&s, &s[1], 1, 1_000_000), None);
    }
}
