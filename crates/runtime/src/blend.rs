//! [`VolumeBlend`]: volumes that overlap, blended as engines blend probe volumes: an
//! interior's fine volume inside a town's coarse one, a room baked again inside a
//! level.
//!
//! Each volume has a priority and a blend distance. At a point, the volumes whose boxes
//! hold it are taken from the highest priority down; each takes a weight that rises
//! from 0 on its box's faces to 1 at the blend distance inside them (smoothstep), of
//! what the volumes above it left, until nothing is left. The result is divided by the
//! weight taken, so it fades between volumes, never to black at the union's edge, and
//! is continuous wherever the volumes' own queries are and blend distances are
//! positive.

use alloc::vec::Vec;

use irv_sh::ShRgb;
use irv_sh::glam::Vec3;

use crate::{Mode, Volume};

struct Entry<'v> {
    volume: &'v Volume<'v>,
    priority: i32,
    blend: f32,
}

/// Overlapping volumes and how they blend; see the module docs.
#[derive(Default)]
pub struct VolumeBlend<'v> {
    /// By priority, highest first; equal priorities in the order they were added.
    entries: Vec<Entry<'v>>,
}

/// 0 on a box's faces and outside, rising to 1 at `blend` metres inside (smoothstep);
/// 1 everywhere inside for a `blend` of 0.
fn weight(volume: &Volume<'_>, p: Vec3, blend: f32) -> f32 {
    let inside = (p - volume.min).min(volume.max - p).min_element();
    if inside.is_nan() || inside < 0.0 {
        return 0.0;
    }
    if blend <= 0.0 {
        return 1.0;
    }
    let t = (inside / blend).min(1.0);
    t * t * (3.0 - 2.0 * t)
}

impl<'v> VolumeBlend<'v> {
    /// No volumes yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds `volume` with its `priority` (higher wins where boxes overlap) and `blend`
    /// distance in metres (how far inside its box it fades in; a negative or NaN one
    /// counts as 0, a hard edge).
    pub fn push(&mut self, volume: &'v Volume<'v>, priority: i32, blend: f32) {
        let blend = if blend > 0.0 { blend } else { 0.0 };
        let at = self.entries.partition_point(|e| e.priority >= priority);
        self.entries.insert(
            at,
            Entry {
                volume,
                priority,
                blend,
            },
        );
    }

    /// Volumes held.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Radiance SH at `p` blended from the volumes whose boxes hold it; `None` where
    /// none does.
    pub fn sample<const N: usize>(&self, p: Vec3, mode: Mode) -> Option<ShRgb<N>> {
        let mut out = ShRgb::<N>::ZERO;
        let mut left = 1.0f32;
        let mut taken = 0.0f32;
        for e in &self.entries {
            let w = weight(e.volume, p, e.blend) * left;
            if w <= 0.0 {
                continue;
            }
            let sh = e.volume.sample::<N>(p, mode);
            for (o, c) in out.coeffs.iter_mut().zip(&sh.coeffs) {
                *o += *c * w;
            }
            taken += w;
            left -= w;
            if left <= 0.0 {
                break;
            }
        }
        if taken <= 0.0 {
            return None;
        }
        let k = 1.0 / taken;
        for o in &mut out.coeffs {
            *o *= k;
        }
        Some(out)
    }

    /// Irradiance at `p` for unit normal `n`; `None` as for [`sample`](Self::sample).
    pub fn irradiance(&self, p: Vec3, n: Vec3, mode: Mode) -> Option<Vec3> {
        self.sample::<9>(p, mode).map(|sh| sh.irradiance(n))
    }
}
