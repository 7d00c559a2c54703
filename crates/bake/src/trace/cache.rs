//! The surface radiance cache: irradiance on every surface, solved once per bake, which
//! probe rays read where they hit instead of tracing paths of their own.
//!
//! Records sit on a lattice of barycentric points over each triangle, `k` steps per
//! edge with `k` from the longest edge over the texel size (`[cache] texel` × the bake
//! spacing), per side that can be lit (both sides of a double-sided material).
//! Triangles shorter than half a texel (`k = 0`) share one record per cell of half a
//! texel and facing axis, at the centroid of the first of them. A lookup interpolates the
//! three records of the lattice cell the point lies in, linearly, so the cache has no
//! blocks. A lattice record's gather rays start at points spread as its interpolation
//! weight over the cells around it, so it holds the weighted mean there and the
//! interpolated cache keeps each triangle's light (point values would run below a
//! peak and above a dip throughout); a ray that meets a single-sided face from behind
//! started under or inside something and is left out of its record. Records whose
//! gather rays mostly met back faces (under a wall that stands on the floor, inside a
//! solid) are left out of the interpolation where a neighbour is usable.
//!
//! Walls standing on a surface cut its lattice: a record whose segment to a neighbour
//! (just off the surface) meets a face keeps that face's plane, as a line across its
//! triangle, and holds only on its own side of it: its gather rays start there, and a
//! lookup on the other side leaves it out, as it leaves out unusable records. So a
//! room's floor does not read the sunlit street its floor triangle runs out under the
//! wall to, nor does the street gather from the room. One line a record (the nearest
//! face): a cell cut twice within a record's reach still mixes the far side.
//!
//! The solve, for `B` = [`PathSettings::bounces`](super::integrator::PathSettings):
//! each record traces `[cache] rays` cosine-distributed gather rays (a Hammersley set,
//! shifted per record), with next-event estimation at the record exactly as a path
//! vertex does it; what they find directly (emitters and sky, weighted by MIS against
//! the light samples) is the record's direct irradiance `D`, and each pass `b` adds
//! the irradiance reflected off what the rays hit: `E_b = D + (1/G) Σ ρ(hit)·E_{b−1}(hit)`,
//! `E_0 = 0`, so `E_B` holds the light of `B` diffuse bounces and a probe ray that hits
//! a surface sees `Le + ρ/π · E_B` there, as a path of `B` bounces would. The hits of
//! the gather rays are kept, so passes after the first trace nothing.
//!
//! The cache is biased where irradiance bends faster than its lattice (a shadow's edge
//! is blurred over a texel) and by its records' own noise (shared by every probe that
//! sees them, so smooth between neighbouring probes); `cargo xtask bench probes`
//! measures both against the unbiased path tracer.

use std::collections::HashMap;

use irv_sh::glam::{Vec2, Vec3};

use crate::BakeError;
use crate::accel::{offset_ray_origin, triangle_extent};
use crate::control::{BakeControl, parallel_map};
use crate::scene::Triangle;
use crate::trace::estimator::{Rng, seed32};
use crate::trace::integrator::Tracer;

/// `[cache]`: the surface radiance cache probe rays read ([`RadianceCache`]).
#[derive(Clone, Copy, Debug, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CacheSettings {
    /// Probe rays read the cache where they hit; `false`: each ray traces its own path
    /// (unbiased, far noisier for the same time).
    pub enabled: bool,
    /// Distance between records on a surface, in units of the bake spacing.
    pub texel: f32,
    /// Gather rays per record.
    pub rays: u32,
}

impl Default for CacheSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            texel: 0.5,
            rays: 64,
        }
    }
}

impl CacheSettings {
    /// Checks the values a config or a caller may get wrong.
    pub fn check(&self) -> Result<(), BakeError> {
        if !(self.texel.is_finite() && self.texel > 0.0) {
            return Err(BakeError::settings(format!(
                "cache texel {} must be positive (a multiple of the spacing)",
                self.texel
            )));
        }
        if self.rays == 0 {
            return Err(BakeError::settings(
                "cache rays must be at least 1".to_owned(),
            ));
        }
        Ok(())
    }
}

