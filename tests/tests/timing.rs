//! The timing model against frames worked out by hand from the ISO 11898-1 rules, and the budget
//! against a hand calculation.

use armbus_protocol::timing::{
    budget, exact_bits, for_each_bit, worst_case_bits, BitKind, BitRates, BudgetConfig, FrameFormat, Phase, Role,
};
use armbus_protocol::BusKind;

const CBFF: FrameFormat = FrameFormat::Classic { extended: false };
const FBFF_BRS: FrameFormat = FrameFormat::Fd { extended: false, brs: true };

/// The stuffed region of a frame as text: `0`/`1` field bits, `S`/`s` dominant/recessive dynamic
/// stuff bits, `F`/`f` fixed stuff bits; the 13 trailer bits are left off.
fn render(format: FrameFormat, id: u32, data: &[u8]) -> String {
    let mut s = String::new();
    for_each_bit(format, id, data, |b| {
        s.push(match (b.kind, b.value) {
            (BitKind::Field, false) => '0',
            (BitKind::Field, true) => '1',
            (BitKind::DynamicStuff, false) => 'S',
            (BitKind::DynamicStuff, true) => 's',
            (BitKind::FixedStuff, false) => 'F',
            (BitKind::FixedStuff, true) => 'f',
        })
    })
    .unwrap();
    s.truncate(s.len() - 13);
    s
}

#[test]
fn classic_all_zero_frame() {
    // Identifier 0, no data: SOF, 11 identifier bits, RTR, IDE, r0 and the 4 DLC bits are all
    // dominant, and the CRC-15 of 19 zeros is 0, so the stuffed region is 34 zeros. A recessive stuff
    // bit follows every fifth zero: 6 of them, and 34 + 6 + 13 = 53 bits.
    assert_eq!(render(CBFF, 0x000, &[]), "00000s00000s00000s00000s00000s00000s0000");
    let b = exact_bits(CBFF, 0x000, &[]).unwrap();
    assert_eq!((b.total(), b.dynamic_stuff, b.data), (53, 6, 0));
}

#[test]
fn classic_frames_with_data() {
    // 0x555, data 00 FF: SOF 0, id 10101010101, RTR/IDE/r0 000 and DLC 00|10 — the five zeros get a
    // stuff bit inside the DLC; data 00000000 gets one after its fifth zero; the eight ones of 0xFF
    // one after their fifth; CRC-15 = 0x10B1 needs none. 2·8 + 34 + 3 + 13 = 66 bits.
    assert_eq!(render(CBFF, 0x555, &[0x00, 0xFF]), "01010101010100000s100000s000011111S111001000010110001");
    assert_eq!(exact_bits(CBFF, 0x555, &[0x00, 0xFF]).unwrap().total(), 66);
    // 0x7FF with eight 0xFF bytes: long recessive runs, a stuff bit every 4 bits after the first 5;
    // CRC-15 = 0x4C89. 15 stuff bits, 126 bits in all (worst case for 8 bytes: 135).
    assert_eq!(
        render(CBFF, 0x7FF, &[0xFF; 8]),
        "011111S11111S1000100011111S11111S11111S11111S11111S11111S11111S11111S11111S11111S11111S11111S11111S00110010001001"
    );
    let b = exact_bits(CBFF, 0x7FF, &[0xFF; 8]).unwrap();
    assert_eq!((b.total(), b.dynamic_stuff), (126, 15));
}

#[test]
fn fd_empty_frame_with_brs() {
    // Identifier 0, no data, BRS. SOF + 11 id + RRS + IDE are 14 zeros (stuff after the 5th and 10th),
    // FDF 1, res 0, BRS 1 — the rate switches — ESI 0 and DLC 0000 are five zeros, so a third
    // dynamic stuff bit follows, at the data rate. Stuff count 3 → Gray 010, parity 1. Then the fixed
    // stuff bits: one before the stuff count and one after every 4 bits of stuff count + CRC-17
    // (21 bits): 6. Nominal: 17 + 2 stuff + 13 trailer = 32; data: 5 + 1 + 4 + 17 + 6 = 33.
    let s = render(FBFF_BRS, 0x000, &[]);
    assert!(s.starts_with("00000s00000s0000101" /* ..BRS */), "{s}");
    assert!(s.starts_with("00000s00000s000010100000sF0101"), "stuff count field: {s}");
    let b = exact_bits(FBFF_BRS, 0x000, &[]).unwrap();
    assert_eq!((b.nominal, b.data, b.dynamic_stuff, b.fixed_stuff), (32, 33, 3, 6));
    // Every fixed stuff bit is the complement of the bit before it, and they sit 4 bits apart.
    let crc_field: Vec<char> = s.chars().skip_while(|c| *c != 'F').collect();
    for (k, c) in crc_field.iter().enumerate() {
        assert_eq!(k % 5 == 0, *c == 'F' || *c == 'f', "fixed stuff positions in {s}");
    }
    assert_eq!(crc_field.len(), 4 + 17 + 6);
}

