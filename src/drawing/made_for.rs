//! What machine and size a drawing was made for: a drawing made `--for` a machine records it
//! (the checks against it live in [`crate::place::bends`]).

use serde::{Deserialize, Serialize};

/// The machine, size and curvature limit a drawing was made for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MadeFor {
    pub profile: String,
    pub width_mm: f64,
    /// The stitch style it was made for (embroidery), by `--style` name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub style: Option<String>,
    pub min_radius_mm: f64,
}
