//! The canvas every stage works on: the paper's 512² pixels. A leaf module, so that the
//! edge map, its graph and the route can share the size without depending on the target that
//! joins them.

/// Canvas side in pixels (the paper's 512²).
pub const CANVAS: usize = 512;
