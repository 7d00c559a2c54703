//! Projection of spherical functions onto the basis: `c_i = ∫ f(ω) Y_i(ω) dω`.
//!
//! Sources: weighted direction samples (with [`spherical_fibonacci`] and [`stratified`]
//! generators), equirectangular maps and cube maps with exact per-texel solid angles, and
//! angular ("light probe") maps. Sums run in f64, row by row in a fixed order, so a
//! projection is deterministic and keeps ~1e-12 relative accuracy for any image size.
//!
//! Image layouts (rows top to bottom, texels left to right, linear RGB):
//! - **equirectangular** `W×H`: texel `(i, j)` is centred on polar angle from +Y
//!   `θ = π (j + ½)/H` and azimuth `φ = 2π ((i + ½)/W - ½)`, direction
//!   `(sin θ sin φ, cos θ, -sin θ cos φ)`: the image centre looks along -Z (glTF's forward),
//!   +X is three quarters across. A texel covers exactly `(2π/W)(cos θ₀ - cos θ₁)` sr.
//! - **cube map**: six `S×S` faces in Vulkan order +X, -X, +Y, -Y, +Z, -Z, each oriented as
//!   the Vulkan (and D3D) face-selection table says: with `s, t ∈ [-1, 1]` across and down
//!   the face, +X is `(1, -t, -s)`, -X `(-1, -t, s)`, +Y `(s, 1, t)`, -Y `(s, -1, -t)`,
//!   +Z `(s, -t, 1)`, -Z `(-s, -t, -1)`. DDS and KTX2 cube maps store faces in this order.
//!   Texel solid angles are exact (the `atan2(ab, √(a²+b²+1))` corner formula).
//! - **angular map** (Debevec's light probes) `S×S`: with `u, v ∈ [-1, 1]` right and up
//!   and `r = √(u²+v²) <= 1`, the direction makes angle `π r` with -Z (the centre) and
//!   `(u, v)` gives its azimuth; `dω = π sin(π r)/r du dv`, taken at texel centres.

use glam::{DVec3, Vec3};

use crate::ShError;
use crate::basis;
use crate::coeffs::{DShRgb, ShRgb};

/// Point `i` of `n` of the spherical Fibonacci set: near-uniform directions whose
/// equal-weight quadrature (`4π/n` each) beats mapped 2D sequences on the sphere.
#[inline]
pub fn spherical_fibonacci(i: u32, n: u32) -> Vec3 {
    spherical_fibonacci_f64(i, n).as_vec3()
}

/// [`spherical_fibonacci`] in f64.
pub fn spherical_fibonacci_f64(i: u32, n: u32) -> DVec3 {
    // Golden-angle increments; z is stratified into n equal-area bands.
    const GOLDEN_ANGLE: f64 = 2.399_963_229_728_653_3; // π (3 - √5)
    let z = 1.0 - (2.0 * i as f64 + 1.0) / n.max(1) as f64;
    let r = crate::math::sqrt((1.0 - z * z).max(0.0));
    let phi = GOLDEN_ANGLE * i as f64;
    DVec3::new(r * crate::math::cos(phi), r * crate::math::sin(phi), z)
}

/// Stratified directions: the sphere cut into `n_z × n_phi` cells of equal solid angle
/// (uniform in `z` and azimuth), one jittered sample per cell from a deterministic hash of
/// `seed`. Yields `(direction, weight)` with `weight = 4π / (n_z n_phi)`.
pub fn stratified(n_z: u32, n_phi: u32, seed: u64) -> impl Iterator<Item = (DVec3, f64)> {
    let count = n_z as u64 * n_phi as u64;
    let w = 4.0 * core::f64::consts::PI / count.max(1) as f64;
    (0..count).map(move |k| {
        let (iz, ip) = (k / n_phi as u64, k % n_phi as u64);
        let (a, b) = hash2(seed, k);
        let z = 1.0 - 2.0 * (iz as f64 + a) / n_z as f64;
        let phi = 2.0 * core::f64::consts::PI * (ip as f64 + b) / n_phi as f64;
        let r = crate::math::sqrt((1.0 - z * z).max(0.0));
        (
            DVec3::new(r * crate::math::cos(phi), r * crate::math::sin(phi), z),
            w,
        )
    })
}

/// Two uniform numbers in [0, 1) from (seed, index): SplitMix64, which needs no state.
fn hash2(seed: u64, k: u64) -> (f64, f64) {
    let mut s = seed ^ k.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    let mut next = || {
        s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = s;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    };
    (next(), next())
}

