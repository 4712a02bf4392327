//! Outputs for machines: GRBL laser G-code ([`gcode`]) with optional arcs ([`arcs`]),
//! wire-bender sequences ([`wire`]), and embroidery stitch files ([`embroidery`]).

pub mod arcs;
pub mod embroidery;
pub mod gcode;
pub mod wire;
