//! Rotation and reflection of SH expansions.
//!
//! A rotation `R` (a proper orthogonal 3×3 matrix acting on column vectors) maps an
//! expansion `f` to `g` with `g(R ω) = f(ω)`: the lighting turns with the object. Each band
//! transforms by its own `(2l+1)²` orthogonal matrix; band 1 is `R` itself with rows and
//! columns permuted to `(y, z, x)`, and band `l` follows from band `l-1` by the
//! Ivanic–Ruedenberg recurrence (J. Phys. Chem. 1996, with the 1998 erratum), which needs
//! no trigonometry or Euler angles and is stable for any band count.
//!
//! Band matrices are computed in f64 and rounded to f32 once: built in f32 they carry a
//! rounding *bias* of ~1e-9 per rotation that compounds (10^4 successive rotations shrank
//! band 2 by 9e-5); rounded once, the errors are unbiased and only random-walk.
//!
//! Three ways to rotate, all allocation-free per rotation:
//! - [`rotate_l2`]: one L2 expansion, one pass (fastest for a single L2 rotation);
//! - [`ShRotationL2`]: L1/L2 band matrices, reused across many expansions;
//! - [`ShRotator`] (with `alloc`): any band count, either by band matrices
//!   ([`ShRotator::set_rotation`], reusable) or directly by Euler angles
//!   ([`ShRotator::rotate_direct`], fastest for a single expansion).
//!
//! [`ShRotationL2`] is the allocation-free fast path for L1/L2 (the common runtime case);
//! [`ShRotator`] (with `alloc`) handles any band count and reuses its tables.

use glam::{Mat3, Vec3, Vec3A};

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

#[cfg(feature = "alloc")]
/// Builds band `l >= 2` (`out`, `(2l+1)²`, row-major) from band `l-1` (`prev`) and band 1.
///
/// The recurrence's `P(i, a, b)` terms are tabulated first (`p`: 3 × (2l-1) × (2l+1)),
/// so each output entry is a few multiply-adds over contiguous rows.
fn next_band(
    l: i32,
    r1: &[[f64; 3]; 3],
    prev: &[f64],
    uvw: [&[f64]; 3],
    p: &mut [f64],
    out: &mut [f64],
) {
    let pd = (2 * l - 1) as usize;
    let dim = (2 * l + 1) as usize;
    for i in 0..3 {
        let (r_m1, r_0, r_1) = (r1[i][0], r1[i][1], r1[i][2]);
        for a in 0..pd {
            let prow = &prev[a * pd..(a + 1) * pd];
            let dst = &mut p[(i * pd + a) * dim..(i * pd + a + 1) * dim];
            dst[0] = r_1 * prow[0] + r_m1 * prow[pd - 1];
            dst[dim - 1] = r_1 * prow[pd - 1] - r_m1 * prow[0];
            for (d, v) in dst[1..dim - 1].iter_mut().zip(prow) {
                *d = r_0 * v;
            }
        }
    }
    // Row `a` (in -(l-1)..=l-1) of P(i, a, ·) for i in -1..=1.
    let prow = |i: i32, a: i32| -> &[f64] {
        let k = ((i + 1) as usize * pd + (a + l - 1) as usize) * dim;
        &p[k..k + dim]
    };
    let s2 = core::f64::consts::SQRT_2;
    for m in -l..=l {
        let lo = (m + l) as usize * dim;
        let row = &mut out[lo..lo + dim];
        let (cu, cv, cw) = (
            &uvw[0][lo..lo + dim],
            &uvw[1][lo..lo + dim],
            &uvw[2][lo..lo + dim],
        );
        // V's two P rows and their weights, and W's when it is nonzero.
        let (va, vb, w) = if m == 0 {
            ((1, 1, 1.0), (-1, -1, 1.0), None)
        } else if m > 0 {
            let d1 = m == 1;
            let w = (m < l - 1).then_some(((1, m + 1, 1.0), (-1, -m - 1, 1.0)));
            (
                (1, m - 1, if d1 { s2 } else { 1.0 }),
                (-1, -m + 1, if d1 { 0.0 } else { -1.0 }),
                w,
            )
        } else {
            let d1 = m == -1;
            let w = (-m < l - 1).then_some(((1, m - 1, 1.0), (-1, -m + 1, -1.0)));
            (
                (1, m + 1, if d1 { 0.0 } else { 1.0 }),
                (-1, -m - 1, if d1 { s2 } else { 1.0 }),
                w,
            )
        };
        let (pa, pb) = (prow(va.0, va.1), prow(vb.0, vb.1));
        for ((r, c), (a, b)) in row.iter_mut().zip(cv).zip(pa.iter().zip(pb)) {
            *r = c * (va.2 * a + vb.2 * b);
        }
        if m.abs() < l {
            for ((r, c), u) in row.iter_mut().zip(cu).zip(prow(0, m)) {
                *r += c * u;
            }
        }
        if let Some((wa, wb)) = w {
            let (pa, pb) = (prow(wa.0, wa.1), prow(wb.0, wb.1));
            for ((r, c), (a, b)) in row.iter_mut().zip(cw).zip(pa.iter().zip(pb)) {
                *r += c * (wa.2 * a + wb.2 * b);
            }
        }
    }
}

