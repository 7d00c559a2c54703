//! Rotation and reflection of SH expansions.
//!
//! A rotation `R` (a proper orthogonal 3×3 matrix acting on column vectors) maps an
//! expansion `f` to `g` with `g(R ω) = f(ω)`: the lighting turns with the object. Each band
//! transforms by its own `(2l+1)²` orthogonal matrix; band 1 is `R` itself with rows and
//! columns permuted to `(y, z, x)`, and band `l` follows from band `l-1` by the
//! Ivanic–Ruedenberg recurrence (J. Phys. Chem. 1996, with the 1998 erratum), which needs
//! no trigonometry or Euler angles and is stable for any band count.
//!
//! [`ShRotationL2`] is the allocation-free fast path for L1/L2 (the common runtime case);
//! [`ShRotator`] (with `alloc`) handles any band count and reuses its tables.

use glam::{Mat3, Vec3};

/// Band-1 rotation matrix in the `(y, z, x)` order of `m = -1, 0, 1`, as `[row][col]`.
///
/// The recurrence runs in f64 and rounds once at the end: built in f32, the band matrices
/// carry a rounding *bias* of ~1e-9 per rotation that compounds (10^4 successive rotations
/// shrank band 2 by 9e-5); rounded once, the errors are unbiased and only random-walk.
#[inline]
fn band1(r: Mat3) -> [[f64; 3]; 3] {
    const PERM: [usize; 3] = [1, 2, 0];
    let mut m = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            // glam is column-major: `col(j)[i]` is row i, column j.
            m[i][j] = r.col(PERM[j])[PERM[i]] as f64;
        }
    }
    m
}

#[cfg(feature = "alloc")]
/// The Ivanic–Ruedenberg scalar factors `(u, v, w)` of entry `(m, n)` of band `l`.
fn uvw(l: i32, m: i32, n: i32) -> [f64; 3] {
    let d = if m == 0 { 1.0 } else { 0.0 };
    let am = m.abs() as f64;
    let lf = l as f64;
    let denom = if n.abs() == l {
        (2.0 * lf) * (2.0 * lf - 1.0)
    } else {
        ((l + n) * (l - n)) as f64
    };
    let u = crate::math::sqrt((lf + m as f64) * (lf - m as f64) / denom);
    let v =
        0.5 * crate::math::sqrt((1.0 + d) * (lf + am - 1.0) * (lf + am) / denom) * (1.0 - 2.0 * d);
    let w = -0.5 * crate::math::sqrt(((lf - am - 1.0) * (lf - am)).max(0.0) / denom) * (1.0 - d);
    [u, v, w]
}

/// Builds band `l >= 2` (`out`, `(2l+1)²`, row-major) from band `l-1` (`prev`) and band 1.
fn next_band(l: i32, r1: &[[f64; 3]; 3], prev: &[f64], uvw: &[[f64; 3]], out: &mut [f64]) {
    let pd = (2 * l - 1) as usize;
    let prev_at = |a: i32, b: i32| prev[(a + l - 1) as usize * pd + (b + l - 1) as usize];
    // R1(i, j) for i, j in -1..=1.
    let r = |i: i32, j: i32| r1[(i + 1) as usize][(j + 1) as usize];
    let p = |i: i32, a: i32, b: i32| -> f64 {
        if b == l {
            r(i, 1) * prev_at(a, l - 1) - r(i, -1) * prev_at(a, -l + 1)
        } else if b == -l {
            r(i, 1) * prev_at(a, -l + 1) + r(i, -1) * prev_at(a, l - 1)
        } else {
            r(i, 0) * prev_at(a, b)
        }
    };
    let dim = (2 * l + 1) as usize;
    for m in -l..=l {
        for n in -l..=l {
            let k = (m + l) as usize * dim + (n + l) as usize;
            let [cu, cv, cw] = uvw[k];
            let mut value = 0.0;
            if cu != 0.0 {
                value += cu * p(0, m, n);
            }
            if cv != 0.0 {
                let v = if m == 0 {
                    p(1, 1, n) + p(-1, -1, n)
                } else if m > 0 {
                    let d1 = if m == 1 { 1.0 } else { 0.0 };
                    p(1, m - 1, n) * crate::math::sqrt(1.0 + d1) - p(-1, -m + 1, n) * (1.0 - d1)
                } else {
                    let d1 = if m == -1 { 1.0 } else { 0.0 };
                    p(1, m + 1, n) * (1.0 - d1) + p(-1, -m - 1, n) * crate::math::sqrt(1.0 + d1)
                };
                value += cv * v;
            }
            if cw != 0.0 {
                let w = if m > 0 {
                    p(1, m + 1, n) + p(-1, -m - 1, n)
                } else {
                    p(1, m - 1, n) - p(-1, -m + 1, n)
                };
                value += cw * w;
            }
            out[k] = value;
        }
    }
}

