//! The broken test doubles, whatever the profile: each profile's broken drives and masters (its
//! quirks, in `crate::profiles::<name>::conformance::doubles`) say which rule they must fail
//! ([`Double`]), so that the suite can be tested the same way on every profile: the conforming
//! double passes every rule, each broken one fails exactly its own. `--quirk` names one
//! ([`parse_quirk`]). Nothing on a production path imports the doubles.

use crate::Error;

/// A test double, conforming or broken one rule at a time.
pub trait Double: Copy + Eq + std::fmt::Debug + 'static {
    /// Every broken behaviour.
    const BROKEN_ONES: &'static [Self];

    /// The rule this double must fail (empty when it conforms).
    fn must_fail(self) -> &'static str;
}

/// The `--quirk` value `s` of a test-double enum; `of` names the kind in the error.
///
/// # Errors
/// `s` is not one of its values.
pub fn parse_quirk<Q: clap::ValueEnum>(s: &str, of: &str) -> Result<Q, Error> {
    Q::from_str(s, false).map_err(|_| Error::invalid("--quirk", format!("unknown {of} quirk `{s}`")))
}