/// `matrix · input` for one band of fixed size: constant bounds let the compiler unroll
/// it completely (the run-time-sized [`apply_band`] is ~4x slower for L2).
#[inline(always)]
fn apply_fixed<const D: usize, const DD: usize>(
    matrix: &[f32; DD],
    input: &[Vec3; D],
) -> [Vec3; D] {
    // RGB in one SIMD register per coefficient (Vec3A): one multiply-add per matrix entry.
    let v: [Vec3A; D] = core::array::from_fn(|i| Vec3A::from(input[i]));
    core::array::from_fn(|row| {
        let mut acc = Vec3A::ZERO;
        for col in 0..D {
            acc += v[col] * matrix[row * D + col];
        }
        Vec3::from(acc)
    })
}

#[cfg(feature = "alloc")]
#[inline]
fn apply_band(matrix: &[f32], dim: usize, input: &[Vec3A], out: &mut [Vec3]) {
    for (o, m) in out.iter_mut().zip(matrix.chunks_exact(dim)) {
        let mut acc = Vec3A::ZERO;
        for (c, w) in input.iter().zip(m) {
            acc += *c * *w;
        }
        *o = Vec3::from(acc);
    }
}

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
    ///
    /// Band 2 comes from five fixed directions `n_k` instead of the recurrence: the rotated
    /// function satisfies `g(n_k) = f(Rᵀ n_k)`, so `M₂ = A⁻¹ C` with `A_kj = Y_j(n_k)`
    /// (constant, sparse inverse) and `C_kj = Y_j(Rᵀ n_k)`: ~200 flops, no branches.
    /// Computed in f64 and rounded once, for the reason the module docs give.
    pub fn new(r: Mat3) -> Self {
        let r1 = band1(r);
        let mut b1 = [0.0f32; 9];
        for i in 0..3 {
            for j in 0..3 {
                b1[i * 3 + j] = r1[i][j] as f32;
            }
        }
        let rt = r.as_dmat3().transpose();
        let h = core::f64::consts::FRAC_1_SQRT_2;
        // n = x, z, (x+y)/√2, (x+z)/√2, (y+z)/√2, rotated by Rᵀ.
        let dirs = [
            rt.x_axis,
            rt.z_axis,
            (rt.x_axis + rt.y_axis) * h,
            (rt.x_axis + rt.z_axis) * h,
            (rt.y_axis + rt.z_axis) * h,
        ];
        const C2: f64 = 1.092_548_430_592_079_2;
        const C3: f64 = 0.315_391_565_252_520_05;
        const C4: f64 = 0.546_274_215_296_039_6;
        let y = dirs.map(|d| {
            [
                C2 * d.x * d.y,
                C2 * d.y * d.z,
                C3 * (3.0 * d.z * d.z - 1.0),
                C2 * d.x * d.z,
                C4 * (d.x * d.x - d.y * d.y),
            ]
        });
        const K1: f64 = 1.0 / C2;
        const K2: f64 = 2.0 / C2;
        const K3: f64 = 1.0 / (2.0 * C3);
        let mut b2 = [0.0f32; 25];
        for i in 0..5 {
            b2[i] = (K1 * y[1][i] + K2 * y[2][i]) as f32;
            b2[5 + i] = (K1 * y[0][i] + K2 * y[4][i]) as f32;
            b2[10 + i] = (K3 * y[1][i]) as f32;
            b2[15 + i] = (K2 * y[3][i] - K1 * (y[0][i] + y[1][i])) as f32;
            b2[20 + i] = (K2 * y[0][i] + K1 * y[1][i]) as f32;
        }
        Self {
            band1: b1,
            band2: b2,
        }
    }

    /// Rotates the first 1, 4 or 9 coefficients of `coeffs` in place; the rest (bands
    /// above 2) are left untouched, so callers rotating higher bands use [`ShRotator`].
    pub fn rotate_in_place(&self, coeffs: &mut [Vec3]) {
        if coeffs.len() >= 4 {
            let band: &mut [Vec3; 3] = (&mut coeffs[1..4]).try_into().expect("three coefficients");
            *band = apply_fixed::<3, 9>(&self.band1, band);
        }
        if coeffs.len() >= 9 {
            let band: &mut [Vec3; 5] = (&mut coeffs[4..9]).try_into().expect("five coefficients");
            *band = apply_fixed::<5, 25>(&self.band2, band);
        }
    }

    /// Rotates an L2 expansion.
    #[inline]
    pub fn rotate(&self, sh: &crate::ShRgbL2) -> crate::ShRgbL2 {
        // Reads `sh` and writes a fresh value: copying first and rotating in place makes
        // the loads wait on the copy's stores (a store-forwarding stall, ~2x slower).
        let c = &sh.coeffs;
        let b1 = apply_fixed::<3, 9>(&self.band1, &[c[1], c[2], c[3]]);
        let b2 = apply_fixed::<5, 25>(&self.band2, &[c[4], c[5], c[6], c[7], c[8]]);
        crate::ShRgbL2::new([c[0], b1[0], b1[1], b1[2], b2[0], b2[1], b2[2], b2[3], b2[4]])
    }

    /// Rotates an L1 expansion.
    #[inline]
    pub fn rotate_l1(&self, sh: &crate::ShRgbL1) -> crate::ShRgbL1 {
        let c = &sh.coeffs;
        let b1 = apply_fixed::<3, 9>(&self.band1, &[c[1], c[2], c[3]]);
        crate::ShRgbL1::new([c[0], b1[0], b1[1], b1[2]])
    }
}