#[inline]
fn apply_band(matrix: &[f32], dim: usize, input: &[Vec3], out: &mut [Vec3]) {
    for (row, o) in out.iter_mut().enumerate().take(dim) {
        let mut acc = Vec3::ZERO;
        for (col, c) in input.iter().enumerate().take(dim) {
            acc += *c * matrix[row * dim + col];
        }
        *o = acc;
    }
}

/// The `(u, v, w)` factors of band 2 (`w` vanishes there), as [`uvw`] computes them.
const UVW_L2: [[f64; 3]; 25] = {
    const H: f64 = 0.353_553_390_593_273_8;
    const S: f64 = 0.866_025_403_784_438_6;
    const Q: f64 = 0.612_372_435_695_794_5;
    const A: f64 = 0.577_350_269_189_625_7;
    const B: f64 = 1.154_700_538_379_251_5;
    const C: f64 = 0.288_675_134_594_812_87;
    const G: f64 = 0.707_106_781_186_547_6;
    [
        [0.0, 0.5, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, S, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.5, 0.0],
        [0.5, H, 0.0],
        [1.0, G, 0.0],
        [S, Q, 0.0],
        [1.0, G, 0.0],
        [0.5, H, 0.0],
        [A, -C, 0.0],
        [B, -A, 0.0],
        [1.0, -0.5, 0.0],
        [B, -A, 0.0],
        [A, -C, 0.0],
        [0.5, H, 0.0],
        [1.0, G, 0.0],
        [S, Q, 0.0],
        [1.0, G, 0.0],
        [0.5, H, 0.0],
        [0.0, 0.5, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, S, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.5, 0.0],
    ]
};

/// Rotation matrices of bands 1 and 2: rotates L1 and L2 expansions without allocating.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShRotationL2 {
    /// Band 1, row-major, `m = -1, 0, 1`.
    pub band1: [f32; 9],
    /// Band 2, row-major, `m = -2..=2`.
    pub band2: [f32; 25],
}

impl ShRotationL2 {
    /// The band matrices of rotation `r` (orthonormal, determinant +1).
    pub fn new(r: Mat3) -> Self {
        let r1 = band1(r);
        let mut b1 = [0.0; 9];
        for i in 0..3 {
            b1[i * 3..i * 3 + 3].copy_from_slice(&r1[i]);
        }
        let mut b2 = [0.0; 25];
        next_band(2, &r1, &b1, &UVW_L2, &mut b2);
        Self {
            band1: b1.map(|v| v as f32),
            band2: b2.map(|v| v as f32),
        }
    }

    /// Rotates the first 1, 4 or 9 coefficients of `coeffs` in place; the rest (bands
    /// above 2) are left untouched, so callers rotating higher bands use [`ShRotator`].
    pub fn rotate_in_place(&self, coeffs: &mut [Vec3]) {
        if coeffs.len() >= 4 {
            let input = [coeffs[1], coeffs[2], coeffs[3]];
            apply_band(&self.band1, 3, &input, &mut coeffs[1..4]);
        }
        if coeffs.len() >= 9 {
            let input = [coeffs[4], coeffs[5], coeffs[6], coeffs[7], coeffs[8]];
            apply_band(&self.band2, 5, &input, &mut coeffs[4..9]);
        }
    }

    /// Rotates an L2 expansion.
    #[inline]
    pub fn rotate(&self, sh: &crate::ShRgbL2) -> crate::ShRgbL2 {
        let mut out = *sh;
        self.rotate_in_place(&mut out.coeffs);
        out
    }

    /// Rotates an L1 expansion.
    #[inline]
    pub fn rotate_l1(&self, sh: &crate::ShRgbL1) -> crate::ShRgbL1 {
        let mut out = *sh;
        self.rotate_in_place(&mut out.coeffs);
        out
    }
}

#[cfg(feature = "alloc")]
pub use rotator::ShRotator;

#[cfg(feature = "alloc")]
mod rotator {
    use alloc::vec;
    use alloc::vec::Vec;

    use glam::{Mat3, Vec3};

    use super::{apply_band, band1, next_band, uvw};
    use crate::ShError;

    /// Rotates expansions of up to `bands` bands; holds the recurrence factors and the
    /// current band matrices, so a new rotation allocates nothing.
    #[derive(Clone, Debug)]
    pub struct ShRotator {
        bands: usize,
        /// Recurrence factors of every band >= 2, concatenated.
        uvw: Vec<[f64; 3]>,
        /// Band matrices `0..bands` in f64 (what the recurrence reads), row-major, concatenated.
        exact: Vec<f64>,
        /// The same rounded to f32 (what rotation applies).
        matrices: Vec<f32>,
    }

    /// Offset of band `l`'s `(2l+1)²` block in the concatenated band storage.
    fn block_offset(l: usize) -> usize {
        // Σ_{k<l} (2k+1)² = l(2l-1)(2l+1)/3.
        if l == 0 {
            0
        } else {
            l * (2 * l - 1) * (2 * l + 1) / 3
        }
    }

