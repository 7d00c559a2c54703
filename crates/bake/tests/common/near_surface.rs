//! Points where objects go: 0.05–0.3 m in front of floors, walls (both sides of the same
//! wall, paired), furniture tops, each with its group, and the measures the near-surface
//! accuracy is judged by (issue 27): error relative to the reference's mean irradiance
//! there (plus a floor), and the energy a volume reads against the reference's, per
//! group, for the six axis normals.
#![allow(dead_code, unreachable_pub)]

use irv_bake::Bvh;
use irv_bake::Scene;
use irv_bake::control::BakeControl;
use irv_bake::place::points::trace_points;
use irv_bake::trace::cpu::CpuBackend;
use irv_bake::trace::integrator::{Tracer, hash64};
use irv_sh::ShRgbL2;
use irv_sh::glam::Vec3;

/// Where a near-surface point stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Group {
    /// Above an up-facing surface at floor level.
    Floor,
    /// Above an up-facing surface higher up (crates, blocks).
    Furniture,
    /// Beside a vertical surface whose other side is not in the box or not open.
    Wall,
    /// Beside a wall, on its brighter side (its pair on the other side is darker).
    LitSide,
    /// Beside a wall, on its darker side: where light leaking through shows.
    DarkSide,
    /// In open space, away from surfaces (the comparison).
    Open,
}

impl Group {
    pub const ALL: [Group; 6] = [
        Group::Floor,
        Group::Furniture,
        Group::Wall,
        Group::LitSide,
        Group::DarkSide,
        Group::Open,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Group::Floor => "floor",
            Group::Furniture => "furniture",
            Group::Wall => "wall",
            Group::LitSide => "lit side",
            Group::DarkSide => "dark side",
            Group::Open => "open space",
        }
    }
}

/// A point in front of a surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NearPoint {
    pub p: Vec3,
    pub group: Group,
    /// Distance to the surface it was placed in front of.
    pub distance: f32,
    /// For a wall point: the index of the point at the same distance behind the wall.
    pub pair: Option<usize>,
}

/// The six axis normals irradiance is measured for.
pub const NORMALS: [Vec3; 6] = [
    Vec3::X,
    Vec3::NEG_X,
    Vec3::Y,
    Vec3::NEG_Y,
    Vec3::Z,
    Vec3::NEG_Z,
];

struct Random(u64);

