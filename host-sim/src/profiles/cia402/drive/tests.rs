use super::*;
use armbus_protocol::canopen::cia402::{controlword_towards, mapping_entry};

const N: u8 = 5;
const STILL: JointSense = JointSense { q_rad: 0.0, qd_rad_s: 0.0 };

fn f(id: u16, b: &[u8]) -> RawFrame {
    RawFrame::new_standard(id, b, false, false).unwrap()
}

/// A drive past its boot-up, with the frames it sent.
fn booted() -> (Cia402Drive, Vec<RawFrame>) {
    let mut d = Cia402Drive::new(N, Cia402Options::default(), 0);
    let mut out = Vec::new();
    d.poll(999, STILL, &mut out);
    assert!(out.is_empty(), "nothing before the boot time");
    d.poll(1_000, STILL, &mut out);
    (d, out)
}

fn sdo(d: &mut Cia402Drive, now_us: u64, r: SdoRequest) -> SdoResponse {
    let mut out = Vec::new();
    d.receive(now_us, &f(0x600 + u16::from(N), &r.emit()), STILL, &mut out);
    let [a] = out.as_slice() else { panic!("one answer, got {out:?}") };
    assert_eq!(a.raw_id(), 0x585);
    SdoResponse::parse(a.payload()).unwrap()
}

fn write(d: &mut Cia402Drive, index: u16, sub: u8, v: u32, len: u8) -> Result<(), u32> {
    let a = Address { index, sub };
    match sdo(d, 0, SdoRequest::Download(a, Data::of(v, len))) {
        SdoResponse::Download(b) if b == a => Ok(()),
        SdoResponse::Abort(b, c) if b == a => Err(c),
        r => panic!("{r:?}"),
    }
}

fn read(d: &mut Cia402Drive, index: u16, sub: u8) -> Result<u32, u32> {
    let a = Address { index, sub };
    match sdo(d, 0, SdoRequest::Upload(a)) {
        SdoResponse::Upload(b, x) if b == a => Ok(x.value()),
        SdoResponse::Abort(b, c) if b == a => Err(c),
        r => panic!("{r:?}"),
    }
}

fn nmt(d: &mut Cia402Drive, c: NmtCommand, node: u8) {
    let mut out = Vec::new();
    d.receive(0, &f(0, &NmtRepr { command: c, node }.emit()), STILL, &mut out);
    assert!(out.is_empty());
}

fn sync(d: &mut Cia402Drive, sense: JointSense) -> Vec<RawFrame> {
    let mut out = Vec::new();
    d.receive(0, &f(0x080, &[]), sense, &mut out);
    out
}

fn rpdo1(d: &mut Cia402Drive, cw: u16, torque_permille: i16) {
    let mut b = cw.to_le_bytes().to_vec();
    b.extend(torque_permille.to_le_bytes());
    let mut out = Vec::new();
    d.receive(0, &f(0x205, &b), STILL, &mut out);
    assert!(out.is_empty(), "{out:?}");
}

/// Walks the drive to operation enabled by RPDO1, as a master does (one controlword per SYNC).
fn enable(d: &mut Cia402Drive) {
    let mut prev = 0;
    for _ in 0..8 {
        let Some(cw) = controlword_towards(d.state(), State::OperationEnabled, prev) else { return };
        rpdo1(d, cw, 0);
        prev = cw;
    }
    panic!("not enabled: {:?}", d.state());
}

#[test]
fn boots_into_pre_operational_and_answers_sdos() {
    let (mut d, out) = booted();
    assert_eq!(out, vec![f(0x705, &[0x00])]);
    assert_eq!(d.nmt(), Nmt::PreOperational);
    assert_eq!(d.state(), State::SwitchOnDisabled);
    assert_eq!(read(&mut d, 0x1000, 0), Ok(0x0002_0192));
    assert_eq!(read(&mut d, 0x6041, 0).map(|s| State::from_statusword(s as u16)), Ok(Some(State::SwitchOnDisabled)));
    assert_eq!(read(&mut d, 0x6076, 0), Ok(10_000));
    assert_eq!(read(&mut d, 0x4321, 0), Err(abort::NO_OBJECT));
    assert_eq!(write(&mut d, 0x6041, 0, 0, 2), Err(abort::READ_ONLY));
    assert_eq!(write(&mut d, 0x6060, 0, 8, 1), Err(abort::RANGE), "CSP is not supported");
    assert_eq!(write(&mut d, 0x6060, 0, 10, 1), Ok(()));
    assert_eq!(read(&mut d, 0x6061, 0), Ok(10));
    // A frame for another node, or a request it cannot parse, gets nothing.
    let mut out = Vec::new();
    d.receive(0, &f(0x606, &SdoRequest::Upload(Address { index: 0x1000, sub: 0 }).emit()), STILL, &mut out);
    d.receive(0, &f(0x605, &[0x21, 0, 0x10, 0, 4, 0, 0, 0]), STILL, &mut out);
    assert!(out.is_empty());
}