/// Rotates an L2 expansion by `r` in one pass, without forming band matrices: the fastest
/// way to rotate one expansion once ([`ShRotationL2`] pays off when one rotation is
/// applied to several). Band 1 turns like a vector; band 2 is evaluated at five rotated
/// directions and mapped back through the constant, sparse inverse of its values there.
///
/// All f32, and still unbiased over many compounded rotations: the basis constants only
/// appear paired with their reciprocals, so they are scaled by a common factor (which
/// cancels) chosen so that every f32 constant times its f32 reciprocal is 1 within 4e-11;
/// the off-axis directions are left unnormalised (`|d|² = 2`, undone by exact halving) and
/// the polynomials written homogeneously, so no rounded `1/√2` enters.
pub fn rotate_l2(r: Mat3, sh: &crate::ShRgbL2) -> crate::ShRgbL2 {
    // λ·C2, λ·C2/2 and λ·C3 (C3 = C2/2√3) for λ = 1.0559..., found by
    // `crates/sh/tools/l2_rotation_constants.py`, and the
    // reciprocals 1/(λC2) and 1/(2λC3).
    const C2: f32 = 1.153_652_5;
    const C4: f32 = C2 / 2.0;
    const C3: f32 = 0.333_030_8;
    const K1: f32 = 0.866_812_1;
    const K3: f32 = 1.501_362_7;
    let c = &sh.coeffs;
    let v: [Vec3A; 9] = core::array::from_fn(|i| Vec3A::from(c[i]));
    // Band 1: the (y, z, x) coefficients form a vector that turns with r.
    let (x, y, z) = (v[3], v[1], v[2]);
    let (cx, cy, cz) = (r.x_axis, r.y_axis, r.z_axis);
    let b1x = x * cx.x + y * cy.x + z * cz.x;
    let b1y = x * cx.y + y * cy.y + z * cz.y;
    let b1z = x * cx.z + y * cy.z + z * cz.z;
    // Band 2: h_k = f(Rᵀ n_k) for n = x, z, x+y, x+z, y+z (the last three of norm √2).
    let rt = r.transpose();
    let dirs = [
        rt.x_axis,
        rt.z_axis,
        rt.x_axis + rt.y_axis,
        rt.x_axis + rt.z_axis,
        rt.y_axis + rt.z_axis,
    ];
    let hk = dirs.map(|d| {
        v[4] * (C2 * d.x * d.y)
            + v[5] * (C2 * d.y * d.z)
            + v[6] * (C3 * (2.0 * d.z * d.z - d.x * d.x - d.y * d.y))
            + v[7] * (C2 * d.x * d.z)
            + v[8] * (C4 * (d.x * d.x - d.y * d.y))
    });
    // g = A⁻¹ h, with the factor 2 of the unnormalised directions folded in exactly.
    let b2 = [
        (hk[1] + hk[2]) * K1,
        (hk[0] + hk[4]) * K1,
        hk[1] * K3,
        (hk[3] - hk[0] - hk[1]) * K1,
        (hk[0] * 2.0 + hk[1]) * K1,
    ];
    let [b4, b5, b6, b7, b8] = b2.map(Vec3::from);
    crate::ShRgbL2::new([c[0], b1y.into(), b1z.into(), b1x.into(), b4, b5, b6, b7, b8])
}