#[test]
fn exact_is_bounded_by_worst_case() {
    let mut x = 0x9E37_79B9u32;
    let mut next = || {
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        x
    };
    for format in [
        CBFF,
        FrameFormat::Classic { extended: true },
        FBFF_BRS,
        FrameFormat::Fd { extended: false, brs: false },
        FrameFormat::Fd { extended: true, brs: true },
    ] {
        let (ext, lens): (bool, &[usize]) = match format {
            FrameFormat::Classic { extended } => (extended, &[0, 1, 2, 3, 4, 5, 6, 7, 8]),
            FrameFormat::Fd { extended, .. } => (extended, &[0, 1, 8, 12, 16, 20, 24, 32, 48, 64]),
        };
        for &len in lens {
            let w = worst_case_bits(format, len);
            let mut max_seen = 0;
            for trial in 0..300 {
                // Random payloads, and payloads of long equal runs that stuff the most.
                let data: Vec<u8> = (0..len).map(|_| if trial % 3 == 0 { 0x0F } else { next() as u8 }).collect();
                let id = next() & if ext { 0x1FFF_FFFF } else { 0x7FF };
                let e = exact_bits(format, id, &data).unwrap();
                assert!(e.nominal <= w.nominal && e.data <= w.data, "{format:?} len {len}: {e:?} > {w:?}");
                max_seen = max_seen.max(e.total());
            }
            let unstuffed = w.total() - w.dynamic_stuff;
            assert!(max_seen > unstuffed, "{format:?} len {len}: no frame was ever stuffed");
        }
    }
}

#[test]
fn fd_phases() {
    let e = exact_bits(FrameFormat::Fd { extended: false, brs: false }, 0x101, &[0; 8]).unwrap();
    assert_eq!(e.data, 0, "without BRS every bit is at the nominal rate");
    let mut seen_data = false;
    for_each_bit(FBFF_BRS, 0x101, &[0; 8], |b| {
        if b.phase == Phase::Data {
            seen_data = true;
        } else {
            assert!(!seen_data || b.kind == BitKind::Field && b.value, "only the recessive trailer follows");
        }
    })
    .unwrap();
}

