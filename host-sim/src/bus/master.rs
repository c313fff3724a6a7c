//! The master's side of a bus as the host's loops drive it ([`HostMaster`]): the lockstep and
//! real-time loops of [`crate::bus::lockstep`] and [`crate::bus::realtime`] and the in-process
//! rigs run any firmware master through it. Each profile implements it for its firmware master
//! (in `crate::profiles`); a firmware master generic over its profile takes one blanket
//! implementation.

use armbus_firmware::bus::CanBus;
use armbus_protocol::RawFrame;

/// A firmware bus master, as the host drives it.
pub trait HostMaster {
    /// The start of a period at `now_us`.
    fn start_cycle(&mut self, now_us: u64);
    /// A frame from the bus at `now_us`.
    fn handle_frame(&mut self, now_us: u64, f: &RawFrame);
    /// The period's deadline at `now_us`: the law runs on what has arrived.
    fn end_cycle(&mut self, now_us: u64);
    /// Its queued frames onto `bus`.
    fn flush<B: CanBus>(&mut self, bus: &mut B);
    /// Stops as after an anomaly (the operator's stop).
    fn request_stop(&mut self);
    /// `true` once its bring-up failed.
    fn failed(&self) -> bool;
    /// `true` once it is done: stopped after a stop, or failed.
    fn finished(&self) -> bool;
    /// `true` while the law commands the drives.
    fn operational(&self) -> bool;
    /// Its count of missing answers so far.
    fn missing(&self) -> u32;
    /// Its phase, for the statistics (`{:?}`).
    fn phase_name(&self) -> String;
    /// Its stop reason, for the statistics (`{:?}`).
    fn stop_name(&self) -> Option<String>;
    /// Its phase and stop reason, for a message: `phase (reason)`.
    fn describe(&self) -> String;
    /// Which stop category it runs for which class of fault (`[stop]` of a scenario).
    fn set_stop_policy(&mut self, policy: armbus_firmware::runtime::StopPolicy);
    /// The category of the stop it runs, if it stopped (`summary.json` → `runtime` →
    /// `stop_category`).
    fn stop_category(&self) -> Option<armbus_firmware::runtime::StopCategory>;
    /// Why it can no longer bring the drives up (it stopped or failed), if so: `phase: reason`.
    fn bring_up_stopped(&self) -> Option<String>;
    /// In the hold (SS2): the affected joint (0-based) and what its drive was commanded to do.
    fn holding(&self) -> Option<(u8, armbus_firmware::runtime::AffectedDrive)>;

    /// `true`: the frames that arrive before the simulator's `sim-replied` marker are handed over
    /// at the period's start, as the master saw them on the in-process bus (the native master
    /// reads a period's replies at its end, stamped with the cycle they answer); `false`: at the
    /// master's deadline into the period.
    const REPLIES_AT_PERIOD_START: bool = false;

    /// The CAN controller went bus-off (a transport reports it): what the master does (nothing by
    /// default; the native master stops).
    fn bus_off(&mut self) {}

    /// `true` once every drive answered the present period (the native master counts its
    /// replies; `false` by default: a master that cannot tell waits for its deadline).
    fn all_replied(&self) -> bool {
        false
    }

    /// `true` when its frames of a period, `sent`, run a cycle that commands the drives (the
    /// real-time loop measures those: jitter, latencies, missed replies). By default while it is
    /// operational; the native master: when they hold its cycle-start frame.
    fn runs_cycle(&self, sent: &[RawFrame]) -> bool {
        let _ = sent;
        self.operational()
    }

    /// `true` for a frame that is a drive's state reply (the last of a cycle's times the reply
    /// latency in real time); none by default.
    fn is_reply(&self, f: &RawFrame) -> bool {
        let _ = f;
        false
    }

    /// `true`: in real time, what handling a frame queued goes out at once, not with the next
    /// period's frames (the native master: its next parameter request at bring-up, its stop on a
    /// fault frame); `false` by default.
    const FLUSH_EACH_FRAME: bool = false;

    /// `true` (the default): when a real-time run's duration is over, the master stops as after an
    /// anomaly and runs until it is done (a real arm left braked, then off, never with a torque
    /// held); `false`: the run just ends there (the native master, whose drives' watchdogs stop
    /// them).
    const STOP_AT_END: bool = true;

    /// `true` when the real-time period that just ended missed replies: `cycling`, whether it ran a
    /// cycle ([`HostMaster::runs_cycle`]); `replied`, whether [`HostMaster::all_replied`] held at the
    /// deadline; `missing_before`, [`HostMaster::missing`] at the period's start. By default when
    /// its count of missing answers grew; the native master: a cycle without every reply.
    fn missed_replies(&self, cycling: bool, replied: bool, missing_before: u32) -> bool {
        let _ = (cycling, replied);
        self.missing() > missing_before
    }

    /// Why a two-program run stopped before the recording was complete, after `periods` periods
    /// (`exhausted`: the run's period budget is used up; otherwise the master failed).
    fn run_failure(&self, periods: u64, exhausted: bool) -> String {
        let _ = exhausted;
        format!("after {periods} periods the master is in {}", self.describe())
    }
}

