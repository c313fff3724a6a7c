//! The one error type of the host tools: what went wrong, with the context a user can act on
//! (the file, the flag or field, the node, the run).
//!
//! Each layer's own error (a scenario field, a URDF, the transport, the lockstep, the plant, the
//! protocol crate) converts into [`Error`] with `?`; [`Error::context`] prefixes what was being
//! done ("arm", "paper-sim2/gauss", the interface).

use std::fmt;
use std::path::{Path, PathBuf};

use crate::bus::lockstep::LockstepError;
use crate::bus::transport::TransportError;
use crate::formats::scenario::ScenarioError;
use crate::formats::urdf::UrdfError;
use crate::sim::plant::PlantError;

/// Everything the host tools can fail with.
#[derive(Debug)]
pub enum Error {
    /// A scenario file or one of its fields.
    Scenario(ScenarioError),
    /// A URDF file.
    Urdf(UrdfError),
    /// Reading or writing a file or folder.
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// A CAN transport (SocketCAN or in-process).
    Transport(TransportError),
    /// A two-program run lost its peer or its step.
    Lockstep(LockstepError),
    /// The simulated arm's dynamics failed.
    Plant(PlantError),
    /// The protocol crate refused a layout, a frame or a configuration.
    Protocol(armbus_protocol::Error),
    /// A value from a flag, a file or a peer that is not acceptable.
    Invalid {
        /// The flag, field or input (e.g. `--q`, `line 3`).
        what: String,
        /// Why, with the accepted range where there is one.
        reason: String,
    },
    /// A joint count the tools do not dispatch to.
    Joints(usize),
    /// A run or a check could not go on (a drive did not answer, a master never started, ...).
    Run(String),
    /// Drawing a figure.
    Figure(String),
    /// An error with what was being done when it happened.
    Context {
        /// What was being done (a file, a scenario and law, an interface, a step).
        context: String,
        /// The error.
        source: Box<Error>,
    },
}

impl Error {
    /// A file or folder error at `path`.
    pub fn io(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        Self::Io { path: path.as_ref().to_path_buf(), source }
    }

    /// An unacceptable value of `what`.
    pub fn invalid(what: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Invalid { what: what.into(), reason: reason.into() }
    }

    /// A run or check that could not go on.
    pub fn run(reason: impl Into<String>) -> Self {
        Self::Run(reason.into())
    }

    /// This error, prefixed by what was being done.
    #[must_use]
    pub fn context(self, context: impl Into<String>) -> Self {
        Self::Context { context: context.into(), source: Box::new(self) }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Scenario(e) => write!(f, "{e}"),
            Self::Urdf(e) => write!(f, "{e}"),
            Self::Io { path, source } => write!(f, "{}: {source}", path.display()),
            Self::Transport(e) => write!(f, "{e}"),
            Self::Lockstep(e) => write!(f, "{e}"),
            Self::Plant(e) => write!(f, "{e}"),
            Self::Protocol(e) => write!(f, "{e}"),
            Self::Invalid { what, reason } => write!(f, "{what}: {reason}"),
            Self::Joints(n) => {
                write!(f, "{n} joints: 1..={} are supported", crate::MAX_JOINTS)
            }
            Self::Run(s) | Self::Figure(s) => f.write_str(s),
            Self::Context { context, source } => write!(f, "{context}: {source}"),
        }
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io { source, .. } => Some(source),
            Self::Transport(e) => Some(e),
            Self::Lockstep(e) => Some(e),
            Self::Context { source, .. } => Some(source.as_ref()),
            _ => None,
        }
    }
}

/// `?` turns each layer's own error into its variant.
macro_rules! from_layer {
    ($($source:ty => $variant:ident),+ $(,)?) => {
        $(impl From<$source> for Error {
            fn from(e: $source) -> Self {
                Self::$variant(e)
            }
        })+
    };
}

from_layer! {
    ScenarioError => Scenario,
    UrdfError => Urdf,
    TransportError => Transport,
    LockstepError => Lockstep,
    PlantError => Plant,
    armbus_protocol::Error => Protocol,
}

/// `Result` with [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn context_prefixes_and_io_names_the_path() {
        let e = Error::io("out/x.csv", std::io::Error::other("disk full")).context("paper-sim2/gauss");
        assert_eq!(e.to_string(), "paper-sim2/gauss: out/x.csv: disk full");
        assert_eq!(Error::invalid("--q", "7 values").to_string(), "--q: 7 values");
        assert_eq!(Error::Joints(13).to_string(), "13 joints: 1..=12 are supported");
    }
}
