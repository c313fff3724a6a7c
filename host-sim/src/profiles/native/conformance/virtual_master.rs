//! The firmware master on a virtual clock, for the master checks in one process
//! (`armbus conformance --bus in-process --role master`).
//!
//! [`VirtualMaster`] is a [`SessionBus`]: the master's cycle is stepped by the checker's own
//! clock, exactly as `armbus control --realtime` paces it on the wall clock (a cycle frame at every
//! release, the replies until all are in or the deadline `T − compute`, the law, the torques for the
//! next cycle; whatever handling a frame queued goes out at once), but with time that passes only
//! when the checker waits. The drives' answers reach the master at the instant the checker sends
//! them. So the verdicts are the same on a loaded machine as on an idle one; the wall-clock figures
//! belong to the real-time runs on SocketCAN (`docs/runtime.md`).

use std::collections::VecDeque;
use std::sync::Arc;
use std::time::Duration;

use armbus_firmware::runtime::Master;
use armbus_protocol::RawFrame;

use crate::bus::lockstep::Outbox;
use crate::conformance::SessionBus;
use crate::formats::scenario::Scenario;
use crate::formats::urdf::Chain;
use crate::rig::twoproc::{build_master, ControlOptions, FrameTamper, MasterTamper};
use crate::Error;

/// Joints of the master under test (the master checks play the default arm's seven drives).
const N: usize = 7;

/// One session's master and its cycle, on the virtual clock (µs since the session began).
struct Run {
    master: Master<f64, N>,
    frames: Option<Box<dyn FrameTamper>>,
    clock_us: u64,
    compute_us: u64,
    now_us: u64,
    next_release_us: u64,
    deadline_us: Option<u64>,
    cycling: bool,
    /// The master's frames on the bus, with the time each goes out.
    outbox: VecDeque<(u64, RawFrame)>,
}

impl Run {
    /// Puts what the master queued on the bus at `t_us` (held back as its tamper says).
    fn emit(&mut self, t_us: u64) {
        let mut ob = Outbox::default();
        self.master.flush(&mut ob);
        let mut at = t_us;
        for f in ob.0 {
            let (g, hold_us) = match &mut self.frames {
                Some(x) => x.outgoing(&f),
                None => (f, 0),
            };
            at = at.saturating_add(hold_us);
            if !g.is_extended() && (0x080..0x100).contains(&g.raw_id()) {
                self.cycling = true;
            }
            self.outbox.push_back((at, g));
        }
    }

    fn start_cycle(&mut self, release_us: u64) {
        // What was queued between cycles goes first, as `armbus control` flushes it.
        self.emit(release_us);
        self.cycling = false;
        self.master.start_cycle(release_us);
        self.emit(release_us);
        self.deadline_us = Some(release_us + self.clock_us - self.compute_us);
    }

    fn end_cycle(&mut self, t_us: u64) {
        self.master.end_cycle(t_us);
        self.deadline_us = None;
        self.next_release_us = self.next_release_us.saturating_add(self.clock_us);
    }

    /// The time of the master's next event: its deadline in a cycle, else its next release.
    fn next_event_us(&self) -> u64 {
        self.deadline_us.unwrap_or(self.next_release_us)
    }

    fn step_event(&mut self) {
        match self.deadline_us {
            Some(dl) => self.end_cycle(dl),
            None => self.start_cycle(self.next_release_us),
        }
    }

    fn deliver(&mut self, f: RawFrame) {
        let f = match &mut self.frames {
            Some(x) => match x.incoming(f) {
                Some(g) => g,
                None => return,
            },
            None => f,
        };
        let t = self.now_us;
        self.master.handle_frame(t, &f);
        self.emit(t);
        if self.deadline_us.is_some() && self.cycling && self.master.replies_received() == N {
            self.end_cycle(t);
        }
    }
}

/// The firmware master of `armbus control` (one law of a scenario, optionally broken by a
/// tamper) on a virtual clock; a fresh one every session.
pub struct VirtualMaster {
    scenario: Scenario,
    chain: Chain,
    law: String,
    options: ControlOptions,
    run: Option<Run>,
}

impl VirtualMaster {
    /// The master of `scenario` with `law`, broken by `tamper` if given (one of
    /// [`super::doubles`]).
    ///
    /// # Errors
    /// The scenario's arm cannot be loaded.
    pub fn new(mut scenario: Scenario, law: &str, tamper: Option<Arc<dyn MasterTamper>>) -> Result<Self, Error> {
        // The checker's rules (§6.5) are the safe stop's (SS1), whatever the arm's default.
        scenario.stop = crate::formats::scenario::StopSpec::all("SS1");
        let chain = crate::runs::scenario_arm(&scenario)?;
        let options = ControlOptions { fd: scenario.bus.kind == "fd", tamper, ..Default::default() };
        Ok(Self { scenario, chain, law: law.into(), options, run: None })
    }

    fn run(&mut self) -> Result<&mut Run, Error> {
        self.run.as_mut().ok_or_else(|| Error::run("no session is running"))
    }
}

impl SessionBus for VirtualMaster {
    fn begin(&mut self, _name: &str) -> Result<(), Error> {
        let (master, clock_us) = build_master::<N>(&self.scenario, &self.chain, &self.law, &self.options)?;
        let frames = self.options.tamper.as_ref().and_then(|t| t.frames(clock_us));
        let compute_us = crate::bus::COMPUTE_US.min(clock_us / 2);
        self.run = Some(Run {
            master,
            frames,
            clock_us: clock_us.max(1),
            compute_us,
            now_us: 0,
            next_release_us: 0,
            deadline_us: None,
            cycling: false,
            outbox: VecDeque::new(),
        });
        Ok(())
    }

    fn end(&mut self) -> Result<(), Error> {
        self.run = None;
        Ok(())
    }

    fn now(&self) -> Duration {
        Duration::from_micros(self.run.as_ref().map_or(0, |r| r.now_us))
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<RawFrame>, Error> {
        let r = self.run()?;
        let until = r.now_us.saturating_add(timeout.as_micros() as u64);
        loop {
            let ev = r.next_event_us();
            if let Some(&(t, f)) = r.outbox.front() {
                if t <= until && t <= ev {
                    r.outbox.pop_front();
                    r.now_us = r.now_us.max(t);
                    return Ok(Some(f));
                }
            }
            if ev > until {
                r.now_us = until;
                return Ok(None);
            }
            r.now_us = r.now_us.max(ev);
            r.step_event();
        }
    }

    fn send(&mut self, frame: &RawFrame) -> Result<(), Error> {
        self.run()?.deliver(*frame);
        Ok(())
    }
}
