//! The GRBL 1.1 serial protocol and its driver: what the controller says ([`protocol`]), a job
//! ready to stream ([`job`]), the streamer with its safety stops ([`stream`]), a connection that
//! stays open for a control panel ([`session`]), and a simulated controller ([`device`]) on a
//! pseudo-terminal ([`sim`]) to test them against.

pub mod device;
pub mod job;
pub mod link;
pub mod protocol;
pub mod session;
pub mod sim;
pub mod stream;
