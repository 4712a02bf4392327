//! The font sld carries: Liberation Serif (SIL OFL 1.1, its licence beside it in
//! `fixtures/fonts/`), for `--text` when no font is given and for the contact sheet's labels.
//! A leaf of its own, so that the drawing's outputs and the generator need not share a module.

/// The font used for `--text` when none is given and for labels.
pub const DEFAULT_FONT: &[u8] = include_bytes!("../fixtures/fonts/LiberationSerif-Regular.ttf");
