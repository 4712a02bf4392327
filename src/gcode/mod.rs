//! G-code: the GRBL dialect's parser ([`parse`]), the machine's modal state ([`interpret`]),
//! GRBL's motion planner ([`planner`]) and its step segment buffer and stepper timing
//! ([`stepper`]), shared by the estimator, the simulator and the driver's pre-checks.

pub mod interpret;
pub mod parse;
pub mod planner;
pub mod stepper;
