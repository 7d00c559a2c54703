//! Refinement, level by level: the root cells, then per level the candidates the
//! heuristics force (geometry, depth, edge change) and the error test on the points the
//! children would add.

use std::time::{Duration, Instant};

use irv_format::layout::{NO_CHILD, validity};
use irv_sh::glam::Vec3;

use crate::BakeError;
use crate::accel::Bvh;
use crate::trace::Session;

use super::lattice::{Cell, Ctx, Store, corner};
use super::{OctreeSettings, STAGES};

/// The spherical Fibonacci directions the depth heuristic casts.
fn depth_directions(n: u32) -> Vec<Vec3> {
    let golden = (1.0 + 5f32.sqrt()) / 2.0;
    (0..n)
        .map(|i| {
            let z = 1.0 - (2.0 * i as f32 + 1.0) / n as f32;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let phi = 2.0 * core::f32::consts::PI * (i as f32 / golden).fract();
            Vec3::new(r * phi.cos(), r * phi.sin(), z)
        })
        .collect()
}

/// Harmonic mean distance to the scene: `N / Σ 1/dᵢ` (misses add nothing).
fn harmonic_depth(bvh: &Bvh, p: Vec3, dirs: &[Vec3]) -> f32 {
    let sum: f32 = dirs
        .iter()
        .filter_map(|&d| bvh.closest_hit(p, d, f32::INFINITY))
        .map(|h| 1.0 / h.t.max(1e-6))
        .sum();
    if sum > 0.0 {
        dirs.len() as f32 / sum
    } else {
        f32::INFINITY
    }
}