#[cfg(feature = "alloc")]
pub use rotator::ShRotator;

#[cfg(feature = "alloc")]
mod rotator {
    use alloc::vec;
    use alloc::vec::Vec;

    use glam::{DVec3, Mat3, Vec3, Vec3A};

    use super::{apply_band, band1, next_band, uvw};
    use crate::ShError;

    /// Rotates expansions of up to `bands` bands; holds the recurrence factors and the
    /// current band matrices, so a new rotation allocates nothing.
    #[derive(Clone, Debug)]
    pub struct ShRotator {
        bands: usize,
        /// Recurrence factors `u`, `v`, `w` of every band >= 2, each concatenated.
        uvw: [Vec<f64>; 3],
        /// Band matrices `0..bands` in f64 (what the recurrence reads), row-major, concatenated.
        exact: Vec<f64>,
        /// The same rounded to f32 (what rotation applies).
        matrices: Vec<f32>,
        /// Scratch for the recurrence's tabulated terms.
        scratch: Vec<f64>,
        /// The quarter turn about x, `M(Rx(90°))`, per band as compressed rows (about
        /// half of each block is zero), for [`ShRotator::rotate_direct`]: `(column, value)`.
        quarter: Vec<(u16, f32)>,
        /// Its transpose, the same way.
        quarter_t: Vec<(u16, f32)>,
        /// Per band, the start of each row in `quarter` / `quarter_t` (`2l + 2` offsets).
        quarter_rows: Vec<Vec<(u32, u32)>>,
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
            let mut uvw_table = [
                vec![0.0f64; total],
                vec![0.0f64; total],
                vec![0.0f64; total],
            ];
            for l in 2..bands as i32 {
                let off = block_offset(l as usize);
                let dim = 2 * l + 1;
                for m in -l..=l {
                    for n in -l..=l {
                        let k = off + ((m + l) * dim + (n + l)) as usize;
                        let f = uvw(l, m, n);
                        for c in 0..3 {
                            uvw_table[c][k] = f[c];
                        }
                    }
                }
            }
            let mut r = Self {
                bands,
                uvw: uvw_table,
                exact: vec![0.0; total],
                matrices: vec![0.0; total],
                scratch: vec![0.0; 3 * (2 * bands) * (2 * bands + 1)],
                quarter: Vec::new(),
                quarter_t: Vec::new(),
                quarter_rows: Vec::new(),
            };
            // Exactly a quarter turn (y → z, z → -y): f32 cos(π/2) would be -4.4e-8.
            r.set_rotation(Mat3::from_cols(Vec3::X, Vec3::Z, -Vec3::Y));
            for l in 0..bands {
                let dim = 2 * l + 1;
                let block = r.exact[block_offset(l)..block_offset(l) + dim * dim].to_vec();
                let mut rows = Vec::with_capacity(dim + 1);
                for i in 0..dim {
                    rows.push((r.quarter.len() as u32, r.quarter_t.len() as u32));
                    for j in 0..dim {
                        if block[i * dim + j].abs() > 1e-9 {
                            r.quarter.push((j as u16, block[i * dim + j] as f32));
                        }
                        // Row i of the transpose is column i of the block.
                        if block[j * dim + i].abs() > 1e-9 {
                            r.quarter_t.push((j as u16, block[j * dim + i] as f32));
                        }
                    }
                }
                rows.push((r.quarter.len() as u32, r.quarter_t.len() as u32));
                r.quarter_rows.push(rows);
            }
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
                    let range = block_offset(l)..block_offset(l) + dim * dim;
                    let uvw = [
                        &self.uvw[0][range.clone()],
                        &self.uvw[1][range.clone()],
                        &self.uvw[2][range],
                    ];
                    next_band(
                        l as i32,
                        &r1,
                        prev,
                        uvw,
                        &mut self.scratch,
                        &mut rest[..dim * dim],
                    );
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
            out.copy_from_slice(input);
            self.rotate_in_place(out)
        }

