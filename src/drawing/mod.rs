//! The saved document, `*.sld.json`: the curve, the canvas it was drawn on, how the canvas maps
//! onto the source image, and where the drawing came from.
//!
//! The file is versioned; this build reads and writes [`VERSION`]. Reading rejects unknown
//! versions and malformed files with an error naming the file and the field
//! (`curve.weights[3]`), and writing goes through a temporary file and a rename.

pub mod made_for;
pub mod preview;
pub mod sheet;
pub mod svg;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::curve::Urbs;

/// The document version this build writes and the only one it reads.
pub const VERSION: u32 = 1;

/// Errors reading or writing a drawing; each names the file, and the field where one is at
/// fault.
#[derive(Debug, thiserror::Error)]
pub enum DrawingError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not a drawing: {message} (line {line}, column {column})")]
    Syntax {
        path: PathBuf,
        message: String,
        line: usize,
        column: usize,
    },
    #[error("{path}: field `{field}`: {message}")]
    Field {
        path: PathBuf,
        field: String,
        message: String,
    },
    #[error("{path}: drawing version {found} is not supported (this sld reads version {VERSION})")]
    Version { path: PathBuf, found: u64 },
}

/// Size of the canvas the curve lives on, in pixels (512 × 512 for generated drawings).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Canvas {
    pub width: u32,
    pub height: u32,
}

/// The source image's pixel frame and the similarity that maps canvas pixels into it:
/// `source = canvas · scale + offset`. The SVG's viewBox is this frame, so the drawing overlays
/// the image it came from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SourceFrame {
    pub width: u32,
    pub height: u32,
    pub scale: f64,
    pub offset: [f64; 2],
}

impl SourceFrame {
    /// The identity frame for drawings with no source image (the canvas is the frame).
    pub fn identity(canvas: Canvas) -> Self {
        SourceFrame {
            width: canvas.width,
            height: canvas.height,
            scale: 1.0,
            offset: [0.0, 0.0],
        }
    }

    pub fn to_source(&self, p: DVec2) -> DVec2 {
        p * self.scale + DVec2::from(self.offset)
    }

    /// The inverse of [`SourceFrame::to_source`].
    pub fn to_canvas(&self, p: DVec2) -> DVec2 {
        (p - DVec2::from(self.offset)) / self.scale
    }

    /// The mapping as a kurbo affine transform.
    pub fn affine(&self) -> kurbo::Affine {
        kurbo::Affine::new([
            self.scale,
            0.0,
            0.0,
            self.scale,
            self.offset[0],
            self.offset[1],
        ])
    }
}

/// Where a drawing came from, so a result can be reproduced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// File name of the source image (or a description such as `text "A" in Font.ttf`).
    pub source: Option<String>,
    /// SHA-256 of the source file's bytes, hex.
    pub source_sha256: Option<String>,
    /// Generator parameters, by name.
    #[serde(default)]
    pub parameters: BTreeMap<String, serde_json::Value>,
    pub seed: Option<u64>,
    pub sld_version: String,
}

impl Provenance {
    /// Provenance for a drawing made by this build from no file.
    pub fn new() -> Self {
        Provenance {
            source: None,
            source_sha256: None,
            parameters: BTreeMap::new(),
            seed: None,
            sld_version: env!("CARGO_PKG_VERSION").to_string(),
        }
    }
}

impl Default for Provenance {
    fn default() -> Self {
        Self::new()
    }
}

/// A single-line drawing: one curve on a canvas.
#[derive(Debug, Clone, PartialEq)]
pub struct Drawing {
    pub curve: Urbs,
    /// Full stroke width in canvas pixels for constant-width curves (the paper's radius 1.0 is a
    /// 2 px line). Curves with widths carry per-point radii instead.
    pub stroke_width_px: f64,
    pub canvas: Canvas,
    pub source: SourceFrame,
    pub provenance: Provenance,
    /// The machine and size it was made for (`sld generate --for`, `sld fit`).
    pub made_for: Option<made_for::MadeFor>,
}

/// The on-disk shape of the curve.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct CurveFile {
    points: Vec<DVec2>,
    weights: Vec<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    widths: Option<Vec<f64>>,
    #[serde(default)]
    fixed_head: usize,
    #[serde(default)]
    fixed_tail: usize,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct DrawingFile {
    version: u32,
    curve: CurveFile,
    stroke_width_px: f64,
    canvas: Canvas,
    source: SourceFrame,
    provenance: Provenance,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    made_for: Option<made_for::MadeFor>,
}

