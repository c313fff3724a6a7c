//! The drive rules against the simulated drive (every rule passes) and against the
//! broken test doubles (each fails exactly the rule it breaks), over the in-process transport;
//! `armbus conformance --bus IFACE --role drive` runs the same checks on SocketCAN.

use std::time::Duration;

use armbus_protocol::NodeId;
use armbus_sim::bus::transport::pair;
use armbus_sim::conformance::{check_drive, report, serve_drive, Quirk};

fn run(quirk: Quirk) -> Vec<armbus_sim::conformance::Check> {
    let node = NodeId::new(5).unwrap();
    let (mut a, mut b) = pair();
    let server = std::thread::spawn(move || serve_drive(&mut a, node, quirk, Duration::from_secs(30)));
    // Lenient reply deadline: a test machine is not real time (the CLI's default is 900 µs).
    let checks = check_drive(&mut b, node, Duration::from_millis(20)).unwrap();
    drop(b);
    server.join().unwrap().unwrap();
    checks
}

#[test]
fn the_simulated_drive_conforms() {
    let _one_at_a_time = crate::serial();
    let checks = run(Quirk::None);
    eprint!("{}", report(&checks));
    assert!(checks.len() >= 7);
    assert!(checks.iter().all(|c| c.pass), "{}", report(&checks));
}

#[test]
fn each_broken_drive_fails_exactly_its_rule() {
    let _one_at_a_time = crate::serial();
    for q in Quirk::BROKEN {
        let checks = run(q);
        let failed: Vec<&str> = checks.iter().filter(|c| !c.pass).map(|c| c.name).collect();
        eprintln!("{q:?}: fails {failed:?}");
        assert_eq!(failed, [q.breaks()], "{q:?}\n{}", report(&checks));
    }
}