/// The cell small triangles share a record in, in texels: a cluster's record holds for
/// its whole cell, where a lattice interpolates between records a texel apart, so
/// cells of half a texel resolve about what a lattice does (docs/BENCHMARKS.md,
/// "Probe noise against time per probe").
const CLUSTER_CELL: f32 = 0.5;
/// Most lattice steps along a triangle's edge (33,153 records on one side).
const MAX_STEPS: u32 = 256;
/// A record whose gather rays met back faces more often than this is not interpolated
/// where a neighbour is usable.
const MAX_BACK_FACES: f32 = 0.5;
/// The least |cos| between a record's segment to a neighbour and the normal of a face
/// it meets for that face to cut the lattice (below: the face runs along the segment).
const MIN_CROSSING: f32 = 0.1;
/// Salt of the gather rays' random numbers, apart from every probe's.
const GATHER_SALT: u32 = 0x6a7e_c4c3;
/// No records on this side of this triangle.
const NONE: u32 = u32::MAX;

/// What a solve cost and found, for the bake summary.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CacheStats {
    /// Records, over every triangle and lit side.
    pub records: usize,
    /// Records not interpolated (their gather rays mostly met back faces).
    pub unusable: usize,
    /// Gather rays per record.
    pub rays_per_record: u32,
    /// Rays traced, shadow rays included.
    pub rays: u64,
    /// Bounces solved (passes).
    pub passes: u32,
    /// The texel size in metres.
    pub texel: f32,
    /// Records that a face standing on their surface cuts off from a neighbour (their
    /// gather rays and lookups kept to their side of it).
    pub walled: usize,
}

/// Irradiance on the scene's surfaces ([module docs](self)).
#[derive(Clone, Debug)]
pub struct RadianceCache {
    /// Per scene triangle and side (`2·t` front, `2·t + 1` back): its first record and
    /// its lattice steps `k`, or [`NONE`] first.
    spans: Vec<[u32; 2]>,
    /// Per record: irradiance (lux, RGB) and 1 where usable, 0 where not.
    records: Vec<[f32; 4]>,
    /// Per record: the side it holds on, `(a, b, c, 0)` with `a·b1 + b·b2 + c ≥ 0` at
    /// the barycentrics `(b1, b2)` it covers; `(0, 0, 1, 0)` where nothing cuts it.
    sides: Vec<[f32; 4]>,
    stats: CacheStats,
}

/// The side of a record nothing cuts: every point of its triangle.
const UNCUT: [f32; 4] = [0.0, 0.0, 1.0, 0.0];

/// Whether barycentrics `b` lie on the side `side` holds on.
fn holds(side: &[f32; 4], b: Vec2) -> bool {
    side[0] * b.x + side[1] * b.y + side[2] >= 0.0
}

/// Where a record gathers from.
#[derive(Clone, Copy, Debug)]
enum Site {
    /// A cluster's record: one point, its normal and its triangle's extent there.
    Point { p: Vec3, n: Vec3, extent: f32 },
    /// Lattice point `(i, j)` of `k` steps on a triangle's side with normal `n`.
    Lattice {
        triangle: u32,
        n: Vec3,
        k: u32,
        i: u32,
        j: u32,
    },
}

/// A lattice point's six neighbours, in order around it, as `(Δi, Δj)`: consecutive
/// pairs span the lattice cells that share the point.
const AROUND: [(i32, i32); 6] = [(1, 0), (0, 1), (-1, 1), (-1, 0), (0, -1), (1, -1)];