impl Random {
    fn next(&mut self) -> f32 {
        self.0 = hash64(self.0);
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
}

fn inside(p: Vec3, min: Vec3, max: Vec3) -> bool {
    p.cmpge(min).all() && p.cmple(max).all()
}

/// Whether `p` is in open space: fewer than a quarter of 64 rays meet a back face.
fn open(tracer: &Tracer<'_>, p: Vec3, id: u64) -> bool {
    tracer.trace_probe::<1>(p, id, 64).back_face_fraction <= 0.25
}

/// About `per_group` points for each of floor, furniture and walls (as many as the scene
/// has within `[min, max]` after 400 tries a point), in front of surfaces by 0.05–0.3 m,
/// in open space, with nothing between the point and its surface; wall points with a
/// partner behind the wall are paired (groups [`Group::LitSide`] and
/// [`Group::DarkSide`] are assigned by [`assign_sides`] once the reference is known).
/// Reproducible from `seed`.
pub fn near_surface_points(
    scene: &Scene,
    bvh: &Bvh,
    tracer: &Tracer<'_>,
    min: Vec3,
    max: Vec3,
    per_group: usize,
    seed: u64,
) -> Vec<NearPoint> {
    // Area-weighted triangle choice.
    let areas: Vec<f32> = scene
        .triangles
        .iter()
        .map(|t| 0.5 * (t.p[1] - t.p[0]).cross(t.p[2] - t.p[0]).length())
        .collect();
    let total: f32 = areas.iter().sum();
    let mut rng = Random(seed);
    let mut out: Vec<NearPoint> = Vec::new();
    let mut counts = [0usize; 3];
    let mut id = 1u64 << 40;
    for _ in 0..400 * per_group * 3 {
        if counts.iter().all(|&c| c >= per_group) {
            break;
        }
        let mut pick = rng.next() * total;
        let mut k = 0;
        while k + 1 < areas.len() && pick > areas[k] {
            pick -= areas[k];
            k += 1;
        }
        let t = &scene.triangles[k];
        let (mut u, mut v) = (rng.next(), rng.next());
        if u + v > 1.0 {
            (u, v) = (1.0 - u, 1.0 - v);
        }
        let s = t.p[0] + (t.p[1] - t.p[0]) * u + (t.p[2] - t.p[0]) * v;
        let n = (t.p[1] - t.p[0]).cross(t.p[2] - t.p[0]).normalize_or_zero();
        let slot = if n.y > 0.7 {
            0
        } else if n.y.abs() < 0.3 {
            2
        } else {
            continue;
        };
        let floor = s.y < min.y + 0.3;
        let slot = if slot == 0 && !floor { 1 } else { slot };
        if counts[slot] >= per_group {
            continue;
        }
        let d = 0.05 + 0.25 * rng.next();
        let p = s + n * d;
        id += 1;
        if !inside(p, min, max) || bvh.any_hit(s + n * 1e-3, n, d - 1e-3) || !open(tracer, p, id) {
            continue;
        }
        let group = [Group::Floor, Group::Furniture, Group::Wall][slot];
        out.push(NearPoint {
            p,
            group,
            distance: d,
            pair: None,
        });
        counts[slot] += 1;
        if slot != 2 {
            continue;
        }
        // The same distance behind the wall: through it along −n to where the ray leaves
        // it (a face met from behind), at most 0.6 m on.
        let Some(hit) = bvh.closest_hit(s - n * 1e-3, -n, 0.6) else {
            continue;
        };
        let exit = s - n * (1e-3 + hit.t);
        let q = exit - n * d;
        id += 1;
        if inside(q, min, max) && !bvh.any_hit(exit - n * 1e-3, -n, d - 1e-3) && open(tracer, q, id)
        {
            let at = out.len() - 1;
            out[at].pair = Some(at + 1);
            out.push(NearPoint {
                p: q,
                group: Group::Wall,
                distance: d,
                pair: Some(at),
            });
        }
    }
    out
}

/// `n` random points in `[min, max]` at least 0.5 m from every surface (no hit within
/// 0.5 m along 64 directions), reproducible from `seed`: the open-space comparison.
pub fn open_space_points(
    bvh: &Bvh,
    tracer: &Tracer<'_>,
    min: Vec3,
    max: Vec3,
    n: usize,
    seed: u64,
) -> Vec<NearPoint> {
    let mut rng = Random(seed);
    let mut out = Vec::new();
    for id in 0..200 * n as u64 {
        if out.len() >= n {
            break;
        }
        let p = min + Vec3::new(rng.next(), rng.next(), rng.next()) * (max - min);
        let clear = tracer
            .probe_directions(id, 64)
            .all(|d| !bvh.any_hit(p, d, 0.5));
        if clear && open(tracer, p, id) {
            out.push(NearPoint {
                p,
                group: Group::Open,
                distance: 0.5,
                pair: None,
            });
        }
    }
    out
}

/// Irradiance for [`NORMALS`] from radiance L2 SH.
pub fn axis_irradiance(sh: &ShRgbL2) -> [Vec3; 6] {
    NORMALS.map(|n| sh.irradiance(n))
}

/// Rec. 709 luminance.
pub fn luma(v: Vec3) -> f32 {
    0.2126 * v.x + 0.7152 * v.y + 0.0722 * v.z
}

/// The reference: irradiance at each point for [`NORMALS`], traced with `rays` each.
pub fn reference(tracer: &Tracer<'_>, points: &[NearPoint], rays: u32) -> Vec<[Vec3; 6]> {
    let mut cpu = CpuBackend::new(tracer).expect("valid inputs");
    let positions: Vec<Vec3> = points.iter().map(|p| p.p).collect();
    let sh = trace_points(&mut cpu, &positions, 3, rays, BakeControl::default())
        .expect("reference traces");
    sh.iter()
        .map(|c| {
            let mut coeffs = [Vec3::ZERO; 9];
            for (i, x) in coeffs.iter_mut().enumerate() {
                *x = Vec3::new(c[3 * i], c[3 * i + 1], c[3 * i + 2]);
            }
            axis_irradiance(&ShRgbL2 { coeffs })
        })
        .collect()
}

/// Paired wall points: the one whose reference is darker is [`Group::DarkSide`], its
/// partner [`Group::LitSide`] (pairs within 10 % of each other stay [`Group::Wall`]).
pub fn assign_sides(points: &mut [NearPoint], reference: &[[Vec3; 6]]) {
    let mean = |k: usize| reference[k].iter().map(|e| luma(*e)).sum::<f32>() / 6.0;
    for k in 0..points.len() {
        let Some(j) = points[k].pair else { continue };
        let (a, b) = (mean(k), mean(j));
        points[k].group = if a < 0.9 * b {
            Group::DarkSide
        } else if b < 0.9 * a {
            Group::LitSide
        } else {
            Group::Wall
        };
    }
}

/// What a volume reads against the reference over one group of points.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GroupScore {
    pub points: usize,
    /// Mean and largest per-point error: the largest |E − E_ref| over the normals and
    /// channels, over the reference's mean irradiance there plus `floor` × the mean over
    /// every point.
    pub mean_error: f32,
    pub max_error: f32,
    /// RMS over the group's (point, normal) pairs of the largest channel's |E − E_ref|
    /// over the same denominator: the sweep's open-space measure, for a like-for-like
    /// ratio.
    pub pair_rms: f32,
    /// Σ luminance read / Σ luminance of the reference, over the points and normals.
    pub energy_ratio: f32,
    /// The largest ratio of a point's mean luminance read to its reference's.
    pub max_point_ratio: f32,
}