/// Projects weighted samples `(direction, value, weight)` into `N` coefficients.
pub fn project_samples<const N: usize>(
    samples: impl IntoIterator<Item = (DVec3, DVec3, f64)>,
) -> ShRgb<N> {
    let mut acc = DShRgb::<N>::ZERO;
    for (d, v, w) in samples {
        acc.add_sample(d, v, w);
    }
    acc.as_shrgb()
}

/// A borrowed equirectangular image (see the module docs for the layout).
#[derive(Clone, Copy, Debug)]
pub struct EquirectImage<'a> {
    /// Width in texels.
    pub width: usize,
    /// Height in texels.
    pub height: usize,
    /// `width * height` linear RGB texels, row-major from the top.
    pub texels: &'a [Vec3],
}

/// A borrowed cube map (see the module docs for face order and orientation).
#[derive(Clone, Copy, Debug)]
pub struct CubeImage<'a> {
    /// Face width and height in texels.
    pub size: usize,
    /// Faces +X, -X, +Y, -Y, +Z, -Z, each `size * size` texels, row-major from the top.
    pub faces: [&'a [Vec3]; 6],
}

/// A borrowed angular light-probe map (see the module docs).
#[derive(Clone, Copy, Debug)]
pub struct AngularImage<'a> {
    /// Width and height in texels.
    pub size: usize,
    /// `size * size` texels, row-major from the top.
    pub texels: &'a [Vec3],
}

fn check_len(expected: usize, found: usize) -> Result<(), ShError> {
    if expected == 0 || expected != found {
        return Err(ShError::LengthMismatch { expected, found });
    }
    Ok(())
}

/// Accumulates `value · w · Y(dir)` into `acc` using `scratch` (both `n` long).
#[inline(always)]
fn accumulate(acc: &mut [DVec3], scratch: &mut [f64], dir: DVec3, value: DVec3) {
    basis::eval_basis_f64(dir, scratch);
    for (a, y) in acc.iter_mut().zip(scratch.iter()) {
        *a += value * *y;
    }
}

/// Direction of cube-map face `face` at face coordinates `s, t ∈ [-1, 1]` (not normalised).
#[inline]
pub fn cube_direction(face: usize, s: f64, t: f64) -> DVec3 {
    match face {
        0 => DVec3::new(1.0, -t, -s),
        1 => DVec3::new(-1.0, -t, s),
        2 => DVec3::new(s, 1.0, t),
        3 => DVec3::new(s, -1.0, -t),
        4 => DVec3::new(s, -t, 1.0),
        _ => DVec3::new(-s, -t, -1.0),
    }
}

/// Solid angle of the face rectangle `[a0, a1] × [b0, b1]` (face at unit distance).
#[inline]
pub fn cube_rect_solid_angle(a0: f64, a1: f64, b0: f64, b1: f64) -> f64 {
    let f = |a: f64, b: f64| crate::math::atan2(a * b, crate::math::sqrt(a * a + b * b + 1.0));
    f(a1, b1) - f(a0, b1) - f(a1, b0) + f(a0, b0)
}

/// Direction of equirectangular texel centre `(i, j)` and the texel's exact solid angle.
#[inline]
pub fn equirect_texel(width: usize, height: usize, i: usize, j: usize) -> (DVec3, f64) {
    use core::f64::consts::PI;
    let theta0 = PI * j as f64 / height as f64;
    let theta1 = PI * (j + 1) as f64 / height as f64;
    let theta = 0.5 * (theta0 + theta1);
    let phi = 2.0 * PI * ((i as f64 + 0.5) / width as f64 - 0.5);
    let (st, ct) = (crate::math::sin(theta), crate::math::cos(theta));
    let d = DVec3::new(st * crate::math::sin(phi), ct, -st * crate::math::cos(phi));
    let omega = 2.0 * PI / width as f64 * (crate::math::cos(theta0) - crate::math::cos(theta1));
    (d, omega)
}