impl Drawing {
    /// A drawing with no source image: the canvas is its own frame.
    pub fn new(curve: Urbs, canvas: Canvas) -> Self {
        Drawing {
            curve,
            stroke_width_px: 2.0,
            canvas,
            source: SourceFrame::identity(canvas),
            provenance: Provenance::new(),
            made_for: None,
        }
    }

    /// `m` points evenly spaced in the curve's parameter, in source image pixels.
    pub fn source_samples(&self, m: usize) -> Vec<DVec2> {
        self.curve
            .sample(m)
            .into_iter()
            .map(|p| self.source.to_source(p))
            .collect()
    }

    pub fn to_json(&self) -> String {
        let file = DrawingFile {
            version: VERSION,
            curve: CurveFile {
                points: self.curve.points().to_vec(),
                weights: self.curve.weights().to_vec(),
                widths: self.curve.widths().map(<[f64]>::to_vec),
                fixed_head: self.curve.fixed_head(),
                fixed_tail: self.curve.fixed_tail(),
            },
            stroke_width_px: self.stroke_width_px,
            canvas: self.canvas,
            source: self.source,
            provenance: self.provenance.clone(),
            made_for: self.made_for.clone(),
        };
        serde_json::to_string_pretty(&file).expect("a drawing always serializes") + "\n"
    }

    /// Parses a drawing; `path` only labels errors.
    pub fn from_json(text: &str, path: &Path) -> Result<Self, DrawingError> {
        let path = path.to_path_buf();
        let syntax = |e: serde_json::Error| DrawingError::Syntax {
            path: path.clone(),
            message: e.to_string(),
            line: e.line(),
            column: e.column(),
        };
        let field = |field: &str, message: String| DrawingError::Field {
            path: path.clone(),
            field: field.to_string(),
            message,
        };
        // The version decides how the rest is read, so it is checked first, on its own.
        let value: serde_json::Value = serde_json::from_str(text).map_err(syntax)?;
        let version = value
            .get("version")
            .ok_or_else(|| field("version", "missing".into()))?;
        let version = version
            .as_u64()
            .ok_or_else(|| field("version", format!("expected an integer, got {version}")))?;
        if version != u64::from(VERSION) {
            return Err(DrawingError::Version {
                path,
                found: version,
            });
        }
        let mut de = serde_json::Deserializer::from_str(text);
        let file: DrawingFile = serde_path_to_error::deserialize(&mut de).map_err(|e| {
            let at = e.path().to_string();
            field(&at, e.into_inner().to_string())
        })?;
        let c = file.curve;
        let curve = Urbs::from_parts(c.points, c.weights, c.widths, c.fixed_head, c.fixed_tail)
            .map_err(|e| field("curve", e.to_string()))?;
        check_positive(file.stroke_width_px, "stroke_width_px", &field)?;
        check_positive(file.source.scale, "source.scale", &field)?;
        for (name, v) in [
            ("canvas.width", file.canvas.width),
            ("canvas.height", file.canvas.height),
            ("source.width", file.source.width),
            ("source.height", file.source.height),
        ] {
            if v == 0 {
                return Err(field(name, "must be at least 1".into()));
            }
        }
        Ok(Drawing {
            curve,
            stroke_width_px: file.stroke_width_px,
            canvas: file.canvas,
            source: file.source,
            provenance: file.provenance,
            made_for: file.made_for,
        })
    }

    pub fn read(path: &Path) -> Result<Self, DrawingError> {
        let text = std::fs::read_to_string(path).map_err(|source| DrawingError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_json(&text, path)
    }

    /// Writes the drawing atomically (temporary file, then rename).
    pub fn write(&self, path: &Path) -> Result<(), DrawingError> {
        crate::atomic::write(path, self.to_json().as_bytes()).map_err(|source| DrawingError::Io {
            path: path.to_path_buf(),
            source,
        })
    }

    /// Full stroke width in source pixels at `t` (varying-width curves vary).
    pub fn stroke_width_source_px(&self, t: f64) -> f64 {
        match self.curve.eval_full(t).width {
            Some(r) => 2.0 * r * self.source.scale,
            None => self.stroke_width_px * self.source.scale,
        }
    }
}

fn check_positive(
    v: f64,
    name: &str,
    field: &impl Fn(&str, String) -> DrawingError,
) -> Result<(), DrawingError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(field(name, format!("must be a positive number, got {v}")))
    }
}