impl Site {
    /// A gather ray's origin (off the surface), normal and barycentrics (zero for a
    /// cluster's record, whose side nothing cuts). A lattice record gathers
    /// from points spread as its interpolation weight (one at the record, falling
    /// linearly to zero at its neighbours): the weights sum to one everywhere, so
    /// records that hold weighted means interpolate to the triangle's own total.
    fn origin(&self, triangles: &[Triangle], rng: &mut Rng) -> (Vec3, Vec3, Vec2) {
        match *self {
            Site::Point { p, n, extent } => (offset_ray_origin(p, n, extent), n, Vec2::ZERO),
            Site::Lattice {
                triangle,
                n,
                k,
                i,
                j,
            } => {
                let inside = |d: (i32, i32)| {
                    let (a, b) = (i as i32 + d.0, j as i32 + d.1);
                    a >= 0 && b >= 0 && a + b <= k as i32
                };
                let mut cells = [(0, 0); 6];
                let mut count = 0;
                for c in 0..6 {
                    let (a, b) = (AROUND[c], AROUND[(c + 1) % 6]);
                    if inside(a) && inside(b) {
                        cells[count] = (c, (c + 1) % 6);
                        count += 1;
                    }
                }
                // Every lattice cell has the same area, so the hat's mass is the same
                // on each: a cell uniformly, then a point with density ∝ the record's
                // barycentric weight in it (Dirichlet(2, 1, 1)).
                let cell = cells[((rng.uniform() * count as f32) as usize).min(count - 1)];
                let mut gamma = || -(1.0 - rng.uniform()).ln();
                let (g0, g1, g2) = (gamma() + gamma(), gamma(), gamma());
                let sum = g0 + g1 + g2;
                let (w1, w2) = (g1 / sum, g2 / sum);
                let (a, b) = (AROUND[cell.0], AROUND[cell.1]);
                let u = i as f32 + w1 * a.0 as f32 + w2 * b.0 as f32;
                let v = j as f32 + w1 * a.1 as f32 + w2 * b.1 as f32;
                let (b1, b2) = (u / k as f32, v / k as f32);
                let tri = &triangles[triangle as usize].p;
                let q = tri[0] * (1.0 - b1 - b2) + tri[1] * b1 + tri[2] * b2;
                (
                    offset_ray_origin(q, n, triangle_extent(tri, q)),
                    n,
                    Vec2::new(b1, b2),
                )
            }
        }
    }

    /// The side a lattice record holds on ([`RadianceCache`]'s `sides`): the plane of
    /// the nearest face met on a segment, just off the surface, to one of its
    /// neighbours, as a line in its triangle's barycentrics, oriented away from that
    /// neighbour; [`UNCUT`] for a cluster's record or where no segment meets a face.
    fn side(&self, triangles: &[Triangle], tracer: &Tracer<'_>) -> [f32; 4] {
        let Site::Lattice {
            triangle,
            n,
            k,
            i,
            j,
        } = *self
        else {
            return UNCUT;
        };
        let tri = &triangles[triangle as usize].p;
        let at = |a: f32, b: f32| {
            let (b1, b2) = (a / k as f32, b / k as f32);
            (
                tri[0] * (1.0 - b1 - b2) + tri[1] * b1 + tri[2] * b2,
                Vec2::new(b1, b2),
            )
        };
        let (p, _) = at(i as f32, j as f32);
        let o = offset_ray_origin(p, n, triangle_extent(tri, p));
        let mut nearest: Option<(f32, Vec3, Vec3, Vec2)> = None;
        for (di, dj) in AROUND {
            let (a, b) = (i as i32 + di, j as i32 + dj);
            if a < 0 || b < 0 || a + b > k as i32 {
                continue;
            }
            let (q, bq) = at(a as f32, b as f32);
            let end = offset_ray_origin(q, n, triangle_extent(tri, q));
            let len = (end - o).length();
            if !(len > 0.0 && len.is_finite()) {
                continue;
            }
            let dir = (end - o) / len;
            // Short of both ends: a face through a record itself (a wall standing on the
            // triangle's edge) does not cut it from the cell inside.
            let (t0, t1) = (1e-3 * len, (1.0 - 2e-3) * len);
            // A face the segment grazes (an edge of the triangle along a wall's foot)
            // lies along it, not across: it cuts nothing.
            if let Some((h, hn)) = tracer.blocker(o + dir * t0, dir, t1)
                && hn.dot(dir).abs() > MIN_CROSSING
                && nearest.is_none_or(|(d, ..)| (h - o).length() < d)
            {
                nearest = Some(((h - o).length(), h, hn, bq));
            }
        }
        let Some((_, h, hn, bq)) = nearest else {
            return UNCUT;
        };
        // The face's plane `hn·(x − h) = 0` at x = v0 + b1·e1 + b2·e2.
        let (e1, e2) = (tri[1] - tri[0], tri[2] - tri[0]);
        let mut line = [hn.dot(e1), hn.dot(e2), hn.dot(tri[0] - h), 0.0];
        if holds(&line, bq) {
            line = line.map(|c| -c);
        }
        // The record itself on the side it keeps, or the face is not between them.
        let own = Vec2::new(i as f32 / k as f32, j as f32 / k as f32);
        if line.iter().all(|c| c.is_finite()) && holds(&line, own) {
            line
        } else {
            UNCUT
        }
    }
}

