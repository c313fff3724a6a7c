//! The conformance suite, tested: against the simulated drive and the firmware master every rule
//! passes; against each deliberately broken test double exactly the rule it breaks fails. The drive
//! checks over the in-process transport, the master checks on a virtual clock; `tests/vcan/` runs
//! the same checks on SocketCAN (`armbus conformance --bus vcan0 ...`).

mod drive;
mod master;

/// The drive checks time real-time behaviour (reply deadlines, the watchdog): one at a time, so
/// that they do not load the machine for each other.
pub fn serial() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}
