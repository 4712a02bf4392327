//! Outputs for machines: GRBL laser G-code ([`gcode`]) with optional arcs ([`arcs`]), and
//! wire-bender sequences ([`wire`]).

pub mod arcs;
pub mod gcode;
pub mod wire;