/// Scores `read` (irradiance for [`NORMALS`] at each point) against `reference`, per
/// group.
pub fn score(
    points: &[NearPoint],
    reference: &[[Vec3; 6]],
    read: &[[Vec3; 6]],
    floor: f32,
) -> Vec<(Group, GroupScore)> {
    let overall = reference
        .iter()
        .flat_map(|e| e.iter().map(|v| luma(*v)))
        .sum::<f32>()
        / (6 * reference.len().max(1)) as f32;
    Group::ALL
        .iter()
        .filter_map(|&g| {
            let members: Vec<usize> = (0..points.len())
                .filter(|&k| points[k].group == g)
                .collect();
            if members.is_empty() {
                return None;
            }
            let mut s = GroupScore {
                points: members.len(),
                ..Default::default()
            };
            let (mut got_sum, mut want_sum, mut square_sum) = (0.0f64, 0.0f64, 0.0f64);
            for &k in &members {
                let want_mean = reference[k].iter().map(|e| luma(*e)).sum::<f32>() / 6.0;
                let got_mean = read[k].iter().map(|e| luma(*e)).sum::<f32>() / 6.0;
                let denominator = want_mean.max(0.0) + floor * overall;
                let errors = reference[k]
                    .iter()
                    .zip(&read[k])
                    .map(|(w, g)| (*g - *w).abs().max_element() / denominator);
                square_sum += errors.clone().map(|e| (e as f64).powi(2)).sum::<f64>();
                let e = errors.fold(0.0f32, f32::max);
                s.mean_error += e;
                s.max_error = s.max_error.max(e);
                s.max_point_ratio = s
                    .max_point_ratio
                    .max(got_mean / want_mean.max(floor * overall));
                got_sum += got_mean as f64;
                want_sum += want_mean as f64;
            }
            s.mean_error /= members.len() as f32;
            s.pair_rms = (square_sum / (6 * members.len()) as f64).sqrt() as f32;
            s.energy_ratio = (got_sum / want_sum.max(1e-30)) as f32;
            Some((g, s))
        })
        .collect()
}

/// Per point, the radiance SH of the lights `tracer` leaves to the renderer, as a renderer
/// with exact shadows adds it to what the volume reads there.
pub fn runtime_direct(tracer: &Tracer<'_>, points: &[NearPoint]) -> Vec<ShRgbL2> {
    points
        .iter()
        .map(|p| tracer.runtime_light_sh::<9>(p.p))
        .collect()
}
