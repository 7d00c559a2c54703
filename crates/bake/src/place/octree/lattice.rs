//! The octree's lattice of the finest cells: the cells of the subdivision, every traced
//! position and what it saw, and tracing the positions new cells bring.

use std::collections::{BTreeSet, HashMap};

use irv_format::layout::validity;
use irv_sh::glam::Vec3;

use crate::BakeError;
use crate::fixup::bands::Measure;
use crate::fixup::check_finite;
use crate::fixup::validity::{flag, relocate, relocation_target};
use crate::place::grid::GridSettings;
use crate::trace::Session;

use super::MAX_SAMPLES;

/// One cell of the subdivision.
#[derive(Clone, Copy, Debug)]
pub(super) struct Cell {
    pub(super) level: u8,
    /// Lattice coordinates of the minimum corner.
    pub(super) min: [u32; 3],
    pub(super) first_child: u32,
    /// Largest error of the children's points predicted from this cell; NaN: untested.
    pub(super) error: f32,
    pub(super) geometry: bool,
    /// Geometry within one cell size of it: where objects stand, for the surface
    /// tolerance.
    pub(super) near_surface: bool,
}

/// Every traced position and what it saw.
pub(super) struct Store {
    pub(super) index: HashMap<[u32; 3], u32>,
    pub(super) keys: Vec<[u32; 3]>,
    pub(super) coeffs: Vec<f32>,
    pub(super) flags: Vec<u8>,
    pub(super) depth: Vec<f32>,
    /// Each sample's standard error ([`Traced::noise`](crate::trace::Traced)).
    pub(super) noise: Vec<f32>,
    /// Where each relocated sample was traced.
    pub(super) relocated_to: HashMap<u32, Vec3>,
    /// Coefficients per sample.
    pub(super) nb: usize,
    /// Rays traced, shadow rays included.
    pub(super) rays: u64,
    /// Energy the firefly clamp removed, and the energy before it.
    pub(super) clamped: f64,
    pub(super) energy: f64,
    /// Whether each sample was traced at the probes' rays (not only the error tests').
    pub(super) full: Vec<bool>,
    /// Whether [`Store::ensure`] traces at the probes' rays.
    tracing_full: bool,
}

impl Store {
    /// An empty store of samples of `nb` coefficients, whose new positions are traced at
    /// the probes' rays (`full`) or at the error tests' fewer.
    pub(super) fn new(nb: usize, full: bool) -> Self {
        Store {
            index: HashMap::new(),
            keys: Vec::new(),
            coeffs: Vec::new(),
            flags: Vec::new(),
            depth: Vec::new(),
            noise: Vec::new(),
            relocated_to: HashMap::new(),
            nb,
            rays: 0,
            clamped: 0.0,
            energy: 0.0,
            full: Vec::new(),
            tracing_full: full,
        }
    }

    /// Traces the positions not yet in the store (cells of `size` lattice units bring
    /// them), relocating those inside geometry as the grid bake does.
    pub(super) fn ensure(
        &mut self,
        run: &mut Session<'_, '_>,
        points: &mut dyn Iterator<Item = [u32; 3]>,
        size: u32,
        stage: &'static str,
        ctx: &Ctx<'_>,
    ) -> Result<(), BakeError> {
        let mut fresh: Vec<[u32; 3]> = Vec::new();
        let mut seen = BTreeSet::new();
        for p in points {
            if !self.index.contains_key(&p) && seen.insert(p) {
                fresh.push(p);
            }
        }
        if fresh.is_empty() {
            return Ok(());
        }
        if self.keys.len() + fresh.len() > MAX_SAMPLES {
            return Err(BakeError::settings(format!(
                "the octree needs more than {MAX_SAMPLES} samples; raise the tolerance or the spacing, or lower max_level"
            )));
        }
        let positions: Vec<Vec3> = fresh.iter().map(|&p| ctx.world(p)).collect();
        // Common random numbers: every sample is traced as probe 0.
        let ids = vec![0u64; fresh.len()];
        let traced = run.trace(&positions, &ids, stage)?;
        let mut moves: Vec<(usize, Vec3)> = Vec::new();
        let limit = ctx.settings.validity.max_relocation * ctx.length(size);
        let push = 0.05 * ctx.length(size);
        let relocates = ctx.settings.validity.invalid.relocates();
        let first = self.keys.len();
        for (k, (p, t)) in fresh.iter().zip(&traced).enumerate() {
            check_finite(&t.coeffs, first + k, positions[k])?;
            self.rays += t.rays;
            self.clamped += t.clamped;
            self.energy += t.energy;
            let flag = flag(t, ctx.settings.validity.max_back_face_fraction);
            self.index.insert(*p, (first + k) as u32);
            self.keys.push(*p);
            self.coeffs.extend(&t.coeffs);
            self.flags.push(flag);
            self.depth.push(f32::NAN);
            self.noise.push(t.noise);
            self.full.push(self.tracing_full);
            if flag == validity::INSIDE_GEOMETRY
                && relocates
                && let Some(to) = relocation_target(t, positions[k], limit, push)
            {
                moves.push((first + k, to));
            }
        }
        if !moves.is_empty() {
            let (_, rays) = relocate(
                run,
                &moves,
                &vec![0u64; moves.len()],
                ctx.settings.validity.max_back_face_fraction,
                &mut self.coeffs,
                &mut self.flags,
                &mut self.noise,
                self.nb * 3,
            )?;
            self.rays += rays;
            for (s, to) in moves {
                if self.flags[s] & validity::RELOCATED != 0 {
                    self.relocated_to.insert(s as u32, to);
                }
            }
        }
        Ok(())
    }