/// Implements [`HostMaster`] for the firmware master `$master<f64, N>` from its own methods
/// (`start_cycle`, `handle_frame`, `end_cycle`, `flush`, `request_stop`, `phase`, `stop_reason`,
/// `diagnostics`): `$failed`, `$finished`, `$operational` and `$stopped` are the patterns of its
/// phase enum for failed, done, commanding and no longer bringing up; `$missing` its diagnostics'
/// count of missing answers; `own: { .. }` the trait's provided items it overrides. (A firmware master generic over its profile takes one blanket
/// implementation instead.)
macro_rules! impl_host_master {
    ($master:ident, failed: $failed:pat, finished: $finished:pat, operational: $operational:pat,
     stopped: $stopped:pat, missing: |$d:ident| $missing:expr $(, own: { $($own:item)* })?) => {
        impl<const N: usize> $crate::bus::master::HostMaster for $master<f64, N> {
            fn start_cycle(&mut self, now_us: u64) {
                $master::start_cycle(self, now_us);
            }
            fn handle_frame(&mut self, now_us: u64, f: &armbus_protocol::RawFrame) {
                $master::handle_frame(self, now_us, f);
            }
            fn end_cycle(&mut self, now_us: u64) {
                $master::end_cycle(self, now_us);
            }
            fn flush<B: armbus_firmware::bus::CanBus>(&mut self, bus: &mut B) {
                $master::flush(self, bus);
            }
            fn request_stop(&mut self) {
                $master::request_stop(self);
            }
            fn failed(&self) -> bool {
                matches!(self.phase(), $failed)
            }
            fn finished(&self) -> bool {
                matches!(self.phase(), $finished)
            }
            fn operational(&self) -> bool {
                matches!(self.phase(), $operational)
            }
            fn missing(&self) -> u32 {
                let $d = self.diagnostics();
                $missing
            }
            fn phase_name(&self) -> String {
                format!("{:?}", self.phase())
            }
            fn stop_name(&self) -> Option<String> {
                self.stop_reason().map(|s| format!("{s:?}"))
            }
            fn describe(&self) -> String {
                format!("{:?} ({:?})", self.phase(), self.stop_reason())
            }
            fn set_stop_policy(&mut self, policy: armbus_firmware::runtime::StopPolicy) {
                $master::set_stop_policy(self, policy);
            }
            fn stop_category(&self) -> Option<armbus_firmware::runtime::StopCategory> {
                $master::stop_category(self)
            }
            fn holding(&self) -> Option<(u8, armbus_firmware::runtime::AffectedDrive)> {
                $master::holding(self)
            }
            fn bring_up_stopped(&self) -> Option<String> {
                matches!(self.phase(), $stopped).then(|| format!("{:?}: {:?}", self.phase(), self.stop_reason()))
            }
            $($($own)*)?
        }
    };
}

pub(crate) use impl_host_master;

/// The hold as `summary.json` → `runtime` → `holding` shows it: `null` unless the master holds,
/// else `{"joint": j (1-based), "affected_drive": what its drive does}`.
pub fn holding_json(h: Option<(u8, armbus_firmware::runtime::AffectedDrive)>) -> serde_json::Value {
    use armbus_firmware::runtime::AffectedDrive;
    h.map_or(serde_json::Value::Null, |(joint, drive)| {
        let what = match drive {
            AffectedDrive::Nothing => "nothing",
            AffectedDrive::Damping => "damping",
            AffectedDrive::PositionHold => "position hold",
            AffectedDrive::StopAndBrake => "stop and brake",
        };
        serde_json::json!({"joint": u32::from(joint) + 1, "affected_drive": what})
    })
}

/// A firmware master's reference generator as the scenario runner drives it (one implementation
/// for every profile's master, [`armbus_firmware::runtime::BusMaster`]): the generator's
/// configuration, the one entry point of targets, and what a run reports of them.
pub trait TargetMaster<const N: usize> {
    /// [`armbus_firmware::runtime::BusMaster::set_motion`].
    ///
    /// # Errors
    /// A configuration the generator refuses.
    fn set_motion(
        &mut self,
        config: armbus_firmware::motion::generator::Config<f64, N>,
        period_us: u32,
    ) -> Result<(), armbus_firmware::motion::generator::Refusal>;
    /// [`armbus_firmware::runtime::BusMaster::set_target`].
    ///
    /// # Errors
    /// Why the master did not take it.
    fn set_target(
        &mut self,
        target: &armbus_firmware::motion::generator::Target<f64, N>,
    ) -> Result<(), armbus_firmware::runtime::TargetError>;
    /// The generator, once a target has come.
    fn generator(&self) -> Option<&armbus_firmware::motion::generator::Generator<f64, N>>;
    /// The law's reference as of the last operational cycle.
    fn law_reference(&self) -> &armbus_firmware::law::Reference<f64, N>;
}

impl<P: armbus_firmware::runtime::Profile<f64, N>, const N: usize> TargetMaster<N>
    for armbus_firmware::runtime::BusMaster<P, f64, N>
{
    fn set_motion(
        &mut self,
        config: armbus_firmware::motion::generator::Config<f64, N>,
        period_us: u32,
    ) -> Result<(), armbus_firmware::motion::generator::Refusal> {
        armbus_firmware::runtime::BusMaster::set_motion(self, config, period_us)
    }
    fn set_target(
        &mut self,
        target: &armbus_firmware::motion::generator::Target<f64, N>,
    ) -> Result<(), armbus_firmware::runtime::TargetError> {
        armbus_firmware::runtime::BusMaster::set_target(self, target)
    }
    fn generator(&self) -> Option<&armbus_firmware::motion::generator::Generator<f64, N>> {
        armbus_firmware::runtime::BusMaster::generator(self)
    }
    fn law_reference(&self) -> &armbus_firmware::law::Reference<f64, N> {
        armbus_firmware::runtime::BusMaster::law_reference(self)
    }
}