    impl ShRotator {
        /// A rotator for `bands` bands (`1..=MAX_BANDS`), set to the identity.
        pub fn new(bands: usize) -> Result<Self, ShError> {
            crate::coeffs::check_bands(bands)?;
            let total = block_offset(bands);
            let mut uvw_table = vec![[0.0f64; 3]; total];
            for l in 2..bands as i32 {
                let off = block_offset(l as usize);
                let dim = 2 * l + 1;
                for m in -l..=l {
                    for n in -l..=l {
                        let k = off + ((m + l) * dim + (n + l)) as usize;
                        uvw_table[k] = uvw(l, m, n);
                    }
                }
            }
            let mut r = Self {
                bands,
                uvw: uvw_table,
                exact: vec![0.0; total],
                matrices: vec![0.0; total],
            };
            r.set_rotation(Mat3::IDENTITY);
            Ok(r)
        }

        /// Number of bands this rotator handles.
        pub fn bands(&self) -> usize {
            self.bands
        }

        /// Recomputes the band matrices for rotation `r` (orthonormal, determinant +1).
        pub fn set_rotation(&mut self, r: Mat3) {
            self.exact[0] = 1.0;
            if self.bands >= 2 {
                let r1 = band1(r);
                for i in 0..3 {
                    self.exact[1 + i * 3..1 + i * 3 + 3].copy_from_slice(&r1[i]);
                }
                for l in 2..self.bands {
                    let (done, rest) = self.exact.split_at_mut(block_offset(l));
                    let prev = &done[block_offset(l - 1)..];
                    let dim = 2 * l + 1;
                    let uvw = &self.uvw[block_offset(l)..block_offset(l) + dim * dim];
                    next_band(l as i32, &r1, prev, uvw, &mut rest[..dim * dim]);
                }
            }
            for (m, e) in self.matrices.iter_mut().zip(&self.exact) {
                *m = *e as f32;
            }
        }

        /// The `(2l+1)²` row-major matrix of band `l`.
        pub fn band_matrix(&self, l: usize) -> &[f32] {
            let dim = 2 * l + 1;
            &self.matrices[block_offset(l)..block_offset(l) + dim * dim]
        }

        /// Rotates `input` into `out` (both `n²` long with `n <= bands`).
        pub fn rotate(&self, input: &[Vec3], out: &mut [Vec3]) -> Result<(), ShError> {
            let bands = crate::basis::bands_of_count(input.len())
                .ok_or(ShError::NotSquare { count: input.len() })?;
            if bands > self.bands || out.len() != input.len() {
                return Err(ShError::LengthMismatch {
                    expected: input.len().min(self.bands * self.bands),
                    found: out.len(),
                });
            }
            for l in 0..bands {
                let dim = 2 * l + 1;
                let lo = l * l;
                apply_band(
                    self.band_matrix(l),
                    dim,
                    &input[lo..lo + dim],
                    &mut out[lo..lo + dim],
                );
            }
            Ok(())
        }

        /// Rotates in place, band by band through a scratch band on the stack.
        pub fn rotate_in_place(&self, coeffs: &mut [Vec3]) -> Result<(), ShError> {
            let bands = crate::basis::bands_of_count(coeffs.len()).ok_or(ShError::NotSquare {
                count: coeffs.len(),
            })?;
            if bands > self.bands {
                return Err(ShError::BandCount {
                    bands,
                    max: self.bands,
                });
            }
            let mut scratch = [Vec3::ZERO; 2 * crate::basis::MAX_BANDS - 1];
            for l in 0..bands {
                let dim = 2 * l + 1;
                let lo = l * l;
                scratch[..dim].copy_from_slice(&coeffs[lo..lo + dim]);
                apply_band(
                    self.band_matrix(l),
                    dim,
                    &scratch[..dim],
                    &mut coeffs[lo..lo + dim],
                );
            }
            Ok(())
        }
    }
}

/// A coordinate axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Axis {
    /// x.
    X,
    /// y.
    Y,
    /// z.
    Z,
}

/// Reflects an expansion through the plane normal to `axis` (`g(ω') = f(ω)` with the
/// `axis` component of `ω` negated), in place: converts between right- and left-handed
/// frames. Each coefficient only changes sign.
pub fn reflect(coeffs: &mut [Vec3], axis: Axis) {
    let mut l = 0usize;
    for (i, c) in coeffs.iter_mut().enumerate() {
        while (l + 1) * (l + 1) <= i {
            l += 1;
        }
        let m = i as i64 - (l * (l + 1)) as i64;
        let odd = match axis {
            // x → -x: cos(mφ) terms pick up (-1)^m, sin(mφ) terms (-1)^(m+1).
            Axis::X => (if m >= 0 { m } else { -m + 1 }) % 2 == 1,
            // y → -y: sin(mφ) terms change sign.
            Axis::Y => m < 0,
            // z → -z: parity (-1)^(l+m).
            Axis::Z => (l as i64 + m).rem_euclid(2) == 1,
        };
        if odd {
            *c = -*c;
        }
    }
}
