//! One folder a drive profile: its master's state machine (bring-up, command encoding, reply
//! decoding, the stop as the profile commands it) over the shared checks of `runtime/`. In: the
//! controller and the profile's settings; out: the profile's master.

pub mod cia402;
pub mod damiao;
pub mod native;
