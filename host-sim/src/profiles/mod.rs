//! The drive profiles, one folder each: what is a profile's own (its conformance rules, the drives
//! it serves, its broken doubles) lives in its folder; what every profile shares is written once
//! elsewhere (e.g. [`crate::conformance`]) and generic over the profile.

pub mod cia402;
pub mod damiao;
pub mod native;