#[test]
fn heartbeats_at_the_producer_time() {
    let (mut d, _) = booted();
    assert_eq!(write(&mut d, 0x1017, 0, 100, 2), Ok(()));
    let mut beats = Vec::new();
    for t in (0..=350_000).step_by(1_000) {
        let mut out = Vec::new();
        d.poll(t, STILL, &mut out);
        beats.extend(out.iter().map(|f| (t, f.raw_id(), f.payload().to_vec())));
    }
    assert_eq!(beats, vec![(100_000, 0x705, vec![0x7F]), (200_000, 0x705, vec![0x7F]), (300_000, 0x705, vec![0x7F])]);
}

#[test]
fn cyclic_synchronous_torque_by_pdo() {
    let (mut d, _) = booted();
    assert_eq!(write(&mut d, 0x6060, 0, 10, 1), Ok(()));
    // PDOs only in operational.
    assert!(sync(&mut d, STILL).is_empty());
    nmt(&mut d, NmtCommand::Start, 0);
    assert_eq!(d.nmt(), Nmt::Operational);
    enable(&mut d);
    assert_eq!(d.state(), State::OperationEnabled);
    rpdo1(&mut d, 0x0F, -418);
    assert!((d.torque(10_000, STILL) - -4.18).abs() < 1e-12);
    // TPDO1 (statusword, torque actual, mode display) and TPDO2 (position, velocity) at the SYNC.
    let moving = JointSense { q_rad: 1.0, qd_rad_s: -0.5 };
    let out = sync(&mut d, moving);
    let ids: Vec<_> = out.iter().map(RawFrame::raw_id).collect();
    assert_eq!(ids, vec![0x185, 0x285]);
    let t1 = out[0].payload();
    assert_eq!(t1.len(), 5);
    let sw = u16::from_le_bytes([t1[0], t1[1]]);
    assert_eq!(State::from_statusword(sw), Some(State::OperationEnabled));
    assert_ne!(sw & status_bits::VOLTAGE_ENABLED, 0);
    assert_eq!(i16::from_le_bytes([t1[2], t1[3]]), -418);
    assert_eq!(t1[4], 10);
    let t2 = out[1].payload();
    let per_rad = f64::from(INCREMENTS_PER_REV) / core::f64::consts::TAU;
    assert_eq!(i32::from_le_bytes(t2[0..4].try_into().unwrap()), (1.0 * per_rad).round() as i32);
    assert_eq!(i32::from_le_bytes(t2[4..8].try_into().unwrap()), (-0.5 * per_rad).round() as i32);
    // The max torque clamps (and says so in the statusword).
    assert_eq!(write(&mut d, 0x6072, 0, 300, 2), Ok(()));
    rpdo1(&mut d, 0x0F, 900);
    assert!((d.torque(20_000, STILL) - 3.0).abs() < 1e-12);
    let sw = u16::from_le_bytes(sync(&mut d, STILL)[0].payload()[0..2].try_into().unwrap());
    assert_ne!(sw & status_bits::INTERNAL_LIMIT, 0);
    // A short RPDO is refused with EMCY 0x8210, the torque unchanged.
    let mut out = Vec::new();
    d.receive(0, &f(0x205, &[0x0F, 0x00]), STILL, &mut out);
    assert_eq!(out.len(), 1);
    assert_eq!(out[0].raw_id(), 0x085);
    assert_eq!(EmcyRepr::parse(out[0].payload()).map(|e| e.error_code), Some(code::PDO_LENGTH));
    assert!((d.torque(30_000, STILL) - 3.0).abs() < 1e-12);
    // Disable voltage: no torque.
    rpdo1(&mut d, 0x00, 900);
    assert_eq!(d.state(), State::SwitchOnDisabled);
    assert_eq!(d.torque(40_000, STILL), 0.0);
}

