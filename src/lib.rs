//! sld: single-line drawings as one uniform rational B-spline, and their fabrication.
//!
//! See `ARCHITECTURE.md` for the map of modules and the data flow.

pub mod atomic;
pub mod curve;
pub mod drawing;
pub mod generate;
pub mod machine;