    /// Traces the samples `which` that only the error tests traced again at the session's
    /// rays (the probes'), where they were traced (none where the tests used those): the error tests' values give way to the kept samples' own. A sample
    /// inside geometry that was not relocated stays as it is; one that now comes out
    /// inside geometry is marked so (dilation may fill it).
    pub(super) fn retrace(
        &mut self,
        run: &mut Session<'_, '_>,
        which: &[usize],
        ctx: &Ctx<'_>,
    ) -> Result<(), BakeError> {
        let again: Vec<usize> = which
            .iter()
            .copied()
            .filter(|&s| !self.full[s] && self.flags[s] & validity::VALID != 0)
            .collect();
        if again.is_empty() {
            return Ok(());
        }
        let positions: Vec<Vec3> = again
            .iter()
            .map(|&s| {
                self.relocated_to
                    .get(&(s as u32))
                    .copied()
                    .unwrap_or_else(|| ctx.world(self.keys[s]))
            })
            .collect();
        // Common random numbers: every sample is traced as probe 0.
        let ids = vec![0u64; again.len()];
        let traced = run.trace(&positions, &ids, "octree samples")?;
        let width = self.nb * 3;
        let max_back = ctx.settings.validity.max_back_face_fraction;
        for ((&s, t), &p) in again.iter().zip(&traced).zip(&positions) {
            check_finite(&t.coeffs, s, p)?;
            self.rays += t.rays;
            self.clamped += t.clamped;
            self.energy += t.energy;
            self.coeffs[s * width..(s + 1) * width].copy_from_slice(&t.coeffs);
            self.noise[s] = t.noise;
            self.full[s] = true;
            if flag(t, max_back) != validity::VALID {
                self.flags[s] = validity::INSIDE_GEOMETRY;
            }
        }
        Ok(())
    }

