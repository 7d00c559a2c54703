//! What the debug views draw, built on the CPU from the volume file: probe spheres, leaf
//! cell edges, the slice plane, and the automatic exposure.

use irv_format::layout::{NO_CHILD, validity};
use irv_runtime::{Mode, Volume};
use irv_sh::glam::Vec3;

use crate::Mesh;

/// Luminance of linear Rec. 709 RGB.
pub fn luminance(c: Vec3) -> f32 {
    c.dot(Vec3::new(0.2126, 0.7152, 0.0722))
}

/// The shader's tone curve (Narkowicz's ACES fit), for colours computed on the CPU.
pub fn tonemap(x: Vec3) -> Vec3 {
    let (a, b, c, d, e) = (2.51, 0.03, 2.43, 0.59, 0.14);
    ((x * (a * x + b)) / (x * (c * x + d) + e)).clamp(Vec3::ZERO, Vec3::ONE)
}

/// The albedo the renderer assumes when it shows irradiance without a surface (probes,
/// the slice): a light grey.
pub const DEBUG_ALBEDO: f32 = 0.8;

/// An exposure that maps the volume's typical brightness to mid-grey: the median over
/// valid samples of the irradiance averaged over the six axis normals, seen on a
/// [`DEBUG_ALBEDO`] surface, goes to 0.5 before the tone curve. Deterministic, and the
/// median ignores the few samples next to a light. 1 for a volume with no light.
pub fn auto_exposure(volume: &Volume<'_>) -> f32 {
    auto_exposure_over(&[volume])
}

/// [`auto_exposure`] of several volumes together (the tiles of a tiled bake): the median
/// over all their valid samples.
pub fn auto_exposure_over(volumes: &[&Volume<'_>]) -> f32 {
    let mut lum: Vec<f32> = volumes
        .iter()
        .flat_map(|volume| {
            let file = volume.file();
            (0..file.sample_count())
                .filter(move |&s| file.validity()[s] & validity::VALID != 0)
                .map(move |s| {
                    let p = Vec3::from_array(file.positions()[s]);
                    let sh = volume.sample::<9>(p, Mode::Nearest);
                    let mean = [Vec3::X, Vec3::Y, Vec3::Z]
                        .iter()
                        .map(|&n| sh.irradiance(n) + sh.irradiance(-n))
                        .sum::<Vec3>()
                        / 6.0;
                    luminance(mean) * DEBUG_ALBEDO / core::f32::consts::PI
                })
        })
        .filter(|l| l.is_finite() && *l > 0.0)
        .collect();
    if lum.is_empty() {
        return 1.0;
    }
    lum.sort_by(f32::total_cmp);
    0.5 / lum[lum.len() / 2]
}

/// One probe sphere: position, radius, sample index and validity flags, as the probe
/// pass's two `vec4` per instance.
pub(crate) fn probe_instances(volume: &Volume<'_>, scale: f32) -> Vec<[f32; 8]> {
    let file = volume.file();
    let n = file.sample_count();
    // Each sample drawn at a fraction of the smallest leaf it is a corner of, so that
    // probes never overlap.
    let mut size = vec![f32::INFINITY; n];
    let positions = file.positions();
    for node in file.nodes().iter().filter(|n| n.first_child == NO_CHILD) {
        let lo = Vec3::from_array(positions[node.corners[0] as usize]);
        let hi = Vec3::from_array(positions[node.corners[7] as usize]);
        let side = (hi - lo).min_element();
        for &c in &node.corners {
            size[c as usize] = size[c as usize].min(side);
        }
    }
    (0..n)
        .filter(|&s| size[s].is_finite())
        .map(|s| {
            let p = positions[s];
            [
                p[0],
                p[1],
                p[2],
                scale * size[s],
                f32::from_bits(s as u32),
                f32::from_bits(file.validity()[s] as u32),
                0.0,
                0.0,
            ]
        })
        .collect()
}

/// Linear colours for octree levels 0, 1, 2, …, cycling after six.
pub fn level_colour(level: u8) -> Vec3 {
    const PALETTE: [[f32; 3]; 6] = [
        [0.9, 0.9, 0.9],
        [0.05, 0.35, 1.0],
        [0.05, 0.8, 0.15],
        [1.0, 0.75, 0.0],
        [1.0, 0.2, 0.02],
        [0.8, 0.05, 0.9],
    ];
    Vec3::from_array(PALETTE[level as usize % PALETTE.len()])
}

/// The twelve edges of every leaf cell, two line vertices each (position, colour).
pub(crate) fn cell_lines(volume: &Volume<'_>) -> Vec<[f32; 8]> {
    let file = volume.file();
    let positions = file.positions();
    let mut out = Vec::new();
    for node in file.nodes().iter().filter(|n| n.first_child == NO_CHILD) {
        let c = level_colour(node.level);
        let corner = |k: usize| Vec3::from_array(positions[node.corners[k] as usize]);
        // Octant order: bit 0 = +x, bit 1 = +y, bit 2 = +z; an edge joins corners that
        // differ in one bit.
        for a in 0..8usize {
            for bit in [1usize, 2, 4] {
                if a & bit == 0 {
                    for p in [corner(a), corner(a | bit)] {
                        out.push([p.x, p.y, p.z, 1.0, c.x, c.y, c.z, 1.0]);
                    }
                }
            }
        }
    }
    out
}

/// What the slice plane shows.
#[derive(Clone, Copy, Debug)]
pub enum SliceShows<'r> {
    /// The irradiance, tone-mapped as the scene is.
    Irradiance,
    /// The relative error of the irradiance against a reference volume (e.g. a finer
    /// bake), on a colour ramp from 0 (dark blue) to `max_error` (yellow).
    ErrorAgainst {
        /// The reference.
        reference: &'r Volume<'r>,
        /// Error at the top of the ramp.
        max_error: f32,
    },
}

