//! Outputs for machines: GRBL laser G-code ([`gcode`]).

pub mod gcode;
