//! What machine and size a drawing was made for: a drawing made `--for` a machine records it
//! (the checks against it live in [`crate::place::bends`]).

use serde::{Deserialize, Serialize};

use crate::machine::Profile;
use crate::machine::radius::{Stitch, WIRE_TOLERANCE_MM, min_radius_mm};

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

impl MadeFor {
    /// What a drawing made for `profile` at `width_mm`, sewn as `stitch` (recorded as `style`),
    /// records: the smallest radius the profile follows at the wire export's default
    /// tolerance.
    pub fn new(profile: &Profile, width_mm: f64, stitch: Stitch, style: Option<String>) -> Self {
        MadeFor {
            min_radius_mm: min_radius_mm(profile, stitch, WIRE_TOLERANCE_MM),
            profile: profile.name.clone(),
            width_mm,
            style,
        }
    }
}
