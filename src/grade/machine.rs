//! Grading a drawing made for a machine (`--for`) against the subject as that machine can
//! make it.
//!
//! A machine with a smallest radius `r` (a wire bender, satin at its width) cannot turn its
//! line inside a part narrower than `2 r`: a line that goes round such a part (a leg, a fin, a
//! spoke's end) must pass up to `r` from its centre line, whatever the generator does. So for
//! such a drawing the grader takes every part of the subject that an opening by a disc of
//! radius `r` removes, and adds to the subject everything within `r` of those parts' centre
//! lines (together, the reach), and:
//! - *outside* counts the line outside the reach (dilated by [`NEAR_SUBJECT_PX`] as usual);
//! - *precision* measures to the salient edges or the reach's outline, whichever is nearer;
//! - a key feature's point in that band may lie `r` farther from the line than
//!   [`NEAR_PX`](super::features::NEAR_PX).
//!
//! Recall, length, overdraw and turning are measured as for any drawing: the machine's line
//! must still show every edge of the subject, at the same length.

use super::{Grader, NEAR_SUBJECT_PX, on_outline};
use crate::generate::imageops::{dilate, distance_field, narrower_than, thin};

impl Grader {
    /// This grader for a drawing made for a machine whose smallest radius is `radius_px`
    /// (frame px); unchanged for a radius under a pixel (a laser, a pen).
    pub fn made_for(mut self, radius_px: f64) -> Self {
        if radius_px < 1.0 {
            return self;
        }
        let r = radius_px.round().min(u8::MAX as f64) as u8;
        let w = self.width;
        // A line round a thin part keeps `r` from its centre line, whatever its width.
        let band = dilate(&thin(&narrower_than(&self.subject, w, r), w), w, r);
        let reach: Vec<bool> = self
            .subject
            .iter()
            .zip(&band)
            .map(|(&s, &b)| s || b)
            .collect();
        self.near_subject = dilate(&reach, w, NEAR_SUBJECT_PX);
        let h = self.height;
        let followed: Vec<bool> = (0..w * h)
            .map(|i| self.edges[i] || (!self.subject[i] && on_outline(&reach, i, w, h)))
            .collect();
        self.edge_distance = distance_field(&followed, w);
        self.feature_slack = Some((band, r as f64));
        self
    }

    /// How much farther than [`NEAR_PX`](super::features::NEAR_PX) a key feature's point at
    /// frame pixel `i` may lie from the line.
    pub(super) fn feature_slack_at(&self, i: Option<usize>) -> f64 {
        match (&self.feature_slack, i) {
            (Some((band, r)), Some(i)) if band[i] => *r,
            _ => 0.0,
        }
    }
}
