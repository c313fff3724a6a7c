//! The drive rules against the simulated drive (every rule passes), against a slow but correct
//! drive, and against the broken test doubles (each fails exactly the rule it breaks), on a virtual
//! clock (the verdicts do not depend on the machine's load); one run over the in-process
//! transport on the wall clock; `armbus conformance --bus IFACE --role drive` runs the same checks
//! on SocketCAN.

use std::time::Duration;

use armbus_protocol::NodeId;
use armbus_sim::bus::transport::pair;
use armbus_sim::conformance::{report, MAX_DEADLINE_US};
use armbus_sim::profiles::native::conformance::{check_drive, serve_drive, Quirk, VirtualDriveBus};

fn run_with(quirk: Quirk, deadline: Duration) -> Vec<armbus_sim::conformance::Check> {
    let node = NodeId::new(5).unwrap();
    check_drive(&mut VirtualDriveBus::new(node, quirk), node, deadline).unwrap()
}

fn run(quirk: Quirk) -> Vec<armbus_sim::conformance::Check> {
    // The CLI's default deadline: T − compute at 1 kHz.
    run_with(quirk, Duration::from_micros(900))
}

#[test]
fn a_slow_but_correct_drive_conforms_within_its_deadline() {
    // Answers 6 ms late, parameters 9 ms: with a 20 ms deadline every rule passes (the checker
    // waits as long as it was told, feeds the watchdog while it reads parameters, and times the
    // watchdog from the last cycle frame it sent).
    let checks = run_with(Quirk::Slow, Duration::from_millis(20));
    eprint!("{}", report(&checks));
    assert!(checks.iter().all(|c| c.pass), "{}", report(&checks));
    // With a 5 ms deadline its replies are late, and that is what fails.
    let checks = run_with(Quirk::Slow, Duration::from_millis(5));
    let failed: Vec<&str> = checks.iter().filter(|c| !c.pass).map(|c| c.name).collect();
    assert!(failed.contains(&"reply-every-sync"), "{}", report(&checks));
}

#[test]
fn the_deadline_is_checked_where_it_enters() {
    let node = NodeId::new(5).unwrap();
    for us in [0, MAX_DEADLINE_US + 1] {
        let e = check_drive(&mut VirtualDriveBus::new(node, Quirk::None), node, Duration::from_micros(us)).unwrap_err();
        assert!(e.to_string().contains("--deadline-us"), "{e}");
    }
}

#[test]
fn the_checks_run_on_the_wall_clock_too() {
    // The same checker over a real (in-process) transport, with the simulated drive in a thread:
    // a lenient deadline, since a test machine is not real time (the CLI's default is 900 µs).
    let _one_at_a_time = crate::serial();
    let node = NodeId::new(5).unwrap();
    let (mut a, mut b) = pair();
    let server = std::thread::spawn(move || serve_drive(&mut a, node, Quirk::None, Duration::from_secs(30)));
    let checks = check_drive(&mut b, node, Duration::from_millis(20)).unwrap();
    drop(b);
    server.join().unwrap().unwrap();
    eprint!("{}", report(&checks));
    // Only what load cannot change is asserted here (every rule ran; the parameter exchanges,
    // which allow a second per answer, went through); the verdicts are the virtual clock's,
    // the wall-clock ones are the SocketCAN run's (`tests/vcan/`).
    assert_eq!(checks.len(), 9, "{}", report(&checks));
    assert!(checks.iter().all(|c| !c.detail.is_empty()));
    assert!(checks.iter().any(|c| c.name == "parameters" && c.pass), "{}", report(&checks));
}

#[test]
fn the_simulated_drive_conforms() {
    let checks = run(Quirk::None);
    eprint!("{}", report(&checks));
    assert!(checks.len() >= 8);
    assert!(checks.iter().all(|c| c.pass), "{}", report(&checks));
}

#[test]
fn each_broken_drive_fails_exactly_its_rule() {
    for q in Quirk::BROKEN {
        let checks = run(q);
        let failed: Vec<&str> = checks.iter().filter(|c| !c.pass).map(|c| c.name).collect();
        eprintln!("{q:?}: fails {failed:?}");
        assert_eq!(failed, [q.breaks()], "{q:?}\n{}", report(&checks));
    }
}

/// A transport that records what the checker sends.
struct Recorded<T> {
    inner: T,
    sent: Vec<armbus_protocol::RawFrame>,
}

impl<T: armbus_sim::bus::transport::Transport> armbus_sim::bus::transport::Transport for Recorded<T> {
    fn send(&mut self, f: &armbus_protocol::RawFrame) -> Result<(), armbus_sim::bus::transport::TransportError> {
        self.sent.push(*f);
        self.inner.send(f)
    }
    fn recv(
        &mut self,
        timeout: Duration,
    ) -> Result<Option<armbus_protocol::RawFrame>, armbus_sim::bus::transport::TransportError> {
        self.inner.recv(timeout)
    }
    fn stats(&self) -> armbus_sim::bus::transport::TransportStats {
        self.inner.stats()
    }
    fn now(&self) -> Duration {
        self.inner.now()
    }
}

#[test]
fn the_checker_never_sends_a_torque_above_the_limit_it_set_and_only_after_it_took() {
    use armbus_protocol::params::ParamId;
    for quirk in [Quirk::None, Quirk::AcceptsBadCrc] {
        let node = NodeId::new(5).unwrap();
        let mut bus = Recorded { inner: VirtualDriveBus::new(node, quirk), sent: Vec::new() };
        let checks = check_drive(&mut bus, node, Duration::from_micros(900)).unwrap();
        // Every torque slot of every cycle-frame identifier, valid or malformed, read raw.
        let mut first_torque = None;
        let mut limit_read = None;
        for (k, f) in bus.sent.iter().enumerate() {
            let id = f.raw_id();
            if (0x081..=0x083).contains(&id) {
                for slot in f.payload().get(2..).unwrap_or(&[]).chunks_exact(2) {
                    let raw = i16::from_le_bytes([slot[0], slot[1]]);
                    // At the checker's scale 2^-8 N·m: never above the torque it announces, half its limit.
                    let nm = f32::from(raw) / 256.0;
                    assert!(
                        nm.abs() <= armbus_sim::profiles::native::conformance::CHECK_TORQUE_NM,
                        "{quirk:?}: {nm} N·m (raw {raw})"
                    );
                    assert!(nm.abs() <= armbus_sim::profiles::native::conformance::CHECK_TORQUE_LIMIT_NM / 2.0);
                    if raw != 0 && first_torque.is_none() {
                        first_torque = Some(k);
                    }
                }
            }
            if id == 0x285
                && f.payload().first() == Some(&1)
                && f.payload().get(1) == Some(&(ParamId::TorqueLimit as u8))
            {
                limit_read.get_or_insert(k);
            }
        }
        let (t, l) = (first_torque.expect("the malformed frames carry a torque"), limit_read.expect("limit read back"));
        assert!(l < t, "{quirk:?}: a torque (frame {t}) before the limit was read back (frame {l})");
        // The small torque still catches the drive that applies a corrupt frame's torque.
        let failed: Vec<&str> = checks.iter().filter(|c| !c.pass).map(|c| c.name).collect();
        assert_eq!(failed, [quirk.breaks()].iter().copied().filter(|s| !s.is_empty()).collect::<Vec<_>>());
    }
}
