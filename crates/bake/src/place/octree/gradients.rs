//! The octree's gradients: at samples traced where they stand, at ± h × the finest leaf
//! size touching them; evaluations on lattice points already traced are shared, and a
//! gradient is kept only where the Hermite curve it implies departs from the straight
//! line to a lattice neighbour by more than the gain allows.

use std::collections::HashMap;

use irv_format::Gradients;
use irv_format::layout::{NO_CHILD, Node, validity};
use irv_sh::glam::Vec3;

use crate::BakeError;
use crate::accel::Bvh;
use crate::fixup::check_finite;
use crate::fixup::gradients::{difference, usable_side};
use crate::trace::Session;

use super::OctreeSettings;
use super::lattice::{Ctx, Store};

/// What the gradient pass made.
pub(super) struct OctreeGradients {
    /// The gradients kept, if any.
    pub(super) gradients: Option<Gradients>,
    /// Samples that carry gradients.
    pub(super) samples: usize,
    /// Gradients computed but not stored.
    pub(super) dropped: usize,
    /// Evaluations shared with samples already traced.
    pub(super) shared: usize,
    /// Rays traced for the new evaluations.
    pub(super) rays: u64,
}

/// Gradients of the tree's samples (`keys`, with `flags` and `values`) at
/// `settings.gradient_step`, or none without one.
#[allow(clippy::too_many_arguments)]
pub(super) fn octree_gradients(
    run: &mut Session<'_, '_>,
    store: &Store,
    ctx: &Ctx<'_>,
    bvh: &Bvh,
    octree: &OctreeSettings,
    nodes: &[Node],
    keys: &[[u32; 3]],
    flags: &[u8],
    values: &[f32],
) -> Result<OctreeGradients, BakeError> {
    let settings = ctx.settings;
    let nb = store.nb;
    let fine = 1u32 << octree.max_level;
    let (bmin, step) = (ctx.bmin, ctx.step);
    let mut total_rays = 0u64;
    let mut local = vec![u32::MAX; keys.len()];
    for n in nodes.iter().filter(|n| n.first_child == NO_CHILD) {
        for &c in &n.corners {
            local[c as usize] = local[c as usize].min(fine >> n.level);
        }
    }
    let (mut gradient_samples, mut gradients_dropped, mut gradient_shared) = (0, 0, 0);
    let gradients = match settings.gradient_step {
        None => None,
        Some(h) => {
            let chosen: Vec<usize> = (0..keys.len())
                .filter(|&s| flags[s] == validity::VALID)
                .collect();
            // Per chosen sample and (axis, sign): a store sample or a new trace.
            enum Eval {
                Stored(usize),
                New(usize),
            }
            let mut evals: Vec<Eval> = Vec::with_capacity(chosen.len() * 6);
            let mut at: Vec<Vec3> = Vec::new();
            let mut off_lattice: HashMap<[u64; 3], usize> = HashMap::new();
            for &s in &chosen {
                let units = h as f64 * local[s] as f64;
                for axis in 0..3 {
                    for sign in [1i64, -1] {
                        let lattice = (units.fract() == 0.0).then(|| {
                            let mut q = keys[s].map(|v| v as i64);
                            q[axis] += sign * units as i64;
                            q
                        });
                        let shared = lattice
                            .filter(|q| q.iter().all(|&v| v >= 0 && v <= u32::MAX as i64))
                            .and_then(|q| store.index.get(&q.map(|v| v as u32)))
                            .map(|&i| i as usize)
                            // Only what was traced at the probes' rays: the same
                            // directions as the evaluations made here.
                            .filter(|&i| store.flags[i] == validity::VALID && store.full[i]);
                        match shared {
                            Some(i) => {
                                gradient_shared += 1;
                                evals.push(Eval::Stored(i));
                            }
                            None => {
                                // In lattice units (f64, exact for the usual steps), so two
                                // samples' evaluations at one point are traced once.
                                let mut q = keys[s].map(|v| v as f64);
                                q[axis] += sign as f64 * units;
                                let key = q.map(f64::to_bits);
                                if let Some(&k) = off_lattice.get(&key) {
                                    gradient_shared += 1;
                                    evals.push(Eval::New(k));
                                } else {
                                    let p = Vec3::from_array(
                                        [0, 1, 2].map(|a| (bmin[a] + q[a] * step[a]) as f32),
                                    );
                                    off_lattice.insert(key, at.len());
                                    evals.push(Eval::New(at.len()));
                                    at.push(p);
                                }
                            }
                        }
                    }
                }
            }
            let traced = run.trace(&at, &vec![0u64; at.len()], "gradients")?;
            for (k, t) in traced.iter().enumerate() {
                total_rays += t.rays;
                check_finite(&t.coeffs, k, at[k])?;
            }
            let value = |e: &Eval| -> &[f32] {
                match *e {
                    Eval::Stored(i) => &store.coeffs[i * nb * 3..(i + 1) * nb * 3],
                    Eval::New(i) => &traced[i].coeffs,
                }
            };
            let mut samples = Vec::new();
            let mut out = Vec::new();
            for (k, &s) in chosen.iter().enumerate() {
                let units = h as f64 * local[s] as f64;
                let me = &values[s * nb * 3..(s + 1) * nb * 3];
                let mut g = Vec::with_capacity(nb * 9);
                for axis in 0..3 {
                    let reach = (units * step[axis]) as f32;
                    let side = |e: usize, sign: f32| {
                        let mut d = Vec3::ZERO;
                        d[axis] = sign;
                        usable_side(bvh, ctx.world(keys[s]), d, reach).then(|| value(&evals[e]))
                    };
                    let plus = side(6 * k + 2 * axis, 1.0);
                    let minus = side(6 * k + 2 * axis + 1, -1.0);
                    difference(&mut g, plus, minus, me, reach);
                }
                check_finite(&g, s, ctx.world(keys[s]))?;
                // Keep it where the Hermite curve it implies departs from the straight
                // line to a lattice neighbour by more than the gain allows: mid-edge,
                // that departure is (g·d − Δ) / 8.
                let d = local[s];
                let mut worst = 0.0f32;
                let mut neighbours = 0;
                for axis in 0..3 {
                    for sign in [1i64, -1] {
                        let mut q = keys[s].map(|v| v as i64);
                        q[axis] += sign * d as i64;
                        let Some(&n) = q
                            .iter()
                            .all(|&v| v >= 0)
                            .then(|| store.index.get(&q.map(|v| v as u32)))
                            .flatten()
                        else {
                            continue;
                        };
                        let n = n as usize;
                        if store.flags[n] & validity::VALID == 0 {
                            continue;
                        }
                        neighbours += 1;
                        let len = (d as f64 * step[axis]) as f32 * sign as f32;
                        let diff: Vec<f32> = (0..nb * 3)
                            .map(|i| {
                                (g[axis * nb * 3 + i] * len
                                    - (store.coeffs[n * nb * 3 + i] - me[i]))
                                    / 8.0
                            })
                            .collect();
                        worst = worst.max(ctx.measure.relative(&diff, me, 0));
                    }
                }
                if neighbours == 0 || worst > octree.gradient_gain * octree.tolerance {
                    samples.push(s as u32);
                    out.extend(g);
                    gradient_samples += 1;
                } else {
                    gradients_dropped += 1;
                }
            }
            (!samples.is_empty()).then_some(Gradients {
                samples,
                values: out,
            })
        }
    };
    Ok(OctreeGradients {
        gradients,
        samples: gradient_samples,
        dropped: gradients_dropped,
        shared: gradient_shared,
        rays: total_rays,
    })
}
