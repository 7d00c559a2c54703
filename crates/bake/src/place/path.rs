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
use crate::accel::Bvh;
use crate::control::BakeControl;
use crate::fixup::check_finite;
use crate::fixup::gradients::{difference, usable_side};
use crate::scene::animation::AnimationPath;
use crate::trace::{Batch, MAX_BANDS, TraceBackend};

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

/// Traces the path's samples on `backend`. Sample `k` uses probe id `id_base + k` (its
/// directions and random numbers), and its gradient probes the same, so noise cancels
/// in the differences.
pub fn bake_path(
    backend: &mut dyn TraceBackend,
    bvh: &Bvh,
    path: &AnimationPath,
    settings: &PathSampleSettings,
    control: BakeControl<'_>,
) -> Result<PathSamples, BakeError> {
    let bad = |what: String| Err(BakeError::settings(what));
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
    let (at, ids): (Vec<Vec3>, Vec<u64>) = (0..n * per)
        .map(|j| {
            let (k, o) = (j / per, j % per);
            (positions[k] + offsets[o], ID_BASE + k as u64)
        })
        .unzip();
    let batch = Batch {
        positions: &at,
        ids: &ids,
        bands: settings.bands,
        rays: settings.rays,
        stage: "path samples",
    };
    let traced: Vec<Vec<f32>> = backend
        .trace(batch, control, &mut Vec::new())?
        .into_iter()
        .map(|t| t.coeffs)
        .collect();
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