#[test]
fn pdo_mapping_follows_the_rules_of_cia_301() {
    let (mut d, _) = booted();
    let e = |o: &armbus_protocol::canopen::cia402::Object| mapping_entry(o);
    // While TPDO1 is valid its mapping cannot change.
    assert_eq!(write(&mut d, 0x1A00, 0, 0, 1), Err(abort::DEVICE_STATE));
    assert_eq!(write(&mut d, 0x1800, 1, 0x8000_0185, 4), Ok(()));
    assert_eq!(write(&mut d, 0x1A00, 1, e(&o::POSITION_ACTUAL), 4), Err(abort::DEVICE_STATE), "count first");
    assert_eq!(write(&mut d, 0x1A00, 0, 0, 1), Ok(()));
    assert_eq!(write(&mut d, 0x1A00, 1, 0x1000_0020, 4), Err(abort::NOT_MAPPABLE));
    assert_eq!(write(&mut d, 0x1A00, 1, 0x6041_0020, 4), Err(abort::NOT_MAPPABLE), "wrong size");
    for (j, x) in [o::STATUSWORD, o::POSITION_ACTUAL, o::VELOCITY_ACTUAL].iter().enumerate() {
        assert_eq!(write(&mut d, 0x1A00, j as u8 + 1, e(x), 4), Ok(()));
    }
    assert_eq!(write(&mut d, 0x1A00, 0, 3, 1), Err(abort::PDO_TOO_LONG), "80 bits");
    assert_eq!(write(&mut d, 0x1A00, 0, 2, 1), Ok(()));
    assert_eq!(write(&mut d, 0x1800, 2, 0, 1), Err(abort::RANGE), "acyclic TPDOs are not offered");
    assert_eq!(write(&mut d, 0x1800, 1, 0x185, 4), Ok(()));
    // A new identifier needs the PDO invalid first.
    assert_eq!(write(&mut d, 0x1800, 1, 0x190, 4), Err(abort::DEVICE_STATE));
    // An RPDO takes only writable objects.
    assert_eq!(write(&mut d, 0x1400, 1, 0x8000_0205, 4), Ok(()));
    assert_eq!(write(&mut d, 0x1600, 0, 0, 1), Ok(()));
    assert_eq!(write(&mut d, 0x1600, 1, e(&o::STATUSWORD), 4), Err(abort::NOT_MAPPABLE));
    nmt(&mut d, NmtCommand::Start, N);
    let out = sync(&mut d, JointSense { q_rad: 0.0, qd_rad_s: 0.0 });
    assert_eq!(out.iter().map(|f| (f.raw_id(), f.payload().len())).collect::<Vec<_>>(), vec![(0x185, 6), (0x285, 8)]);
    // RPDO1 is invalid: its frames are not taken.
    rpdo1(&mut d, 0x06, 0);
    assert_eq!(d.state(), State::SwitchOnDisabled);
}

#[test]
fn a_synchronous_rpdo_acts_at_the_next_sync() {
    let (mut d, _) = booted();
    assert_eq!(write(&mut d, 0x1400, 2, 1, 1), Ok(()));
    nmt(&mut d, NmtCommand::Start, 0);
    rpdo1(&mut d, 0x06, 0);
    assert_eq!(d.state(), State::SwitchOnDisabled, "held until the SYNC");
    sync(&mut d, STILL);
    assert_eq!(d.state(), State::ReadyToSwitchOn);
}

#[test]
fn a_missing_heartbeat_faults_the_drive_and_a_reset_clears_it() {
    let (mut d, _) = booted();
    // Watch node 1's heartbeat, 50 ms.
    assert_eq!(write(&mut d, 0x1016, 1, (1 << 16) | 50, 4), Ok(()));
    assert_eq!(write(&mut d, 0x6060, 0, 10, 1), Ok(()));
    nmt(&mut d, NmtCommand::Start, 0);
    enable(&mut d);
    let mut out = Vec::new();
    d.receive(10_000, &f(0x701, &[0x05]), STILL, &mut out);
    d.poll(59_000, STILL, &mut out);
    assert!(out.is_empty());
    assert_eq!(d.state(), State::OperationEnabled);
    d.poll(60_000, STILL, &mut out);
    assert_eq!(d.state(), State::Fault);
    let [e] = out.as_slice() else { panic!("{out:?}") };
    let e = EmcyRepr::parse(e.payload()).unwrap();
    assert_eq!((e.error_code, e.error_register), (code::HEARTBEAT, 0x11));
    assert_eq!(read(&mut d, 0x603F, 0), Ok(u32::from(code::HEARTBEAT)));
    assert_eq!(d.torque(70_000, STILL), 0.0);
    // Fault reset (rising edge of bit 7): switch on disabled, EMCY "error reset".
    let mut out = Vec::new();
    d.receive(80_000, &f(0x205, &[0x80, 0, 0, 0]), STILL, &mut out);
    assert_eq!(d.state(), State::SwitchOnDisabled);
    assert_eq!(
        out.iter().map(|f| EmcyRepr::parse(f.payload()).map(|e| e.error_code)).collect::<Vec<_>>(),
        vec![Some(0)]
    );
    assert_eq!(read(&mut d, 0x1001, 0), Ok(0));
}

