//! Outputs for machines: GRBL laser G-code ([`gcode`]) with optional arcs ([`arcs`]), pen
//! plotters' G-code ([`plotter`]) and HP-GL ([`hpgl`]), the SVG at size ([`svg`]), wire-bender sequences ([`wire`]), and
//! embroidery stitch files ([`embroidery`]).

pub mod arcs;
pub mod embroidery;
pub mod gcode;
pub mod hpgl;
pub mod plotter;
pub mod runs;
pub mod svg;
pub mod wire;