        /// The band count of `coeffs`, if it is a whole number of bands this rotator handles.
        fn bands_of(&self, coeffs: &[Vec3]) -> Result<usize, ShError> {
            let bands = crate::basis::bands_of_count(coeffs.len()).ok_or(ShError::NotSquare {
                count: coeffs.len(),
            })?;
            if bands > self.bands {
                return Err(ShError::BandCount {
                    bands,
                    max: self.bands,
                });
            }
            Ok(bands)
        }

        /// Rotates in place, band by band through a scratch band on the stack.
        pub fn rotate_in_place(&self, coeffs: &mut [Vec3]) -> Result<(), ShError> {
            let bands = self.bands_of(coeffs)?;
            // A scratch band on the stack, sized for the common case to keep it cheap.
            if bands <= 16 {
                self.rotate_bands::<31>(coeffs, bands);
            } else {
                self.rotate_bands::<{ 2 * crate::basis::MAX_BANDS - 1 }>(coeffs, bands);
            }
            Ok(())
        }

        /// Rotates `coeffs` by `r` without building band matrices: `R = Rz(α) Ry(β) Rz(γ)`
        /// with `Ry(β) = Rx(-90°) Rz(β) Rx(90°)`, so each band needs three rotations about
        /// z (cosines and sines of `mθ`) and two applications of the fixed, half-empty
        /// quarter-turn matrix. For a single expansion this is faster than
        /// [`set_rotation`](Self::set_rotation) followed by
        /// [`rotate_in_place`](Self::rotate_in_place) (`docs/BENCHMARKS.md`), and as
        /// accurate: the Euler
        /// angles are extracted so that near-gimbal rotations stay within rounding of `r`,
        /// and each band's per-channel norm (which a rotation preserves) is restored
        /// afterwards, so the f32 rounding of the quarter turn cannot compound into a gain
        /// or loss over many rotations.
        pub fn rotate_direct(&self, r: Mat3, coeffs: &mut [Vec3]) -> Result<(), ShError> {
            let bands = self.bands_of(coeffs)?;
            if bands <= 8 {
                self.rotate_direct_bands::<16>(r, coeffs, bands);
            } else if bands <= 16 {
                self.rotate_direct_bands::<31>(r, coeffs, bands);
            } else {
                self.rotate_direct_bands::<{ 2 * crate::basis::MAX_BANDS - 1 }>(r, coeffs, bands);
            }
            Ok(())
        }

        fn rotate_direct_bands<const CAP: usize>(
            &self,
            r: Mat3,
            coeffs: &mut [Vec3],
            bands: usize,
        ) {
            let [alpha, beta, gamma] = zyz_cos_sin(r);
            // cos/sin of mθ by the Chebyshev recurrence in f64.
            let trig = |[c1, s1]: [f64; 2]| -> [[f32; 2]; CAP] {
                let mut t = [[0.0f32; 2]; CAP];
                let (mut c_prev, mut s_prev, mut c, mut s) = (1.0f64, 0.0f64, c1, s1);
                t[0] = [1.0, 0.0];
                for m in 1..bands.min(CAP) {
                    t[m] = [c as f32, s as f32];
                    let (cn, sn) = (2.0 * c1 * c - c_prev, 2.0 * c1 * s - s_prev);
                    (c_prev, s_prev, c, s) = (c, s, cn, sn);
                }
                t
            };
            let (ta, tb, tg) = (trig(alpha), trig(beta), trig(gamma));
            let mut a = [Vec3A::ZERO; CAP];
            let mut b = [Vec3A::ZERO; CAP];
            for l in 0..bands {
                let dim = 2 * l + 1;
                let lo = l * l;
                let mut before = DVec3::ZERO;
                for (x, c) in a.iter_mut().zip(&coeffs[lo..lo + dim]) {
                    *x = Vec3A::from(*c);
                    before += c.as_dvec3() * c.as_dvec3();
                }
                let rows = &self.quarter_rows[l];
                rotate_z(&mut a[..dim], l, &tg);
                // Each output row accumulates in a register (a scatter-add would stall on
                // its own stores).
                for i in 0..dim {
                    let (s0, s1) = (rows[i].0 as usize, rows[i + 1].0 as usize);
                    b[i] = self.quarter[s0..s1]
                        .iter()
                        .fold(Vec3A::ZERO, |acc, &(j, v)| acc + a[j as usize] * v);
                }
                rotate_z(&mut b[..dim], l, &tb);
                for i in 0..dim {
                    let (s0, s1) = (rows[i].1 as usize, rows[i + 1].1 as usize);
                    a[i] = self.quarter_t[s0..s1]
                        .iter()
                        .fold(Vec3A::ZERO, |acc, &(j, v)| acc + b[j as usize] * v);
                }
                rotate_z(&mut a[..dim], l, &ta);
                // Rotation preserves each band's norm per channel; restoring it removes
                // the bias f32 rounding of the quarter turn would otherwise compound.
                // Norms in f64: an f32 sum of squares is itself biased at this level.
                let after = a[..dim].iter().fold(DVec3::ZERO, |acc, x| {
                    let d = Vec3::from(*x).as_dvec3();
                    acc + d * d
                });
                let ratio = DVec3::select(after.cmpgt(DVec3::ZERO), before / after, DVec3::ONE);
                let scale = DVec3::new(
                    crate::math::sqrt(ratio.x),
                    crate::math::sqrt(ratio.y),
                    crate::math::sqrt(ratio.z),
                );
                // Scale in f64 and round once: an f32 scale factor is quantised more finely
                // below 1 than above it, which would itself shrink the norm over time.
                for (c, x) in coeffs[lo..lo + dim].iter_mut().zip(&a[..dim]) {
                    *c = (Vec3::from(*x).as_dvec3() * scale).as_vec3();
                }
            }
        }

