//! Lighting sampled along an animation path, as the talk's demo lit its scripted
//! characters: a fraction of a volume's memory when an object's route is known.
//!
//! An [`AnimationPath`] (a polyline with times, or a glTF node's translation animation,
//! [`crate::scene::load_node_path`]) is sampled at `samples` evenly spaced times; each
//! sample is a probe traced on the path, with SH gradients by differences at ± `h` along
//! each axis (one-sided across surfaces, as the grid bake does) for objects offset from
//! the path. The result is the volume format's path-samples section
//! ([`irv_format::PathSamples`]); `irv_runtime::PathLighting` reads it.

use irv_format::PathSamples;
use irv_sh::glam::Vec3;

use crate::BakeError;
use crate::bvh::Bvh;
use crate::grid::{BakeControl, MAX_BANDS, check_finite, difference, parallel_map, usable_side};
use crate::integrator::Tracer;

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
        let bad = |what: String| BakeError::Settings { what };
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
        let bad = |what: String| Err(BakeError::Settings { what });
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

/// How a path is sampled.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathSampleSettings {
    /// Samples at evenly spaced times over the path's span (≥ 2).
    pub samples: u32,
    /// SH bands per sample (1..=7).
    pub bands: u8,
    /// Rays per sample.
    pub rays: u32,
    /// Gradient step `h` in metres (differences at ± h); `None`: no gradients.
    pub gradient_step: Option<f32>,
}

/// Traces the path's samples. Sample `k` uses probe id `id_base + k` (its directions
/// and random numbers), and its gradient probes the same, so noise cancels in the
/// differences.
pub fn bake_path(
    tracer: &Tracer<'_>,
    bvh: &Bvh,
    path: &AnimationPath,
    settings: &PathSampleSettings,
    control: BakeControl<'_>,
) -> Result<PathSamples, BakeError> {
    let bad = |what: String| Err(BakeError::Settings { what });
    if settings.samples < 2 || settings.samples > 1 << 20 {
        return bad(format!(
            "path samples must be 2..=1048576, got {}",
            settings.samples
        ));
    }
    if !(1..=MAX_BANDS).contains(&settings.bands) {
        return bad(format!(
            "path bands must be 1..={MAX_BANDS}, got {}",
            settings.bands
        ));
    }
    if settings.rays == 0 {
        return bad("path rays must be at least 1".into());
    }
    if let Some(h) = settings.gradient_step
        && !(h.is_finite() && h > 0.0)
    {
        return bad(format!(
            "path gradient step must be positive metres, got {h}"
        ));
    }
    tracer.check_inputs()?;
    let (t0, t1) = path.span();
    let n = settings.samples as usize;
    let times: Vec<f32> = (0..n)
        .map(|k| {
            if k + 1 == n {
                t1
            } else {
                t0 + (t1 - t0) * k as f32 / (n - 1) as f32
            }
        })
        .collect();
    if times.windows(2).any(|w| w[1] <= w[0]) {
        return bad(format!(
            "{n} samples over {} s are closer than f32 time resolves",
            t1 - t0
        ));
    }
    let positions: Vec<Vec3> = times.iter().map(|&t| path.position_at(t)).collect();
    // Path probes take ids far above any grid's, so their directions differ from the
    // volume's probes.
    const ID_BASE: u64 = 1 << 40;
    let nb = settings.bands as usize * settings.bands as usize;
    let offsets: Vec<Vec3> = match settings.gradient_step {
        None => vec![Vec3::ZERO],
        Some(h) => {
            let mut o = vec![Vec3::ZERO];
            for axis in 0..3 {
                for sign in [1.0f32, -1.0] {
                    let mut d = Vec3::ZERO;
                    d[axis] = sign * h;
                    o.push(d);
                }
            }
            o
        }
    };
    let per = offsets.len();
    let traced = parallel_map(n * per, control, "path samples", |j| {
        let (k, o) = (j / per, j % per);
        let t = crate::grid::trace(
            tracer,
            settings.bands,
            positions[k] + offsets[o],
            ID_BASE + k as u64,
            settings.rays,
        );
        let rays = t.rays;
        (t.coeffs, rays)
    })?;
    let mut coefficients = Vec::with_capacity(n * nb * 3);
    let mut gradients = settings
        .gradient_step
        .map(|_| Vec::with_capacity(n * nb * 9));
    for k in 0..n {
        let me = &traced[k * per];
        check_finite(me, k, positions[k])?;
        coefficients.extend_from_slice(me);
        if let (Some(g), Some(h)) = (&mut gradients, settings.gradient_step) {
            for axis in 0..3 {
                let mut d = Vec3::ZERO;
                d[axis] = 1.0;
                let plus = usable_side(bvh, positions[k], d, h)
                    .then_some(&traced[k * per + 1 + 2 * axis][..]);
                let minus = usable_side(bvh, positions[k], -d, h)
                    .then_some(&traced[k * per + 2 + 2 * axis][..]);
                difference(g, plus, minus, me, h);
            }
            check_finite(&g[g.len() - 9 * nb..], k, positions[k])?;
        }
    }
    Ok(PathSamples {
        bands: settings.bands as u32,
        times,
        positions: positions.iter().map(|p| p.to_array()).collect(),
        coefficients,
        gradients,
    })
}