#[test]
fn stored_values_survive_a_reset_and_unstored_ones_do_not() {
    let (mut d, _) = booted();
    assert_eq!(write(&mut d, 0x6072, 0, 500, 2), Ok(()));
    assert_eq!(write(&mut d, 0x1010, 1, 0x1234, 4), Err(abort::TRANSFER), "no signature");
    assert_eq!(write(&mut d, 0x1010, 1, SAVE_SIGNATURE, 4), Ok(()));
    assert_eq!(write(&mut d, 0x6072, 0, 700, 2), Ok(()));
    assert_eq!(write(&mut d, 0x1017, 0, 20, 2), Ok(()));
    nmt(&mut d, NmtCommand::ResetNode, N);
    assert_eq!(d.nmt(), Nmt::Initialising);
    let mut out = Vec::new();
    d.poll(2_000, STILL, &mut out);
    assert_eq!(out, vec![f(0x705, &[0x00])]);
    assert_eq!(read(&mut d, 0x6072, 0), Ok(500));
    assert_eq!(read(&mut d, 0x1017, 0), Ok(0));
    let mut e = d.clone();
    e.power_cycle(0);
    e.poll(1_000, STILL, &mut out);
    assert_eq!(read(&mut e, 0x6072, 0), Ok(500));
}

#[test]
fn the_velocity_mode_with_a_torque_offset_is_the_damping_path() {
    let (mut d, _) = booted();
    // K_v = 2 N·m·s/rad, target velocity 0, torque offset 50 ‰ (0.5 N·m).
    assert_eq!(write(&mut d, 0x2000, 0, 2_000_000, 4), Ok(()));
    assert_eq!(write(&mut d, 0x6060, 0, 9, 1), Ok(()));
    assert_eq!(write(&mut d, 0x60B2, 0, 50, 2), Ok(()));
    nmt(&mut d, NmtCommand::Start, 0);
    enable(&mut d);
    let v = JointSense { q_rad: 0.0, qd_rad_s: 0.25 };
    assert!((d.torque(0, v) - (0.5 - 2.0 * 0.25)).abs() < 1e-12);
    // Held until its next tick (10 kHz), then re-evaluated on the new speed.
    let w = JointSense { q_rad: 0.0, qd_rad_s: -0.25 };
    assert!((d.torque(50, w) - 0.0).abs() < 1e-12);
    assert!((d.torque(100, w) - 1.0).abs() < 1e-12);
}

#[test]
fn leaving_operational_under_torque_is_a_quick_stop_to_rest() {
    let (mut d, _) = booted();
    assert_eq!(write(&mut d, 0x6060, 0, 10, 1), Ok(()));
    nmt(&mut d, NmtCommand::Start, 0);
    enable(&mut d);
    nmt(&mut d, NmtCommand::PreOperational, 0);
    assert_eq!(d.state(), State::QuickStopActive);
    let moving = JointSense { q_rad: 0.0, qd_rad_s: 1.0 };
    assert!(d.torque(0, moving) < -1.0, "brakes");
    d.torque(100, STILL);
    assert_eq!(d.state(), State::SwitchOnDisabled);
}

#[test]
fn any_frame_is_taken_without_a_panic() {
    let (mut d, _) = booted();
    nmt(&mut d, NmtCommand::Start, 0);
    let mut x = 0x9E37_79B9u32;
    let mut out = Vec::new();
    for t in 0..200_000u64 {
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        let id = (x & 0x7FF) as u16;
        let b = x.to_le_bytes();
        let len = (x >> 28) as usize % 9;
        let data = [b[0], b[1], b[2], b[3], b[1], b[2], b[3], b[0]];
        // Keep the NMT commands rare, so that the drive spends time in every state.
        if id == 0 && t % 64 != 0 {
            continue;
        }
        d.receive(t, &f(id, &data[..len]), JointSense { q_rad: f64::from(x) * 1e-9, qd_rad_s: 0.1 }, &mut out);
        d.poll(t, STILL, &mut out);
        assert!(d.torque(t, STILL).is_finite());
        out.clear();
    }
}
