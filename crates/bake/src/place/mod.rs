//! Placement strategies: where samples go. Each lays out positions, traces them through
//! a [`crate::trace::Session`] and hands them to the shared fixups.
//!
//! - [`grid`]: a uniform grid of probes over the bake box.
//! - [`octree`]: an adaptive octree, refined where irradiance changes.
//! - [`path`]: samples along an animation path.
//! - [`points`]: probes at given points, no volume (`irv reference`).
//!
//! A new strategy is a file here plus its settings in [`crate::config`] and an arm in
//! [`crate::bake`].
//!
//! Layer rule: placement never names a backend; it reaches tracing only through
//! [`crate::trace::Session`] or a [`crate::trace::TraceBackend`] it is given.

pub mod grid;
pub mod octree;
pub mod path;
pub mod points;

use irv_sh::glam::Vec3;

use crate::BakeError;
use crate::accel::Bvh;
use crate::control::BakeControl;
use crate::scene::{Aabb, Scene};
use crate::trace::integrator::Tracer;
use crate::trace::{MAX_BANDS, Session};
use grid::GridSettings;

/// Where a tile's lattice lies in the lattice of the whole bake it is part of
/// (`irv_bake::tiles`): the whole lattice's origin and step (finest cells, in f64 as the
/// lattice formulas take them), the tile's first point in it and its root cells. Every
/// tile computes a point's position from the whole lattice's integers, so the planes two
/// neighbours share are at the same positions to the bit in both, and traced alike.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TileFrame {
    /// The whole lattice's first point.
    pub origin: [f64; 3],
    /// The whole lattice's step along each axis (finest cells).
    pub step: [f64; 3],
    /// The tile's first lattice point, in the whole lattice's finest units (a multiple
    /// of the root cell, so a point's level is the same in the tile as in the whole).
    pub offset: [u32; 3],
    /// The tile's root cells along each axis.
    pub dims: [u32; 3],
    /// The whole lattice's points along each axis: a grid probe's id is its point's
    /// index in the whole lattice, so shared probes draw the same random numbers.
    pub points: [u32; 3],
}

impl TileFrame {
    /// The world position of the tile's lattice point `p` (finest units).
    pub fn world(&self, p: [u32; 3]) -> Vec3 {
        Vec3::from_array(
            [0, 1, 2]
                .map(|a| (self.origin[a] + (self.offset[a] + p[a]) as f64 * self.step[a]) as f32),
        )
    }

    /// The tile's box, for root cells of `fine` finest cells.
    pub fn bounds(&self, fine: u32) -> Aabb {
        Aabb {
            min: self.world([0; 3]),
            max: self.world(self.dims.map(|d| d * fine)),
        }
    }

    /// The id of the tile's grid point `p`: its index in the whole lattice.
    pub fn probe_id(&self, p: [u32; 3]) -> u64 {
        let g = [0, 1, 2].map(|a| (self.offset[a] + p[a]) as u64);
        let n = self.points.map(|c| c as u64);
        g[0] + n[0] * (g[1] + n[1] * g[2])
    }
}

/// A tile's frame and the tracer every tile of a bake shares (its radiance cache is the
/// whole scene's, solved once).
#[derive(Clone, Copy)]
pub(crate) struct InTile<'a, 't> {
    pub(crate) frame: &'a TileFrame,
    pub(crate) tracer: &'a Tracer<'t>,
}

/// The tracer a bake traces with: a tile's, shared by every tile of the bake, or one
/// made now in `owned` (its radiance cache solved here).
pub(crate) fn tile_or_own_tracer<'o, 't>(
    tile: Option<InTile<'o, 't>>,
    owned: &'o mut Option<Tracer<'t>>,
    settings: &'t GridSettings,
    scene: &'t Scene,
    bvh: &'t Bvh,
    control: BakeControl<'_>,
) -> Result<&'o Tracer<'t>, BakeError> {
    if let Some(t) = tile {
        return Ok(t.tracer);
    }
    let made = settings
        .probe
        .bake_tracer(scene, bvh, settings.spacing, control)?;
    Ok(owned.insert(made))
}

/// The tracing session of a bake of `settings` over `bounds`: the backend they choose
/// for their bands and rays, with the far-from-origin warning first. Selecting the
/// backend checks the tracer's inputs.
pub(crate) fn start_session<'a, 't>(
    settings: &GridSettings,
    tracer: &'t Tracer<'t>,
    bvh: &'t Bvh,
    bounds: Aabb,
    control: BakeControl<'a>,
) -> Result<Session<'a, 't>, BakeError> {
    Session::start(
        &settings.backend,
        tracer,
        bvh,
        control,
        settings.bands,
        settings.probe.rays,
        far_from_origin(bounds, settings.spacing)
            .into_iter()
            .collect(),
    )
}

/// The checks every bake makes of its grid settings and box (the gradient step is a
/// fraction of the spacing, or of the finest cell at a sample in an octree).
pub(crate) fn check_settings(settings: &GridSettings, bounds: Aabb) -> Result<(), BakeError> {
    let bad = |what: String| Err(BakeError::settings(what));
    if !(settings.spacing.is_finite() && settings.spacing > 0.0) {
        return bad(format!(
            "spacing {} must be a positive length",
            settings.spacing
        ));
    }
    if !(1..=MAX_BANDS).contains(&settings.bands) {
        return bad(format!("bands {} outside 1..={MAX_BANDS}", settings.bands));
    }
    if let Some(h) = settings.gradient_step
        && !(h.is_finite() && h > 0.0 && h <= 1.0)
    {
        return bad(format!(
            "gradient step {h} must be a fraction of the spacing in (0, 1]"
        ));
    }
    if settings.probe.rays == 0 {
        return bad("rays per probe must be at least 1".into());
    }
    if let Some(t) = settings.probe.noise_target {
        if !(t.is_finite() && t > 0.0) {
            return bad(format!(
                "probes.noise_target {t} must be finite and positive"
            ));
        }
        let more = settings.probe.noisy_probe_rays();
        if more <= settings.probe.rays {
            return bad(format!(
                "probes.noisy_probe_rays {more} must be more than probes.rays {}",
                settings.probe.rays
            ));
        }
    }
    if bounds.is_empty() || !bounds.min.is_finite() || !bounds.max.is_finite() {
        return bad("the bake box is empty or not finite".into());
    }
    Ok(())
}

/// A warning where the bake box lies so far from the origin that f32 positions lose
/// detail the grid resolves: secondary rays start `bvh::OFFSET_ULPS` (256) ULPs of the
/// coordinate off their surface (`bvh::offset_ray_origin`), 2 m at 100 km. Above 1/8 of the spacing, geometry
/// closer together than that offset is traced wrongly (light leaks between surfaces).
pub(crate) fn far_from_origin(bounds: Aabb, spacing: f32) -> Option<String> {
    let far = bounds.min.abs().max(bounds.max.abs()).max_element();
    let offset = f32::from_bits(far.to_bits() & 0x7f80_0000) * crate::accel::OFFSET_SCALE;
    (offset > spacing / 8.0).then(|| {
        format!(
            "the bake box reaches {far:.0} m from the origin, where f32 ray offsets are {offset:.2} m \
             (more than 1/8 of the {spacing} m spacing): surfaces closer than that may leak light; \
             move the scene nearer the origin (and the volume with it at run time)"
        )
    })
}
