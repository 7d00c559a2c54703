//! The accuracy measure of the octree tests and the sweep benchmark, written
//! independently of the baker's own error estimate: irradiance from the runtime's
//! trilinear interpolation against irradiance traced by `trace_points` (what `irv
//! reference` runs) in 26 directions, relative to the reference's mean there plus a
//! floor.
#![allow(dead_code, unreachable_pub)]

use irv_bake::control::BakeControl;
use irv_bake::place::points::trace_points;
use irv_bake::trace::cpu::CpuBackend;
use irv_bake::trace::integrator::Tracer;
use irv_format::AlignedBytes;
use irv_runtime::{Mode, Volume};
use irv_sh::glam::Vec3;

/// Irradiance in 26 directions (cube faces, edges, corners) from radiance L2 SH.
pub fn irradiance(sh: &[Vec3; 9]) -> Vec<Vec3> {
    let mut normals = Vec::new();
    for x in -1..=1 {
        for y in -1..=1 {
            for z in -1..=1 {
                if (x, y, z) != (0, 0, 0) {
                    normals.push(Vec3::new(x as f32, y as f32, z as f32).normalize());
                }
            }
        }
    }
    let sh = irv_sh::ShRgbL2 { coeffs: *sh };
    let e = irv_sh::convolve::IrradianceConstants::from_radiance(&sh);
    normals.iter().map(|&n| e.eval(n)).collect()
}

/// Reference irradiance at points.
pub struct Reference {
    pub points: Vec<Vec3>,
    pub irradiance: Vec<Vec<Vec3>>,
    /// Mean over points and directions (average of the channels).
    pub mean: f32,
}

impl Reference {
    /// Traces `points` with `rays` each (point `i` as probe `i`).
    pub fn trace(tracer: &Tracer<'_>, points: Vec<Vec3>, rays: u32) -> Self {
        let mut cpu = CpuBackend::new(tracer).unwrap();
        let sh = trace_points(&mut cpu, &points, 3, rays, BakeControl::default()).unwrap();
        let irradiance: Vec<Vec<Vec3>> = sh
            .iter()
            .map(|c| {
                let mut v = [Vec3::ZERO; 9];
                for (i, x) in v.iter_mut().enumerate() {
                    *x = Vec3::new(c[3 * i], c[3 * i + 1], c[3 * i + 2]);
                }
                irradiance(&v)
            })
            .collect();
        let mean = irradiance
            .iter()
            .flat_map(|e| e.iter().map(|v| v.element_sum() / 3.0))
            .sum::<f32>()
            / (26 * points.len().max(1)) as f32;
        Self {
            points,
            irradiance,
            mean,
        }
    }
}

/// Per point: RMS over the 26 directions of the irradiance error (worst channel),
/// relative to the reference's mean irradiance there plus `floor` × the overall mean.
pub fn errors(volume: &irv_format::VolumeData, r: &Reference, floor: f32) -> Vec<f32> {
    let bytes = AlignedBytes::copy_from(&irv_format::to_bytes(volume).unwrap());
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    r.points
        .iter()
        .zip(&r.irradiance)
        .map(|(&p, want)| {
            let got = irradiance(&vol.sample::<9>(p, Mode::Trilinear).coeffs);
            let mean = want.iter().map(|v| v.element_sum() / 3.0).sum::<f32>() / 26.0;
            let sq = got
                .iter()
                .zip(want)
                .map(|(g, w)| (*g - *w) * (*g - *w))
                .fold(Vec3::ZERO, |a, b| a + b)
                / 26.0;
            sq.max_element().sqrt() / (mean.max(0.0) + floor * r.mean)
        })
        .collect()
}

/// Random points in `[min, max]` that are in open space (fewer than a quarter of 64
/// rays hit back faces), reproducible from `seed`.
pub fn open_points(tracer: &Tracer<'_>, min: Vec3, max: Vec3, n: usize, seed: u64) -> Vec<Vec3> {
    let mut state = seed;
    let mut next = move || {
        state = irv_bake::trace::integrator::hash64(state);
        (state >> 40) as f32 / (1u64 << 24) as f32
    };
    let mut out = Vec::new();
    let mut tries = 0u64;
    while out.len() < n && tries < 100 * n as u64 {
        tries += 1;
        let p = min + Vec3::new(next(), next(), next()) * (max - min);
        if tracer.trace_probe::<1>(p, tries, 64).back_face_fraction <= 0.25 {
            out.push(p);
        }
    }
    out
}

pub fn mean(x: &[f32]) -> f32 {
    x.iter().sum::<f32>() / x.len() as f32
}

pub fn percentile(x: &[f32], q: f32) -> f32 {
    let mut v = x.to_vec();
    v.sort_by(f32::total_cmp);
    v[((v.len() - 1) as f32 * q).round() as usize]
}