    /// Traces each kept sample `i` (store sample `sample_of[i]`, lattice point
    /// `keys[i]`) that is valid again at the session's rays with random numbers of its
    /// own ([`Ctx::probe_id`]), where it was traced, and takes its values and noise; one
    /// that now comes out inside geometry is marked so (dilation may fill it). The
    /// store keeps the error tests' values. Returns the rays traced.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn trace_kept_own(
        &self,
        run: &mut Session<'_, '_>,
        ctx: &Ctx<'_>,
        keys: &[[u32; 3]],
        sample_of: &[usize],
        values: &mut [f32],
        flags: &mut [u8],
        noise: &mut [f32],
    ) -> Result<u64, BakeError> {
        let which: Vec<usize> = (0..keys.len())
            .filter(|&i| flags[i] & validity::VALID != 0)
            .collect();
        let positions: Vec<Vec3> = which
            .iter()
            .map(|&i| self.traced_at(sample_of[i], ctx))
            .collect();
        let ids: Vec<u64> = which.iter().map(|&i| ctx.probe_id(keys[i])).collect();
        let traced = run.trace(&positions, &ids, "octree samples")?;
        let width = self.nb * 3;
        let max_back = ctx.settings.validity.max_back_face_fraction;
        let mut rays = 0;
        for ((&i, t), &p) in which.iter().zip(&traced).zip(&positions) {
            check_finite(&t.coeffs, i, p)?;
            rays += t.rays;
            values[i * width..(i + 1) * width].copy_from_slice(&t.coeffs);
            noise[i] = t.noise;
            if flag(t, max_back) != validity::VALID {
                flags[i] = validity::INSIDE_GEOMETRY;
            }
        }
        Ok(rays)
    }

    /// Where store sample `s` was traced: where relocation moved it, or its point.
    pub(super) fn traced_at(&self, s: usize, ctx: &Ctx<'_>) -> Vec3 {
        self.relocated_to
            .get(&(s as u32))
            .copied()
            .unwrap_or_else(|| ctx.world(self.keys[s]))
    }

    /// Whether `p` was traced and is valid.
    pub(super) fn valid(&self, p: [u32; 3]) -> bool {
        self.index
            .get(&p)
            .is_some_and(|&s| self.flags[s as usize] & validity::VALID != 0)
    }

    /// The coefficients traced at `p` (which must have been traced).
    pub(super) fn coeffs_at(&self, p: [u32; 3]) -> &[f32] {
        let s = self.index[&p] as usize;
        &self.coeffs[s * self.nb * 3..(s + 1) * self.nb * 3]
    }

    /// The standard error of the sample at `p`.
    pub(super) fn noise_at(&self, p: [u32; 3]) -> f32 {
        self.noise[self.index[&p] as usize]
    }
}

/// The lattice's frame: where its points are in the world, and the error measure.
pub(super) struct Ctx<'s> {
    pub(super) bmin: [f64; 3],
    pub(super) step: [f64; 3],
    /// Where the box's lattice starts in the lattice of `bmin` and `step` (a tile's
    /// place in the whole bake; zero otherwise).
    pub(super) offset: [u32; 3],
    /// Per axis, the box's lattice extent and whether its low and high faces are
    /// shared with a neighbouring tile (never, outside a tiled bake).
    pub(super) extent: [u32; 3],
    pub(super) shared: [[bool; 2]; 3],
    pub(super) settings: &'s GridSettings,
    pub(super) measure: Measure,
}

impl Ctx<'_> {
    /// A lattice point's world position, computed exactly as `build_octree` does.
    pub(super) fn world(&self, p: [u32; 3]) -> Vec3 {
        Vec3::from_array(
            [0, 1, 2]
                .map(|a| (self.bmin[a] + (self.offset[a] + p[a]) as f64 * self.step[a]) as f32),
        )
    }

    /// The probe id of the sample at lattice point `p` for its own random numbers:
    /// its point in the whole bake's lattice (a tile's samples as the untiled bake's),
    /// never 0, the error tests' shared id.
    pub(super) fn probe_id(&self, p: [u32; 3]) -> u64 {
        let g = [0, 1, 2].map(|a| (self.offset[a] + p[a]) as u64);
        1 + (g[0] | g[1] << 21 | g[2] << 42)
    }

    /// Whether the cell at lattice `min` of `size` steps touches a face the box shares
    /// with a neighbouring tile: such cells are refined to the finest level on both
    /// sides, so that the face holds the same samples in both tiles.
    pub(super) fn on_shared_face(&self, min: [u32; 3], size: u32) -> bool {
        (0..3).any(|a| {
            (self.shared[a][0] && min[a] == 0)
                || (self.shared[a][1] && min[a] + size == self.extent[a])
        })
    }

    /// Length of `units` lattice steps (the shortest axis).
    pub(super) fn length(&self, units: u32) -> f32 {
        (units as f64 * self.step[0].min(self.step[1]).min(self.step[2])) as f32
    }
}

/// Corner `k` (octant order `x + 2y + 4z`) of the cell at `min` of `size` units.
pub(super) fn corner(min: [u32; 3], size: u32, k: usize) -> [u32; 3] {
    [0, 1, 2].map(|a| min[a] + ((k >> a) & 1) as u32 * size)
}