/// One gather ray's hit, kept for the passes after the first.
#[derive(Clone, Copy, Debug)]
struct GatherHit {
    /// `2·triangle + side`.
    span: u32,
    b: Vec2,
    albedo: Vec3,
}

/// Records on a lattice of `k` steps.
fn lattice_len(k: u32) -> u32 {
    (k + 1) * (k + 2) / 2
}

/// Index of lattice point `(i, j)` (`i` steps towards the second vertex, `j` towards
/// the third, `i + j ≤ k`).
fn lattice_index(k: u32, i: u32, j: u32) -> u32 {
    i * (k + 1) - i * i.saturating_sub(1) / 2 + j
}

/// The three lattice points around barycentric `b` (of the second and third vertex) on
/// a lattice of `k ≥ 1` steps, and their weights (summing to one).
fn lattice_cell(k: u32, b: Vec2) -> ([u32; 3], [f32; 3]) {
    let kf = k as f32;
    let u = (b.x * kf).clamp(0.0, kf);
    let v = (b.y * kf).clamp(0.0, kf);
    let i = (u.floor() as u32).min(k - 1);
    let j = (v.floor() as u32).min(k - 1 - i);
    let (fu, fv) = (
        (u - i as f32).clamp(0.0, 1.0),
        (v - j as f32).clamp(0.0, 1.0),
    );
    if fu + fv <= 1.0 || i + j + 1 >= k {
        let w0 = (1.0 - fu - fv).max(0.0);
        let s = w0 + fu + fv;
        (
            [
                lattice_index(k, i, j),
                lattice_index(k, i + 1, j),
                lattice_index(k, i, j + 1),
            ],
            [w0 / s, fu / s, fv / s],
        )
    } else {
        (
            [
                lattice_index(k, i + 1, j + 1),
                lattice_index(k, i, j + 1),
                lattice_index(k, i + 1, j),
            ],
            [fu + fv - 1.0, 1.0 - fu, 1.0 - fv],
        )
    }
}