/// An axis-aligned plane through the volume.
#[derive(Clone, Copy, Debug)]
pub struct Slice<'r> {
    /// 0, 1 or 2 for a plane of constant x, y or z.
    pub axis: usize,
    /// The plane's coordinate on that axis (metres; clamped to the bounds).
    pub at: f32,
    /// Irradiance or error.
    pub shows: SliceShows<'r>,
    /// Quads per side (the colours are computed at their corners).
    pub resolution: u32,
}

/// A colour ramp from dark blue through green to yellow (linear RGB), `t` in [0, 1].
pub fn error_ramp(t: f32) -> Vec3 {
    let t = t.clamp(0.0, 1.0);
    let stops = [
        Vec3::new(0.02, 0.01, 0.15),
        Vec3::new(0.02, 0.25, 0.45),
        Vec3::new(0.05, 0.6, 0.25),
        Vec3::new(1.0, 0.85, 0.02),
    ];
    let x = t * (stops.len() - 1) as f32;
    let i = (x as usize).min(stops.len() - 2);
    stops[i].lerp(stops[i + 1], x - i as f32)
}

/// The slice as an unlit mesh with display colours per vertex, lit from the side facing
/// `eye`. Irradiance from `mode` (the reference is sampled the same way).
pub(crate) fn slice_mesh(
    volume: &Volume<'_>,
    slice: &Slice<'_>,
    mode: Mode,
    exposure: f32,
    eye: Vec3,
) -> Mesh {
    let (min, max) = volume.bounds();
    let a = slice.axis.min(2);
    let (u, v) = ((a + 1) % 3, (a + 2) % 3);
    let at = slice.at.clamp(min[a], max[a]);
    let mut n = Vec3::ZERO;
    n[a] = if eye[a] >= at { 1.0 } else { -1.0 };
    let res = slice.resolution.clamp(1, 1024) as usize;
    let point = |i: usize, j: usize| {
        let mut p = Vec3::ZERO;
        p[a] = at;
        p[u] = min[u] + (max[u] - min[u]) * i as f32 / res as f32;
        p[v] = min[v] + (max[v] - min[v]) * j as f32 / res as f32;
        p
    };
    let colour = |p: Vec3| -> Vec3 {
        let e = volume.irradiance(p, n, mode).max(Vec3::ZERO);
        match slice.shows {
            SliceShows::Irradiance => {
                tonemap(e * (DEBUG_ALBEDO / core::f32::consts::PI) * exposure)
            }
            SliceShows::ErrorAgainst {
                reference,
                max_error,
            } => {
                let r = reference.irradiance(p, n, mode).max(Vec3::ZERO);
                let (le, lr) = (luminance(e), luminance(r));
                // A floor so that black regions do not divide by zero.
                let err = (le - lr).abs() / lr.max(1e-3 * (le + lr) + 1e-12);
                error_ramp(err / max_error.max(1e-6))
            }
        }
    };
    let mut colours = vec![Vec3::ZERO; (res + 1) * (res + 1)];
    for j in 0..=res {
        for i in 0..=res {
            colours[j * (res + 1) + i] = colour(point(i, j));
        }
    }
    let mut m = Mesh::default();
    for j in 0..res {
        for i in 0..res {
            let q = [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)];
            for tri in [[q[0], q[1], q[2]], [q[0], q[2], q[3]]] {
                for (x, y) in tri {
                    m.positions.push(point(x, y));
                    m.normals.push(n);
                    m.albedo.push(colours[y * (res + 1) + x]);
                    m.emission.push(Vec3::ZERO);
                }
            }
        }
    }
    m
}
