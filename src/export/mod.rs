//! Outputs for machines: GRBL laser G-code ([`gcode`]) with optional arcs ([`arcs`]).

pub mod arcs;
pub mod gcode;