/// Direction of angular-map texel `(i, j)` and its solid angle, or `None` outside the disc.
#[inline]
pub fn angular_texel(size: usize, i: usize, j: usize) -> Option<(DVec3, f64)> {
    use core::f64::consts::PI;
    let u = 2.0 * (i as f64 + 0.5) / size as f64 - 1.0;
    let v = 1.0 - 2.0 * (j as f64 + 0.5) / size as f64;
    let r = crate::math::sqrt(u * u + v * v);
    if r > 1.0 {
        return None;
    }
    let texel_area = (2.0 / size as f64) * (2.0 / size as f64);
    if r < 1e-12 {
        return Some((DVec3::new(0.0, 0.0, -1.0), texel_area * PI * PI));
    }
    let theta = PI * r;
    let s = crate::math::sin(theta) / r;
    Some((
        DVec3::new(u * s, v * s, -crate::math::cos(theta)),
        texel_area * PI * s,
    ))
}

/// Core of every image projection: `texel(i)` returns `(direction, solid angle)` per texel
/// of a row; rows are summed separately and then in order, for determinism.
fn project_rows(
    rows: usize,
    cols: usize,
    texels: &[Vec3],
    out: &mut [DVec3],
    scratch: &mut [f64],
    row_acc: &mut [DVec3],
    mut texel: impl FnMut(usize, usize) -> Option<(DVec3, f64)>,
) {
    for j in 0..rows {
        row_acc.iter_mut().for_each(|a| *a = DVec3::ZERO);
        for i in 0..cols {
            if let Some((d, w)) = texel(i, j) {
                let v = texels[j * cols + i].as_dvec3() * w;
                accumulate(row_acc, scratch, d.normalize(), v);
            }
        }
        for (o, a) in out.iter_mut().zip(row_acc.iter()) {
            *o += *a;
        }
    }
}

macro_rules! with_buffers {
    ($n:expr, |$out:ident, $scratch:ident, $row:ident| $body:expr) => {{
        let mut $out = [DVec3::ZERO; $n];
        let mut $scratch = [0.0f64; $n];
        let mut $row = [DVec3::ZERO; $n];
        $body;
        let mut sh = ShRgb::<$n>::ZERO;
        for i in 0..$n {
            sh.coeffs[i] = $out[i].as_vec3();
        }
        sh
    }};
}

/// Projects an equirectangular map into `N` coefficients.
pub fn project_equirect<const N: usize>(img: &EquirectImage<'_>) -> Result<ShRgb<N>, ShError> {
    check_len(img.width * img.height, img.texels.len())?;
    Ok(with_buffers!(N, |out, scratch, row| project_equirect_into(
        img,
        &mut out,
        &mut scratch,
        &mut row
    )))
}

fn project_equirect_into(
    img: &EquirectImage<'_>,
    out: &mut [DVec3],
    scratch: &mut [f64],
    row: &mut [DVec3],
) {
    use core::f64::consts::PI;
    let (w, h) = (img.width, img.height);
    // Per row: one polar angle and solid angle; per texel: the azimuth advances by a fixed
    // rotation, so the inner loop has no trigonometry (the recurrence drifts ~1e-16 W).
    let dphi = 2.0 * PI / w as f64;
    let (sd, cd) = (crate::math::sin(dphi), crate::math::cos(dphi));
    let phi0 = PI * (1.0 / w as f64 - 1.0);
    let (s0, c0) = (crate::math::sin(phi0), crate::math::cos(phi0));
    for j in 0..h {
        let theta0 = PI * j as f64 / h as f64;
        let theta1 = PI * (j + 1) as f64 / h as f64;
        let theta = 0.5 * (theta0 + theta1);
        let (st, ct) = (crate::math::sin(theta), crate::math::cos(theta));
        let omega = dphi * (crate::math::cos(theta0) - crate::math::cos(theta1));
        row.iter_mut().for_each(|a| *a = DVec3::ZERO);
        let (mut sp, mut cp) = (s0, c0);
        for i in 0..w {
            let d = DVec3::new(st * sp, ct, -st * cp);
            accumulate(row, scratch, d, img.texels[j * w + i].as_dvec3() * omega);
            let next_c = cp * cd - sp * sd;
            sp = sp * cd + cp * sd;
            cp = next_c;
        }
        for (o, a) in out.iter_mut().zip(row.iter()) {
            *o += *a;
        }
    }
}

/// Projects a cube map into `N` coefficients.
pub fn project_cube<const N: usize>(img: &CubeImage<'_>) -> Result<ShRgb<N>, ShError> {
    for f in img.faces {
        check_len(img.size * img.size, f.len())?;
    }
    Ok(with_buffers!(N, |out, scratch, row| project_cube_into(
        img,
        &mut out,
        &mut scratch,
        &mut row
    )))
}