/// Radical inverse in base 2 of `i`, in [0, 1).
fn radical_inverse(i: u32) -> f32 {
    (i.reverse_bits() >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// The first bytes of a saved cache ([`RadianceCache::to_bytes`]).
const SAVED_MAGIC: &[u8; 8] = b"IRVCACH2";

impl RadianceCache {
    /// The cache as bytes (little-endian): the magic `IRVCACH2`, `key` (what it was solved
    /// for: the caller's hash of the scene and settings), the counts and stats, the spans,
    /// the records and their sides. What a tiled bake's `--prepare` writes for its shards to read.
    pub fn to_bytes(&self, key: u64) -> Vec<u8> {
        let mut out = Vec::with_capacity(72 + self.spans.len() * 8 + self.records.len() * 32);
        out.extend_from_slice(SAVED_MAGIC);
        let s = &self.stats;
        for v in [
            key,
            self.spans.len() as u64,
            self.records.len() as u64,
            s.records as u64,
            s.unusable as u64,
            s.rays,
            s.walled as u64,
        ] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        for v in [s.rays_per_record, s.passes, s.texel.to_bits()] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(bytemuck::cast_slice(&self.spans));
        out.extend_from_slice(bytemuck::cast_slice(&self.records));
        out.extend_from_slice(bytemuck::cast_slice(&self.sides));
        out
    }

    /// Reads [`to_bytes`](Self::to_bytes)'s output for a scene of `triangles`
    /// triangles, if it was saved with `key`; `None` for anything else (another key,
    /// another scene's size, a truncated or corrupt file, spans past the records).
    pub fn from_bytes(bytes: &[u8], key: u64, triangles: usize) -> Option<Self> {
        let rest = bytes.strip_prefix(SAVED_MAGIC.as_slice())?;
        let u64_at = |k: usize| -> Option<u64> {
            Some(u64::from_le_bytes(
                rest.get(8 * k..8 * k + 8)?.try_into().ok()?,
            ))
        };
        let u32_at = |k: usize| -> Option<u32> {
            Some(u32::from_le_bytes(
                rest.get(56 + 4 * k..60 + 4 * k)?.try_into().ok()?,
            ))
        };
        if u64_at(0)? != key {
            return None;
        }
        let (spans, records) = (
            usize::try_from(u64_at(1)?).ok()?,
            usize::try_from(u64_at(2)?).ok()?,
        );
        if spans != 2 * triangles {
            return None;
        }
        let body = rest.get(68..)?;
        let span_bytes = spans.checked_mul(8)?;
        let record_bytes = records.checked_mul(16)?;
        if body.len() != span_bytes.checked_add(record_bytes.checked_mul(2)?)? {
            return None;
        }
        let spans: Vec<[u32; 2]> = body[..span_bytes]
            .chunks_exact(8)
            .map(|c| {
                let w = |k: usize| u32::from_le_bytes([c[k], c[k + 1], c[k + 2], c[k + 3]]);
                [w(0), w(4)]
            })
            .collect();
        let vec4s = |bytes: &[u8]| -> Vec<[f32; 4]> {
            bytes
                .chunks_exact(16)
                .map(|c| {
                    core::array::from_fn(|k| {
                        f32::from_le_bytes([c[4 * k], c[4 * k + 1], c[4 * k + 2], c[4 * k + 3]])
                    })
                })
                .collect()
        };
        let records = vec4s(&body[span_bytes..span_bytes + record_bytes]);
        let sides = vec4s(&body[span_bytes + record_bytes..]);
        let fits = |&[first, k]: &[u32; 2]| {
            first == NONE
                || (k <= MAX_STEPS && first as u64 + lattice_len(k) as u64 <= records.len() as u64)
        };
        if !spans.iter().all(fits)
            || !records
                .iter()
                .chain(&sides)
                .flatten()
                .all(|v| v.is_finite())
        {
            return None;
        }
        Some(Self {
            spans,
            records,
            sides,
            stats: CacheStats {
                records: usize::try_from(u64_at(3)?).ok()?,
                unusable: usize::try_from(u64_at(4)?).ok()?,
                rays: u64_at(5)?,
                rays_per_record: u32_at(0)?,
                passes: u32_at(1)?,
                texel: f32::from_bits(u32_at(2)?),
                walled: usize::try_from(u64_at(6)?).ok()?,
            },
        })
    }

    /// Solves the cache for `tracer`'s scene, sky and bounces with records `texel`
    /// metres apart and `settings.rays` gather rays each. `None` where probes need
    /// no cache (0 bounces: they see only what shines).
    pub fn solve(
        tracer: &Tracer<'_>,
        texel: f32,
        settings: &CacheSettings,
        control: BakeControl<'_>,
    ) -> Result<Option<Self>, BakeError> {
        settings.check()?;
        if !(texel.is_finite() && texel > 0.0) {
            return Err(BakeError::settings(format!(
                "cache texel {texel} m must be positive"
            )));
        }
        let passes = tracer.path().bounces;
        if passes == 0 {
            return Ok(None);
        }
        let scene = tracer.scene();
        // Lattices: per triangle, both sides where double-sided.
        let mut spans = vec![[NONE, 0]; scene.triangles.len() * 2];
        let mut clusters: HashMap<(i64, i64, i64, u8), u32> = HashMap::new();
        let mut sites: Vec<Site> = Vec::new();
        for (t, tri) in scene.triangles.iter().enumerate() {
            let cross = (tri.p[1] - tri.p[0]).cross(tri.p[2] - tri.p[0]);
            let ng = cross.normalize_or_zero();
            if ng == Vec3::ZERO || !ng.is_finite() {
                continue;
            }
            let longest = (0..3)
                .map(|e| (tri.p[(e + 1) % 3] - tri.p[e]).length())
                .fold(0.0f32, f32::max);
            let k = ((longest / texel).round() as u32).min(MAX_STEPS);
            let double = scene
                .materials
                .get(tri.material as usize)
                .is_some_and(|m| m.double_sided);
            let centroid = (tri.p[0] + tri.p[1] + tri.p[2]) / 3.0;
            for side in 0..(1 + double as usize) {
                let n = if side == 0 { ng } else { -ng };
                if k == 0 {
                    // Triangles under half a texel share one record per cell
                    // (`CLUSTER_CELL`) and facing axis: a record per triangle would cost
                    // a dense mesh's triangle count in gathers, for detail no lookup
                    // resolves.
                    let cell = (centroid / (CLUSTER_CELL * texel)).floor();
                    let axis = n.abs().max_position();
                    let facing = 2 * axis as u8 + (n[axis] < 0.0) as u8;
                    let key = (cell.x as i64, cell.y as i64, cell.z as i64, facing);
                    let next = sites.len() as u32;
                    let first = *clusters.entry(key).or_insert(next);
                    spans[2 * t + side] = [first, 0];
                    if first == next {
                        sites.push(Site::Point {
                            p: centroid,
                            n,
                            extent: triangle_extent(&tri.p, centroid),
                        });
                    }
                    continue;
                }
                spans[2 * t + side] = [sites.len() as u32, k];
                sites.reserve(lattice_len(k) as usize);
                for i in 0..=k {
                    for j in 0..=(k - i) {
                        sites.push(Site::Lattice {
                            triangle: t as u32,
                            n,
                            k,
                            i,
                            j,
                        });
                    }
                }
            }
        }
        let sides = parallel_map(sites.len(), control, "cache walls", |r| {
            let side = sites[r].side(&scene.triangles, tracer);
            (side, 0)
        })?;
        let walled = sides.iter().filter(|s| **s != UNCUT).count();
        let g = settings.rays;
        let seed = seed32(tracer.seed()) ^ GATHER_SALT;
        // The first pass: direct irradiance and the hits, per record.
        let gathered = parallel_map(sites.len(), control, "cache", |r| {
            let site = sites[r];
            let mut rng = Rng::new(seed, r as u32, 0, 0);
            let shift = Vec2::new(rng.uniform(), rng.uniform());
            let mut traced = 0u64;
            let (mut direct, mut direct_all) = (Vec3::ZERO, Vec3::ZERO);
            let (mut back, mut inside, mut cut) = (0u32, 0u32, 0u32);
            let mut hits = Vec::with_capacity(g as usize);
            for j in 0..g {
                let mut ray_rng = Rng::new(seed, r as u32, j + 1, 0);
                let (o, n, b) =
                    site.origin(&scene.triangles, &mut Rng::new(seed, r as u32, j + 1, 1));
                if !holds(&sides[r], b) {
                    // Beyond the wall that cuts this record off: another room's floor.
                    cut += 1;
                    continue;
                }
                let u1 = ((j as f32 + 0.5) / g as f32 + shift.x).fract();
                let u2 = (radical_inverse(j) + shift.y).fract();
                let gather = tracer.gather(o, n, u1, u2, &mut ray_rng, &mut traced);
                direct_all += gather.direct;
                back += gather.back_face as u32;
                if gather.back_face && gather.hit.is_none() {
                    // A single-sided face seen from behind: this origin is under or
                    // inside something, not on the surface the record stands for.
                    inside += 1;
                    continue;
                }
                direct += gather.direct;
                if let Some((span, b, albedo)) = gather.hit {
                    hits.push(GatherHit { span, b, albedo });
                }
            }
            // Its own side's rays (at least the one at the record, which is on it).
            let own = (g - cut).max(1);
            let usable = (back as f32) <= MAX_BACK_FACES * own as f32;
            // A usable record averages the rays from its surface; an unusable one (read
            // only where no neighbour is usable) keeps every ray, as a point inside would.
            let (d, kept) = if usable && inside < own {
                (direct / (own - inside) as f32, own - inside)
            } else {
                (direct_all / own as f32, own)
            };
            ((d, usable, hits, kept, traced), traced)
        })?;
        let rays = gathered.iter().map(|x| x.4).sum();
        let records: Vec<[f32; 4]> = gathered
            .iter()
            .map(|(d, usable, _, _, _)| [d.x, d.y, d.z, *usable as u32 as f32])
            .collect();
        let mut cache = Self {
            spans,
            records,
            sides,
            stats: CacheStats {
                records: sites.len(),
                unusable: gathered.iter().filter(|x| !x.1).count(),
                rays_per_record: g,
                rays,
                passes,
                texel,
                walled,
            },
        };
        for _ in 1..passes {
            let next = parallel_map(gathered.len(), control, "cache bounce", |r| {
                let (d, usable, hits, kept, _) = &gathered[r];
                let mut sum = Vec3::ZERO;
                for h in hits {
                    sum += h.albedo * cache.irradiance(h.span, h.b);
                }
                let e = *d + sum / *kept as f32;
                ([e.x, e.y, e.z, *usable as u32 as f32], 0)
            })?;
            cache.records = next;
        }
        Ok(Some(cache))
    }

    /// What the solve cost and found.
    pub fn stats(&self) -> CacheStats {
        self.stats
    }

    /// Irradiance on side `span & 1` of scene triangle `span >> 1` at barycentric `b`
    /// (of its second and third vertex); zero where the side has no records. Records
    /// a wall cuts off from `b` are left out, then those not usable; where that leaves
    /// none, the cell's own side's records, then all three.
    pub fn irradiance(&self, span: u32, b: Vec2) -> Vec3 {
        let Some(&[first, k]) = self.spans.get(span as usize) else {
            return Vec3::ZERO;
        };
        if first == NONE {
            return Vec3::ZERO;
        }
        let rec = |i: u32| self.records[(first + i) as usize];
        if k == 0 {
            let r = rec(0);
            return Vec3::new(r[0], r[1], r[2]);
        }
        let (idx, w) = lattice_cell(k, b);
        let (mut sum, mut wsum) = (Vec3::ZERO, 0.0f32);
        let (mut usable, mut usable_w, mut plain) = (Vec3::ZERO, 0.0f32, Vec3::ZERO);
        for (i, w) in idx.into_iter().zip(w) {
            let r = rec(i);
            let e = Vec3::new(r[0], r[1], r[2]);
            plain += e * w;
            usable += e * (w * r[3]);
            usable_w += w * r[3];
            if holds(&self.sides[(first + i) as usize], b) {
                sum += e * (w * r[3]);
                wsum += w * r[3];
            }
        }
        if wsum > 1e-6 {
            sum / wsum
        } else if usable_w > 1e-6 {
            usable / usable_w
        } else {
            plain
        }
    }

    /// Per triangle side, first record and lattice steps, for a device to upload.
    pub fn spans(&self) -> &[[u32; 2]] {
        &self.spans
    }

    /// Per record, irradiance and usability, for a device to upload.
    pub fn records(&self) -> &[[f32; 4]] {
        &self.records
    }

    /// Per record, the side of its triangle it holds on (`(a, b, c, 0)`: where
    /// `a·b1 + b·b2 + c ≥ 0`), for a device to upload.
    pub fn sides(&self) -> &[[f32; 4]] {
        &self.sides
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lattice_indices_cover_each_point_once() {
        for k in 1..12 {
            let mut seen = vec![false; lattice_len(k) as usize];
            for i in 0..=k {
                for j in 0..=(k - i) {
                    let x = lattice_index(k, i, j) as usize;
                    assert!(!seen[x], "k {k} ({i}, {j})");
                    seen[x] = true;
                }
            }
            assert!(seen.iter().all(|s| *s));
        }
    }

    #[test]
    fn records_of_weighted_means_keep_a_triangles_total() {
        // A peaked irradiance over a right triangle in z = 0; its mean over the
        // triangle, by a fine midpoint rule, against the interpolated cache's mean.
        let tri = Triangle {
            p: [Vec3::ZERO, Vec3::X, Vec3::Y],
            uv: [Vec2::ZERO; 3],
            material: 0,
        };
        let f = |p: Vec3| 1.0 / (0.05 + (p.x - 0.3).powi(2) + (p.y - 0.3).powi(2));
        let at = |b1: f32, b2: f32| f(Vec3::new(b1, b2, 0.0));
        let fine = 400;
        let mean_over = |value: &dyn Fn(f32, f32) -> f32| {
            let (mut sum, mut n) = (0.0f64, 0u32);
            for i in 0..fine {
                for j in 0..fine - i {
                    let (b1, b2) = (
                        (i as f32 + 1.0 / 3.0) / fine as f32,
                        (j as f32 + 1.0 / 3.0) / fine as f32,
                    );
                    sum += value(b1, b2) as f64;
                    n += 1;
                }
            }
            sum / n as f64
        };
        let exact = mean_over(&at);
        let k = 4;
        let mut means = vec![0.0f32; lattice_len(k) as usize];
        let mut points = vec![0.0f32; lattice_len(k) as usize];
        for i in 0..=k {
            for j in 0..=(k - i) {
                let site = Site::Lattice {
                    triangle: 0,
                    n: Vec3::Z,
                    k,
                    i,
                    j,
                };
                let mut rng = Rng::new(7, i, j, 0);
                let draws = 20_000;
                let sum: f64 = (0..draws)
                    .map(|_| {
                        let (o, n, _) = site.origin(&[tri], &mut rng);
                        assert_eq!(n, Vec3::Z);
                        assert!(o.x >= -1e-6 && o.y >= -1e-6 && o.x + o.y <= 1.0 + 1e-5);
                        f(o) as f64
                    })
                    .sum();
                let x = lattice_index(k, i, j) as usize;
                means[x] = (sum / draws as f64) as f32;
                points[x] = at(i as f32 / k as f32, j as f32 / k as f32);
            }
        }
        let interpolated = |values: &[f32]| {
            mean_over(&|b1, b2| {
                let (idx, w) = lattice_cell(k, Vec2::new(b1, b2));
                idx.iter()
                    .zip(w)
                    .map(|(&i, w)| values[i as usize] * w)
                    .sum()
            })
        };
        let (by_means, by_points) = (interpolated(&means), interpolated(&points));
        assert!(
            (by_means / exact - 1.0).abs() < 0.005,
            "weighted means {by_means} against {exact}"
        );
        // What the test guards: point values of this peak lose a twentieth of it.
        assert!(
            (by_points / exact - 1.0).abs() > 0.03,
            "point values {by_points} against {exact}"
        );
    }

    #[test]
    fn lattice_cells_interpolate_linear_functions_exactly() {
        // A linear function of the barycentrics is reproduced anywhere on the triangle.
        let f = |b1: f32, b2: f32| 2.0 + 3.0 * b1 - 5.0 * b2;
        for k in 1..7u32 {
            let mut values = vec![0.0f32; lattice_len(k) as usize];
            for i in 0..=k {
                for j in 0..=(k - i) {
                    values[lattice_index(k, i, j) as usize] =
                        f(i as f32 / k as f32, j as f32 / k as f32);
                }
            }
            for s in 0..200 {
                let b1 = radical_inverse(s);
                let b2 = ((s as f32 * 0.618_034).fract()) * (1.0 - b1);
                let (idx, w) = lattice_cell(k, Vec2::new(b1, b2));
                let got: f32 = idx
                    .iter()
                    .zip(w)
                    .map(|(&i, w)| values[i as usize] * w)
                    .sum();
                assert!((got - f(b1, b2)).abs() < 1e-4, "k {k} at ({b1}, {b2})");
                assert!(w.iter().all(|w| *w >= -1e-6));
            }
        }
    }
}
