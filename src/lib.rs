//! sld: single-line drawings as one uniform rational B-spline, and their fabrication.
//!
//! See `ARCHITECTURE.md` for the map of modules and the data flow.

pub mod atomic;
pub mod curve;
pub mod decimal;
pub mod drawing;
pub mod estimate;
pub mod export;
pub mod font;
pub mod gcode;
pub mod generate;
pub mod geom;
pub mod grade;
pub mod grbl;
pub mod machine;
pub mod place;
