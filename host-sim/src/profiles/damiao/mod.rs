//! The Damiao MIT profile (`docs/damiao.md`): its own parts.

pub mod conformance;
