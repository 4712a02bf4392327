//! G-code: the GRBL dialect's parser ([`parse`]), the machine's modal state ([`interpret`]) and
//! GRBL's motion planner ([`planner`]), shared by the estimator, the simulator and the driver's
//! pre-checks.

pub mod interpret;
pub mod parse;
pub mod planner;
