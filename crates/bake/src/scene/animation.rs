//! Animation paths: where a scripted object moves over time, as a polyline with times or
//! a glTF node's translation animation ([`crate::scene::load_node_path`]).

use irv_sh::glam::Vec3;

use crate::BakeError;

/// A path: positions at strictly increasing times, linear in between.
#[derive(Clone, Debug, PartialEq)]
pub struct AnimationPath {
    /// Key times (seconds), strictly increasing.
    pub times: Vec<f32>,
    /// World-space position at each key time.
    pub positions: Vec<Vec3>,
}

impl AnimationPath {
    /// A polyline walked at constant speed over `duration` seconds (key times by arc
    /// length), starting at time 0.
    pub fn polyline(points: &[Vec3], duration: f32) -> Result<Self, BakeError> {
        let bad = |what: String| BakeError::settings(what);
        if points.len() < 2 {
            return Err(bad("a path needs at least two points".into()));
        }
        if !(duration.is_finite() && duration > 0.0) {
            return Err(bad(format!(
                "path duration must be positive, got {duration}"
            )));
        }
        let mut length = vec![0.0f64];
        for w in points.windows(2) {
            let d = (w[1] - w[0]).as_dvec3().length();
            length.push(length.last().copied().unwrap_or(0.0) + d);
        }
        let total = length.last().copied().unwrap_or(0.0);
        if total.is_nan() || total <= 0.0 || !total.is_finite() {
            return Err(bad("the path's points do not move".into()));
        }
        let times = length
            .iter()
            .map(|l| (l / total * duration as f64) as f32)
            .collect();
        Self::new(times, points.to_vec())
    }

    /// Keys as given; checks they are finite, as many as the positions, and strictly
    /// increasing.
    pub fn new(times: Vec<f32>, positions: Vec<Vec3>) -> Result<Self, BakeError> {
        let bad = |what: String| Err(BakeError::settings(what));
        if times.len() != positions.len() || times.is_empty() {
            return bad(format!(
                "a path needs one position per key time ({} times, {} positions)",
                times.len(),
                positions.len()
            ));
        }
        if let Some(k) =
            (0..times.len()).find(|&k| !times[k].is_finite() || !positions[k].is_finite())
        {
            return Err(BakeError::NonFinite {
                item: format!("path key {k}"),
            });
        }
        if let Some(k) = times.windows(2).position(|w| w[1] <= w[0]) {
            return bad(format!(
                "path key times must increase: key {} at {} s follows {} s",
                k + 1,
                times[k + 1],
                times[k]
            ));
        }
        Ok(Self { times, positions })
    }

    /// First and last key time.
    pub fn span(&self) -> (f32, f32) {
        (self.times[0], self.times[self.times.len() - 1])
    }

    /// The position at time `t` (clamped to the span), linear between keys.
    pub fn position_at(&self, t: f32) -> Vec3 {
        let (t0, t1) = self.span();
        let t = t.clamp(t0, t1);
        let k = self
            .times
            .partition_point(|&x| x <= t)
            .clamp(1, self.times.len().max(2) - 1);
        if self.times.len() == 1 {
            return self.positions[0];
        }
        let (a, b) = (self.times[k - 1], self.times[k]);
        let w = ((t - a) / (b - a)).clamp(0.0, 1.0);
        self.positions[k - 1].lerp(self.positions[k], w)
    }
}