#[test]
fn budget_against_hand_calculation() {
    // CAN FD, 1 Mbit/s / 5 Mbit/s, 7 joints at 1 kHz.
    // Cycle frame (16 bytes, BRS), worst case: 22 + 128 = 150 dynamically stuffed bits → 37 stuff,
    // 3 of them before BRS. Nominal 17 + 3 + 13 = 33 bits = 33 µs; data 5 + 128 + 34 + 4 + 17 + 6 =
    // 194 bits = 38.8 µs. Total 71.8 µs.
    // State frame (8 bytes, BRS): 86 stuffed bits → 21 stuff; data 5 + 64 + 18 + 4 + 17 + 6 = 114 bits
    // = 22.8 µs; total 55.8 µs. Heartbeat (classic, 2 bytes): 34 + 16 + 13 + 12 = 75 µs every 100 ms.
    // Worst-case load = (71.8 + 7 · 55.8) / 1000 + 7 · 75 / 100 000 = 0.4624 + 0.00525 = 0.46765.
    let b = budget(&BudgetConfig::new(BusKind::Fd { brs: true })).unwrap();
    let cyc = b.frames().find(|f| f.role == Role::Cycle(0)).unwrap();
    assert_eq!((cyc.worst.nominal, cyc.worst.data), (33, 194));
    assert!((cyc.worst_us - 71.8).abs() < 1e-9);
    let st = b.frames().find(|f| matches!(f.role, Role::State(_))).unwrap();
    assert!((st.worst_us - 55.8).abs() < 1e-9);
    assert!((b.worst_case_load - 0.46765).abs() < 1e-9, "{}", b.worst_case_load);
    assert!(b.worst_case_load <= 0.50 && b.feasible);

    // Classic CAN 1 Mbit/s, 500 Hz: cycle frames of 8, 8 and 4 bytes (135, 135, 95 bits) and seven
    // 8-byte state frames (135 bits each): 1310 µs per 2000 µs cycle; + heartbeats:
    // 0.655 + 0.00525 = 0.66025.
    let mut c = BudgetConfig::new(BusKind::Classic);
    c.rate_hz = 500;
    let b = budget(&c).unwrap();
    assert!((b.cycle_worst_us - 1310.0).abs() < 1e-9);
    assert!((b.worst_case_load - 0.66025).abs() < 1e-9, "{}", b.worst_case_load);
    assert!(b.worst_case_load <= 0.70 && b.feasible);
    // Response time of the last state frame, by hand: cycle frame 0 has R = 10 (jitter) + 135
    // (blocking) + 135 = 280 µs, so states are released with jitter 280 + 50 = 330 µs. State 7 waits
    // for blocking 135, three cycle frames 365 and six states 810: w = 1310; R = 330 + 1310 + 135 =
    // 1775 µs ≤ D = 2000 − 100.
    let s7 = b.frames().find(|f| matches!(f.role, Role::State(n) if n.get() == 7)).unwrap();
    assert_eq!(s7.response_us, Some(1775.0));

    // Classic at 1 kHz cannot fit: 1310 µs of frames in a 1000 µs period.
    c.rate_hz = 1000;
    let b = budget(&c).unwrap();
    assert!(!b.feasible && b.worst_case_load > 1.0);
    // Slower data rate: the FD frames grow and more rides on each bit.
    let mut slow = BudgetConfig::new(BusKind::Fd { brs: true });
    slow.rates = BitRates { nominal_bps: 500_000, data_bps: 2_000_000 };
    assert!(budget(&slow).unwrap().worst_case_load > 0.5);
}

/// A budget configuration from every field at once.
#[allow(clippy::too_many_arguments)]
fn config(
    fd: bool,
    joints: usize,
    rate_hz: u32,
    nominal: u32,
    data: u32,
    compute: u32,
    latency: u32,
    jitter: u32,
    hb: u32,
) -> BudgetConfig {
    let mut c = BudgetConfig::new(if fd { BusKind::Fd { brs: true } } else { BusKind::Classic });
    c.joints = joints;
    c.rate_hz = rate_hz;
    c.rates = BitRates { nominal_bps: nominal, data_bps: data };
    c.compute_us = compute;
    c.drive_latency_us = latency;
    c.master_jitter_us = jitter;
    c.heartbeat_ms = hb;
    c
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(300))]
    /// No configuration makes the budget panic (debug builds check every overflow): it is a report
    /// or a refusal naming the field.
    #[test]
    fn budget_never_panics(
        fd in proptest::bool::ANY,
        joints in 0usize..40,
        (rate_hz, nominal, data) in proptest::prelude::any::<(u32, u32, u32)>(),
        (compute, latency, jitter, hb) in proptest::prelude::any::<(u32, u32, u32, u32)>(),
    ) {
        if let Ok(b) = budget(&config(fd, joints, rate_hz, nominal, data, compute, latency, jitter, hb)) {
            proptest::prop_assert!(b.worst_case_load.is_finite() && b.worst_case_load >= 0.0);
        }
    }

    /// Within the accepted rates, extreme latencies, jitters and heartbeats still give a report.
    #[test]
    fn budget_in_range_is_a_report(
        fd in proptest::bool::ANY,
        joints in 1usize..=31,
        rate_hz in 1u32..=20_000,
        nominal in 10_000u32..=1_000_000,
        data in 10_000u32..=10_000_000,
        (compute, latency, jitter) in proptest::prelude::any::<(u32, u32, u32)>(),
        hb in 1u32..=u32::MAX,
    ) {
        let b = budget(&config(fd, joints, rate_hz, nominal, data, compute, latency, jitter, hb));
        proptest::prop_assert!(b.is_ok(), "{b:?}");
    }
}
