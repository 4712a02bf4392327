//! Key features: the strokes a viewer needs to recognise a subject (a face's eyes and mouth,
//! a wheel's rim, a beak), hand-marked per bench image in `features/NAME.json` beside it as
//! polylines in source pixels. A feature is drawn when at least [`DRAWN_SHARE`] of its length
//! lies within [`NEAR_PX`] (frame px) of the line; a drawing passes only with every key
//! feature drawn. The outline's criteria say whether a line follows the subject; these say
//! whether it shows what makes the subject itself.

use std::path::{Path, PathBuf};

use glam::DVec2;
use serde::{Deserialize, Serialize};

use super::{GradeError, Grader};
use crate::geom::resample;

/// How near the line a feature's point must be to count as drawn, frame px.
pub const NEAR_PX: f64 = 8.0;
/// The share of a feature's length that must be near the line.
pub const DRAWN_SHARE: f64 = 0.6;

/// One key feature: a name a viewer would give it and its polyline in source pixels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Feature {
    pub name: String,
    pub points: Vec<[f64; 2]>,
}

/// The file of an image's key features.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct FeatureFile {
    image: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    note: Option<String>,
    features: Vec<Feature>,
}

/// How much of one feature the line draws.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FeatureGrade {
    pub name: String,
    /// Share of its length within [`NEAR_PX`] of the line.
    pub share: f64,
}

impl FeatureGrade {
    pub fn drawn(&self) -> bool {
        self.share >= DRAWN_SHARE
    }
}

/// Where an image's key features live: `features/NAME.json` beside it.
pub fn features_path(image: &Path) -> PathBuf {
    super::beside(image, "features", "json")
}

/// The key features of `image`, or `None` when it has no features file.
pub fn read_features(image: &Path) -> Result<Option<Vec<Feature>>, GradeError> {
    let path = features_path(image);
    if !path.exists() {
        return Ok(None);
    }
    let bad = |message: String| GradeError::Features {
        path: path.clone(),
        message,
    };
    let text = std::fs::read_to_string(&path).map_err(|e| bad(e.to_string()))?;
    let file: FeatureFile = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
    for f in &file.features {
        if f.points.len() < 2 {
            return Err(bad(format!(
                "feature {:?} needs two points at least",
                f.name
            )));
        }
        if f.points.iter().flatten().any(|v| !v.is_finite()) {
            return Err(bad(format!(
                "feature {:?} has a point that is no number",
                f.name
            )));
        }
    }
    Ok(Some(file.features))
}

/// Writes `features` for `image` (the bench's mirrored and smaller variants), atomically.
pub fn write_features(image: &Path, features: &[Feature]) -> Result<(), GradeError> {
    let path = features_path(image);
    let file = FeatureFile {
        image: image
            .file_name()
            .unwrap_or_default()
            .to_string_lossy()
            .into_owned(),
        note: None,
        features: features.to_vec(),
    };
    let text = serde_json::to_string(&file).expect("features serialize");
    let bad = |e: std::io::Error| GradeError::Features {
        path: path.clone(),
        message: e.to_string(),
    };
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(bad)?;
    }
    crate::atomic::write(&path, text.as_bytes()).map_err(bad)
}

/// The features moved by `map` (source px to source px), as an image changed alike moves them.
pub fn mapped(features: &[Feature], map: impl Fn(DVec2) -> DVec2) -> Vec<Feature> {
    features
        .iter()
        .map(|f| Feature {
            name: f.name.clone(),
            points: f
                .points
                .iter()
                .map(|&p| map(DVec2::from(p)).to_array())
                .collect(),
        })
        .collect()
}

impl Grader {
    /// A feature's polyline in frame px.
    pub fn feature_in_frame(&self, feature: &Feature) -> Vec<DVec2> {
        feature
            .points
            .iter()
            .map(|&p| self.to_frame(DVec2::from(p)))
            .collect()
    }

    /// How much of each feature `line` (frame px) draws.
    pub fn grade_features(&self, features: &[Feature], line: &[DVec2]) -> Vec<FeatureGrade> {
        let distance = self.line_distance(line);
        features
            .iter()
            .map(|f| {
                let samples = resample(&self.feature_in_frame(f), 1.0);
                let near = samples
                    .iter()
                    .filter(|&&p| {
                        distance.sample(p) <= NEAR_PX + self.feature_slack_at(self.pixel(p))
                    })
                    .count();
                FeatureGrade {
                    name: f.name.clone(),
                    share: near as f64 / samples.len().max(1) as f64,
                }
            })
            .collect()
    }
}
