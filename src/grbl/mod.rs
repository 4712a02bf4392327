//! The GRBL 1.1 serial protocol: what the controller says ([`protocol`]). The streamer, the
//! transport and the simulator come with the driver issue.

pub mod protocol;