fn project_cube_into(
    img: &CubeImage<'_>,
    out: &mut [DVec3],
    scratch: &mut [f64],
    row: &mut [DVec3],
) {
    let n = img.size;
    let step = 2.0 / n as f64;
    for (face, texels) in img.faces.iter().enumerate() {
        project_rows(n, n, texels, out, scratch, row, |i, j| {
            let (s0, t0) = (-1.0 + step * i as f64, -1.0 + step * j as f64);
            let d = cube_direction(face, s0 + 0.5 * step, t0 + 0.5 * step);
            Some((d, cube_rect_solid_angle(s0, s0 + step, t0, t0 + step)))
        });
    }
}

/// Projects an angular light-probe map into `N` coefficients.
pub fn project_angular<const N: usize>(img: &AngularImage<'_>) -> Result<ShRgb<N>, ShError> {
    check_len(img.size * img.size, img.texels.len())?;
    Ok(with_buffers!(N, |out, scratch, row| project_angular_into(
        img,
        &mut out,
        &mut scratch,
        &mut row
    )))
}

fn project_angular_into(
    img: &AngularImage<'_>,
    out: &mut [DVec3],
    scratch: &mut [f64],
    row: &mut [DVec3],
) {
    let n = img.size;
    project_rows(n, n, img.texels, out, scratch, row, |i, j| {
        angular_texel(n, i, j)
    });
}

#[cfg(feature = "alloc")]
mod dynamic {
    use alloc::vec;
    use alloc::vec::Vec;

    use glam::{DVec3, Vec3};

    use super::*;
    use crate::coeffs::{ShRgbVec, check_bands};

    /// Projects into `bands` bands through one of the image projections.
    fn run(
        bands: usize,
        f: impl FnOnce(&mut [DVec3], &mut [f64], &mut [DVec3]),
    ) -> Result<ShRgbVec, ShError> {
        check_bands(bands)?;
        let n = bands * bands;
        let (mut out, mut scratch, mut row) =
            (vec![DVec3::ZERO; n], vec![0.0; n], vec![DVec3::ZERO; n]);
        f(&mut out, &mut scratch, &mut row);
        ShRgbVec::from_coeffs(out.iter().map(|c| c.as_vec3()).collect::<Vec<Vec3>>())
    }

    /// [`project_equirect`] for a band count chosen at run time.
    pub fn project_equirect_bands(
        img: &EquirectImage<'_>,
        bands: usize,
    ) -> Result<ShRgbVec, ShError> {
        check_len(img.width * img.height, img.texels.len())?;
        run(bands, |o, s, r| project_equirect_into(img, o, s, r))
    }

    /// [`project_cube`] for a band count chosen at run time.
    pub fn project_cube_bands(img: &CubeImage<'_>, bands: usize) -> Result<ShRgbVec, ShError> {
        for f in img.faces {
            check_len(img.size * img.size, f.len())?;
        }
        run(bands, |o, s, r| project_cube_into(img, o, s, r))
    }

    /// [`project_angular`] for a band count chosen at run time.
    pub fn project_angular_bands(
        img: &AngularImage<'_>,
        bands: usize,
    ) -> Result<ShRgbVec, ShError> {
        check_len(img.size * img.size, img.texels.len())?;
        run(bands, |o, s, r| project_angular_into(img, o, s, r))
    }

    /// Accumulates weighted samples for a band count chosen at run time.
    #[derive(Clone, Debug)]
    pub struct ShAccumulator {
        sums: Vec<DVec3>,
        scratch: Vec<f64>,
    }

    impl ShAccumulator {
        /// An empty accumulator for `bands` bands.
        pub fn new(bands: usize) -> Result<Self, ShError> {
            check_bands(bands)?;
            Ok(Self {
                sums: vec![DVec3::ZERO; bands * bands],
                scratch: vec![0.0; bands * bands],
            })
        }

        /// Adds `value · weight` arriving from unit direction `dir`.
        pub fn add(&mut self, dir: DVec3, value: DVec3, weight: f64) {
            accumulate(&mut self.sums, &mut self.scratch, dir, value * weight);
        }

        /// The coefficients so far.
        pub fn finish(&self) -> ShRgbVec {
            ShRgbVec::from_coeffs(self.sums.iter().map(|c| c.as_vec3()).collect())
                .expect("the accumulator always holds a square count")
        }
    }
}

#[cfg(feature = "alloc")]
pub use dynamic::{
    ShAccumulator, project_angular_bands, project_cube_bands, project_equirect_bands,
};