/// Subdivides the `dims` root cells of `levels` levels, tracing into `store`; sets the
/// error floor of `ctx`'s measure from the root samples. Returns the cells (children
/// after their parents, each with its tested error) and the time in the heuristics.
pub(super) fn refine(
    run: &mut Session<'_, '_>,
    store: &mut Store,
    ctx: &mut Ctx<'_>,
    bvh: &Bvh,
    octree: &OctreeSettings,
    dims: [u32; 3],
) -> Result<(Vec<Cell>, Duration), BakeError> {
    let levels = octree.max_level;
    let fine = 1u32 << levels;
    let nb = store.nb;
    let mut heuristic_time = Duration::ZERO;
    let dirs = depth_directions(octree.depth_rays.max(1));
    let mut cells: Vec<Cell> = Vec::new();
    for r in 0..(dims[0] * dims[1] * dims[2]) {
        let min = [
            r % dims[0] * fine,
            r / dims[0] % dims[1] * fine,
            r / (dims[0] * dims[1]) * fine,
        ];
        cells.push(Cell {
            level: 0,
            min,
            first_child: NO_CHILD,
            error: f32::NAN,
            geometry: false,
            near_surface: false,
        });
    }
    {
        let roots = cells.clone();
        let mut points = roots
            .iter()
            .flat_map(|c| (0..8).map(move |k| corner(c.min, fine, k)));
        store.ensure(run, &mut points, fine, STAGES[0], ctx)?;
    }
    // The error floor: a fraction of the mean irradiance of the valid root samples.
    let (sum, count) = (0..store.keys.len())
        .filter(|&s| store.flags[s] & validity::VALID != 0)
        .fold((0.0f64, 0usize), |(a, n), s| {
            (
                a + ctx
                    .measure
                    .mean_irradiance(&store.coeffs[s * nb * 3..])
                    .max(0.0) as f64,
                n + 1,
            )
        });
    ctx.measure.floor = octree.error_floor
        * if count > 0 {
            (sum / count as f64) as f32
        } else {
            0.0
        };

    let mut frontier: Vec<usize> = (0..cells.len()).collect();
    for level in 0..levels {
        let size = fine >> level;
        let half = size / 2;
        // 1. Candidates by the heuristics.
        let t = Instant::now();
        let mut tests: Vec<(usize, bool)> = Vec::new();
        for &c in &frontier {
            let cell = cells[c];
            let lo = ctx.world(cell.min);
            let hi = ctx.world(cell.min.map(|v| v + size));
            let geometry = bvh.overlaps_box(lo, hi);
            cells[c].geometry = geometry;
            // The cell and its 26 neighbours, at their size.
            cells[c].near_surface = octree.surface_tolerance.is_some()
                && (geometry || bvh.overlaps_box(lo - (hi - lo), hi + (hi - lo)));
            let corners: Vec<[u32; 3]> = (0..8).map(|k| corner(cell.min, size, k)).collect();
            if !geometry && corners.iter().all(|&p| !store.valid(p)) {
                continue; // solid: nothing to see inside
            }
            let mut forced = level < octree.min_level
                || (octree.geometry && geometry)
                || ctx.on_shared_face(cell.min, size);
            if !forced && octree.depth_ratio > 0.0 {
                let limit = octree.depth_ratio * ctx.length(size);
                for &p in &corners {
                    let s = store.index[&p] as usize;
                    if store.depth[s].is_nan() {
                        store.depth[s] = harmonic_depth(bvh, ctx.world(p), &dirs);
                    }
                    if store.depth[s] < limit {
                        forced = true;
                        break;
                    }
                }
            }
            if !forced && octree.gradient_threshold > 0.0 {
                'edges: for k in 0..8 {
                    for a in 0..3 {
                        let j = k | (1 << a);
                        if j == k || !store.valid(corners[k]) || !store.valid(corners[j]) {
                            continue;
                        }
                        let (x, y) = (store.coeffs_at(corners[k]), store.coeffs_at(corners[j]));
                        let noise = store.noise_at(corners[k]).hypot(store.noise_at(corners[j]));
                        let e = ctx.measure.error_beyond(x, y, octree.noise_margin * noise);
                        if e > octree.gradient_threshold {
                            forced = true;
                            break 'edges;
                        }
                    }
                }
            }
            tests.push((c, forced));
        }
        heuristic_time += t.elapsed();

        // 2. The error test's points (the children's new corners), traced in one batch.
        let mut points = tests.iter().flat_map(|&(c, _)| {
            let min = cells[c].min;
            (0..27u32).filter_map(move |i| {
                let o = [i % 3, i / 3 % 3, i / 9];
                o.contains(&1)
                    .then(|| [0, 1, 2].map(|a| min[a] + o[a] * half))
            })
        });
        store.ensure(run, &mut points, half, STAGES[level as usize + 1], ctx)?;
        let mut next = Vec::new();
        for (c, forced) in tests {
            let min = cells[c].min;
            let corners: Vec<[u32; 3]> = (0..8).map(|k| corner(min, size, k)).collect();
            let values: Vec<Option<&[f32]>> = corners
                .iter()
                .map(|&p| store.valid(p).then(|| store.coeffs_at(p)))
                .collect();
            let mut worst = 0.0f32;
            for i in 0..27u32 {
                let o = [i % 3, i / 3 % 3, i / 9];
                if o.iter().all(|&v| v != 1) {
                    continue;
                }
                let p = [0, 1, 2].map(|a| min[a] + o[a] * half);
                if !store.valid(p) {
                    continue;
                }
                let mut predicted = vec![0.0f32; nb * 3];
                let mut total = 0.0f32;
                // Σ w² σ² of the corners, for the prediction's own noise.
                let mut noise2 = 0.0f32;
                for (k, v) in values.iter().enumerate() {
                    let w: f32 = (0..3)
                        .map(|a| {
                            let t = o[a] as f32 * 0.5;
                            if (k >> a) & 1 == 1 { t } else { 1.0 - t }
                        })
                        .product();
                    if let Some(v) = v
                        && w > 0.0
                    {
                        total += w;
                        noise2 += (w * store.noise_at(corners[k])).powi(2);
                        for (q, x) in predicted.iter_mut().zip(v.iter()) {
                            *q += w * x;
                        }
                    }
                }
                let e = if total > 0.0 {
                    predicted.iter_mut().for_each(|q| *q /= total);
                    let actual = store.coeffs_at(p);
                    // Only what exceeds the difference's noise is interpolation error.
                    let noise = (store.noise_at(p).powi(2) + noise2 / (total * total)).sqrt();
                    ctx.measure
                        .error_beyond(actual, &predicted, octree.noise_margin * noise)
                } else {
                    f32::INFINITY
                };
                worst = worst.max(e);
            }
            cells[c].error = worst;
            if forced || worst > octree.threshold(level, cells[c].near_surface) {
                cells[c].first_child = cells.len() as u32;
                for k in 0..8 {
                    next.push(cells.len());
                    cells.push(Cell {
                        level: level + 1,
                        min: corner(min, half, k),
                        first_child: NO_CHILD,
                        error: f32::NAN,
                        geometry: false,
                        near_surface: false,
                    });
                }
            }
        }
        frontier = next;
    }
    // Geometry of the deepest cells, for the node flags.
    let t = Instant::now();
    for &c in &frontier {
        let size = fine >> cells[c].level;
        cells[c].geometry = bvh.overlaps_box(
            ctx.world(cells[c].min),
            ctx.world(cells[c].min.map(|v| v + size)),
        );
    }
    heuristic_time += t.elapsed();
    Ok((cells, heuristic_time))
}
