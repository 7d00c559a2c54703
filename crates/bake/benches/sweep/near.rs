//! The sweep's near-surface points (issue 27) and their reference.

use std::fmt::Write as _;
use std::path::Path;

use irv_bake::trace::integrator::Tracer;
use irv_bake::{Bvh, Scene};
use irv_runtime::{Mode, Volume};
use irv_sh::glam::Vec3;

use crate::near_surface::{self, Group, NearPoint};
use crate::{ERROR_FLOOR, REFERENCE_VERSION, cached_rows};

/// The near-surface points of a scene with their reference (irradiance for the six
/// axis normals), groups assigned.
pub(crate) struct NearReference {
    pub(crate) points: Vec<NearPoint>,
    pub(crate) reference: Vec<[Vec3; 6]>,
    /// Per point: the radiance SH of the lights the bakes leave to the renderer.
    pub(crate) direct: Vec<irv_sh::ShRgbL2>,
    pub(crate) cached: bool,
}

/// How a volume reads at the near-surface points.
pub(crate) struct NearScore {
    /// Mean over the points of each point's largest error over the six normals.
    pub(crate) mean: f32,
    /// The largest of those.
    pub(crate) max: f32,
    /// The least and the largest group energy ratio (Σ read ÷ Σ reference).
    pub(crate) energy_min: f32,
    pub(crate) energy_max: f32,
    /// RMS over (point, normal) pairs: the open-space measure, for `near ÷ open`.
    pub(crate) rms: f32,
}

impl NearReference {
    /// Loads the cached points and reference for `cache`, or places and traces them and
    /// writes the cache.
    pub(crate) fn load_or_trace(
        cache: Option<&Path>,
        scene: &Scene,
        bvh: &Bvh,
        tracer: &Tracer<'_>,
        bounds: (Vec3, Vec3),
        per_group: usize,
        rays: u32,
    ) -> Self {
        if let Some(text) = cache.and_then(|c| std::fs::read_to_string(c).ok())
            && let Some(rows) = cached_rows(&text, 23).filter(|r| !r.is_empty())
        {
            let (points, reference) = rows
                .iter()
                .map(|v| {
                    let point = NearPoint {
                        p: Vec3::new(v[0], v[1], v[2]),
                        group: Group::ALL[(v[3] as usize).min(Group::ALL.len() - 1)],
                        distance: v[4],
                        pair: None,
                    };
                    let e: [Vec3; 6] = std::array::from_fn(|k| {
                        Vec3::new(v[5 + 3 * k], v[6 + 3 * k], v[7 + 3 * k])
                    });
                    (point, e)
                })
                .unzip();
            return Self {
                points,
                direct: Vec::new(),
                reference,
                cached: true,
            };
        }
        let mut points =
            near_surface::near_surface_points(scene, bvh, tracer, bounds.0, bounds.1, per_group, 7);
        let reference = near_surface::reference(tracer, &points, rays);
        near_surface::assign_sides(&mut points, &reference);
        if let Some(c) = cache {
            let mut text = format!(
                "# irv sweep near-surface reference v{REFERENCE_VERSION}: {per_group} points a group, {rays} rays\n# px,py,pz,group,distance,then (r,g,b) for +x,-x,+y,-y,+z,-z\n"
            );
            for (p, e) in points.iter().zip(&reference) {
                let group = Group::ALL.iter().position(|g| *g == p.group).unwrap_or(0);
                let _ = write!(text, "{},{},{},{group},{}", p.p.x, p.p.y, p.p.z, p.distance);
                for v in e {
                    let _ = write!(text, ",{},{},{}", v.x, v.y, v.z);
                }
                text.push('\n');
            }
            if let Some(d) = c.parent() {
                std::fs::create_dir_all(d).unwrap();
            }
            std::fs::write(c, text).unwrap();
        }
        Self {
            points,
            direct: Vec::new(),
            reference,
            cached: false,
        }
    }

    /// The scores of `vol` read in `mode`.
    pub(crate) fn error(&self, vol: &Volume<'_>, mode: Mode) -> NearScore {
        let read: Vec<[Vec3; 6]> = self
            .points
            .iter()
            .zip(&self.direct)
            .map(|(p, d)| near_surface::axis_irradiance(&(vol.sample::<9>(p.p, mode) + *d)))
            .collect();
        let scores = near_surface::score(&self.points, &self.reference, &read, ERROR_FLOOR);
        let n: usize = scores.iter().map(|(_, s)| s.points).sum();
        let mean = scores
            .iter()
            .map(|(_, s)| s.mean_error * s.points as f32)
            .sum::<f32>()
            / n.max(1) as f32;
        let max = scores.iter().map(|(_, s)| s.max_error).fold(0.0, f32::max);
        let squares = scores
            .iter()
            .map(|(_, s)| s.pair_rms.powi(2) * s.points as f32);
        let rms = (squares.sum::<f32>() / n.max(1) as f32).sqrt();
        let ratios = scores.iter().map(|(_, s)| s.energy_ratio);
        NearScore {
            mean,
            max,
            energy_min: ratios.clone().fold(f32::INFINITY, f32::min),
            energy_max: ratios.fold(0.0, f32::max),
            rms,
        }
    }
}