        fn rotate_bands<const CAP: usize>(&self, coeffs: &mut [Vec3], bands: usize) {
            let mut scratch = [Vec3A::ZERO; CAP];
            for l in 0..bands {
                let dim = 2 * l + 1;
                let lo = l * l;
                for (s, c) in scratch.iter_mut().zip(&coeffs[lo..lo + dim]) {
                    *s = Vec3A::from(*c);
                }
                apply_band(
                    self.band_matrix(l),
                    dim,
                    &scratch[..dim],
                    &mut coeffs[lo..lo + dim],
                );
            }
        }
    }

    /// Rotation about z of one band (`v[l + m]` holds order `m`) by the angle whose
    /// cosines and sines of `mθ` are `t[m]`: the `(m, -m)` pair turns like `(x + iy)^m`.
    #[inline(always)]
    fn rotate_z(v: &mut [Vec3A], l: usize, t: &[[f32; 2]]) {
        for m in 1..=l {
            let [c, s] = t[m];
            let (p, n) = (v[l + m], v[l - m]);
            v[l + m] = p * c - n * s;
            v[l - m] = p * s + n * c;
        }
    }

    /// Cosines and sines of the ZYZ Euler angles `(α, β, γ)` with `r = Rz(α) Ry(β) Rz(γ)`,
    /// found algebraically (no trigonometry). `α + γ` (or `α - γ` near β = π) comes from
    /// the well-conditioned combinations `(1 ± cos β)(cos, sin)(α ± γ)`, so near gimbal
    /// lock the angles reproduce `r` to rounding instead of amplifying it.
    pub(super) fn zyz_cos_sin(r: Mat3) -> [[f64; 2]; 3] {
        let m = r.as_dmat3();
        let e = |i: usize, j: usize| m.col(j)[i];
        let unit = |c: f64, s: f64| {
            let n = crate::math::sqrt(c * c + s * s);
            if n > 0.0 { [c / n, s / n] } else { [1.0, 0.0] }
        };
        let sb = crate::math::sqrt(e(0, 2) * e(0, 2) + e(1, 2) * e(1, 2));
        let beta = unit(e(2, 2), sb);
        let alpha = unit(e(0, 2), e(1, 2));
        let gamma = if e(2, 2) >= 0.0 {
            // σ = α + γ, then γ = σ - α.
            let [cs, ss] = unit(e(0, 0) + e(1, 1), e(1, 0) - e(0, 1));
            [cs * alpha[0] + ss * alpha[1], ss * alpha[0] - cs * alpha[1]]
        } else {
            // δ = α - γ, then γ = α - δ.
            let [cd, sd] = unit(-(e(0, 0) - e(1, 1)), -(e(1, 0) + e(0, 1)));
            [alpha[0] * cd + alpha[1] * sd, alpha[1] * cd - alpha[0] * sd]
        };
        [alpha, beta, gamma]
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
