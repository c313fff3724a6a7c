//! The session machinery for checking a master, whatever its profile: a master cannot be told
//! over the bus to start again, so the checker runs **sessions**, and a [`MasterUnderTest`] starts
//! a fresh master for each and stops it after: a shell command ([`CommandMaster`], e.g. `armbus
//! control ...` or a probe's reset), a person at a prompt ([`PromptedMaster`]). [`SessionBus`] is
//! where the sessions run: [`WallClock`] a real bus on the wall clock, or a master stepped on a
//! virtual clock (the profile's, e.g. the native profile's `VirtualMaster`).

use std::io::BufRead;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use armbus_protocol::RawFrame;

use crate::bus::transport::Transport;
use crate::Error;

/// Starts and stops the master under test, once per session.
pub trait MasterUnderTest {
    /// Starts a fresh master (power-on, launch or reset) for session `session`.
    ///
    /// # Errors
    /// It could not be started, as text.
    fn start(&mut self, session: &str) -> Result<(), Error>;

    /// Stops it: the session is over.
    ///
    /// # Errors
    /// It could not be stopped, as text.
    fn stop(&mut self) -> Result<(), Error>;
}

/// A master started by a shell command (`sh -c`) and stopped by killing it.
#[derive(Debug)]
pub struct CommandMaster {
    command: String,
    child: Option<Child>,
}

impl CommandMaster {
    /// The master that `command` runs (its standard output is discarded, its errors shown).
    pub fn new(command: &str) -> Self {
        Self { command: command.into(), child: None }
    }
}

impl MasterUnderTest for CommandMaster {
    fn start(&mut self, _session: &str) -> Result<(), Error> {
        let child = Command::new("sh")
            .arg("-c")
            .arg(format!("exec {}", self.command))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .spawn()
            .map_err(|e| Error::run(format!("{}: {e}", self.command)))?;
        self.child = Some(child);
        Ok(())
    }

    fn stop(&mut self) -> Result<(), Error> {
        if let Some(mut c) = self.child.take() {
            // It may have ended by itself; killing a finished child is not an error here.
            let _ = c.kill();
            c.wait().map_err(|e| Error::io(&self.command, e))?;
        }
        Ok(())
    }
}

impl Drop for CommandMaster {
    fn drop(&mut self) {
        let _ = self.stop();
    }
}

/// A master that a person starts and stops when asked (on standard error; Enter on standard input
/// confirms a stop).
#[derive(Debug, Default)]
pub struct PromptedMaster;

impl MasterUnderTest for PromptedMaster {
    fn start(&mut self, session: &str) -> Result<(), Error> {
        eprintln!("conformance: session `{session}`: start (or reset) the master now");
        Ok(())
    }

    fn stop(&mut self) -> Result<(), Error> {
        eprintln!("conformance: session over: stop the master, then press Enter");
        let mut line = String::new();
        std::io::stdin().lock().read_line(&mut line).map_err(|e| Error::io("stdin", e))?;
        Ok(())
    }
}

/// Where the master sessions run: the bus on which the checker plays the drives, the clock it
/// reads, and the master it starts and stops per session. [`WallClock`] is a real bus and the wall
/// clock; a profile's master stepped on a virtual clock.
pub trait SessionBus {
    /// Starts session `name`: the bus cleared, the clock at 0, a fresh master started.
    ///
    /// # Errors
    /// The master could not be started, or the bus failed.
    fn begin(&mut self, name: &str) -> Result<(), Error>;

    /// Ends the session: the master stopped.
    ///
    /// # Errors
    /// It could not be stopped, or it failed during the session.
    fn end(&mut self) -> Result<(), Error>;

    /// Time since the session began.
    fn now(&self) -> Duration;

    /// The next frame the master sent, waiting at most `timeout`.
    ///
    /// # Errors
    /// The bus failed.
    fn recv(&mut self, timeout: Duration) -> Result<Option<RawFrame>, Error>;

    /// A drive's frame onto the bus.
    ///
    /// # Errors
    /// The bus failed.
    fn send(&mut self, frame: &RawFrame) -> Result<(), Error>;
}

/// A real bus (SocketCAN, or an in-process transport) on the wall clock, with the master under
/// test started and stopped per session by a [`MasterUnderTest`].
pub struct WallClock<'a, T: Transport> {
    bus: &'a mut T,
    master: &'a mut dyn MasterUnderTest,
    start: Instant,
}

impl<'a, T: Transport> WallClock<'a, T> {
    /// Sessions on `bus` with `master`.
    pub fn new(bus: &'a mut T, master: &'a mut dyn MasterUnderTest) -> Self {
        Self { bus, master, start: Instant::now() }
    }
}

impl<T: Transport> SessionBus for WallClock<'_, T> {
    fn begin(&mut self, name: &str) -> Result<(), Error> {
        // Drains what is waiting on the bus (at most 2 s of it).
        let t0 = Instant::now();
        while self.bus.recv(Duration::from_millis(20))?.is_some() {
            if t0.elapsed() > Duration::from_secs(2) {
                break;
            }
        }
        self.start = Instant::now();
        self.master.start(name)
    }

    fn end(&mut self) -> Result<(), Error> {
        self.master.stop()
    }

    fn now(&self) -> Duration {
        self.start.elapsed()
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<RawFrame>, Error> {
        Ok(self.bus.recv(timeout)?)
    }

    fn send(&mut self, frame: &RawFrame) -> Result<(), Error> {
        Ok(self.bus.send(frame)?)
    }
}
