//! The real spherical-harmonic basis.
//!
//! Conventions (see the crate docs for the full statement):
//! - coefficient `i` holds band `l`, order `m` at `i = l(l+1) + m`, `-l <= m <= l`;
//! - orthonormal over the unit sphere: `∫ Y_i Y_j dω = δ_ij`;
//! - no Condon–Shortley phase: `Y_1^{-1} = +c·y`, `Y_1^0 = +c·z`, `Y_1^1 = +c·x`;
//! - the polynomials are in the Cartesian components of a unit direction as given
//!   (irv uses the glTF frame: right-handed, +Y up), so the zonal (`m = 0`) axis is +Z.
//!
//! Bands `l <= 4` use closed-form polynomials; higher bands use the fully normalised
//! associated-Legendre recurrence, which never forms factorials and so keeps f32 accurate
//! far beyond the `l ≈ 17` where factorial normalisation breaks down.

use glam::{DVec3, Vec3};

/// The largest band count the crate accepts (`l <= 127`), which bounds table sizes and
/// keeps every index computation far from overflow.
pub const MAX_BANDS: usize = 128;

/// Number of coefficients of an expansion with `bands` bands (`l < bands`): `bands²`.
#[inline]
pub const fn coefficient_count(bands: usize) -> usize {
    bands * bands
}

/// Index of band `l`, order `m`: `l(l+1) + m`.
#[inline]
pub const fn index(l: usize, m: i32) -> usize {
    ((l * (l + 1)) as isize + m as isize) as usize
}

/// The band count of a coefficient count, if it is a perfect square in `1..=MAX_BANDS²`.
pub const fn bands_of_count(count: usize) -> Option<usize> {
    let mut b = 1;
    while b <= MAX_BANDS {
        if b * b == count {
            return Some(b);
        }
        if b * b > count {
            return None;
        }
        b += 1;
    }
    None
}

/// `⌊√n⌋` for perfect squares up to `MAX_BANDS²` (the band count of `n` coefficients).
const fn isqrt(n: usize) -> usize {
    match bands_of_count(n) {
        Some(b) => b,
        None => 0,
    }
}

/// Bands whose recurrence factors are tabulated at compile time.
const TABLE_BANDS: usize = 32;

/// `√x` by Newton's method, usable in constants (within an ulp of `f64::sqrt`).
const fn const_sqrt(x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let mut g = if x > 1.0 { x } else { 1.0 };
    let mut i = 0;
    while i < 64 {
        g = 0.5 * (g + x / g);
        i += 1;
    }
    g
}

/// Recurrence factors for `m <= l < TABLE_BANDS` at `l(l+1)/2 + m`: for `l = m` the
/// diagonal step `√((2m+1)/2m)`, for `l = m+1` the first step `√(2m+3)`, otherwise
/// `(a, b)` of the three-term step. Tabulating them removes two square roots per
/// coefficient from every evaluation above `l = 4`.
static RECURRENCE: [(f64, f64); TABLE_BANDS * (TABLE_BANDS + 1) / 2] = {
    let mut t = [(0.0, 0.0); TABLE_BANDS * (TABLE_BANDS + 1) / 2];
    let mut l = 0;
    while l < TABLE_BANDS {
        let mut m = 0;
        while m <= l {
            let (a2, b2) = factors_squared(l, m);
            t[l * (l + 1) / 2 + m] = (const_sqrt(a2), const_sqrt(b2));
            m += 1;
        }
        l += 1;
    }
    t
};

/// The squares of the recurrence factors of `(l, m)` (rational, so exact in constants).
const fn factors_squared(l: usize, m: usize) -> (f64, f64) {
    let (lf, mf) = (l as f64, m as f64);
    if l == m {
        if m == 0 {
            (1.0, 0.0)
        } else {
            ((2.0 * mf + 1.0) / (2.0 * mf), 0.0)
        }
    } else if l == m + 1 {
        (2.0 * mf + 3.0, 0.0)
    } else {
        let lm1 = lf - 1.0;
        (
            (4.0 * lf * lf - 1.0) / (lf * lf - mf * mf),
            (lm1 * lm1 - mf * mf) / (4.0 * lm1 * lm1 - 1.0),
        )
    }
}

/// The recurrence factors of `(l, m)`, from the table or computed.
#[inline(always)]
fn recurrence_factors(l: usize, m: usize) -> (f64, f64) {
    if l < TABLE_BANDS {
        RECURRENCE[l * (l + 1) / 2 + m]
    } else {
        let (a2, b2) = factors_squared(l, m);
        (crate::math::sqrt(a2), crate::math::sqrt(b2))
    }
}

macro_rules! impl_basis {
    ($float:ty, $vec:ty, $eval:ident, $eval_fixed:ident, $recurrence:ident, $recurrence_cap:ident, $closed:ident) => {
        /// Evaluates every basis function of `out.len()` coefficients (a perfect square) at
        /// the unit direction `dir`.
        ///
        /// `dir` should be normalised; the polynomials are evaluated as given. Returns
        /// `false`, leaving `out` untouched, when `out.len()` is not a square number of at
        /// most [`MAX_BANDS`]² coefficients.
        #[inline]
        pub fn $eval(dir: $vec, out: &mut [$float]) -> bool {
            let Some(bands) = bands_of_count(out.len()) else {
                return false;
            };
            if bands <= 5 {
                $closed(dir, out);
            } else {
                $closed(dir, &mut out[..25]);
                $recurrence(dir, bands, 5, out);
            }
            true
        }

        /// Evaluates `N` basis functions (`N` a perfect square, checked at compile time)
        /// into an array. The band count is a constant, so the closed-form path for
        /// `N <= 25` is straight-line code.
        #[inline(always)]
        pub fn $eval_fixed<const N: usize>(dir: $vec) -> [$float; N] {
            const { assert!(bands_of_count(N).is_some(), "N must be a perfect square") };
            let mut out = [0.0; N];
            if N <= 25 {
                $closed(dir, &mut out);
            } else {
                $closed(dir, &mut out[..25]);
                $recurrence(dir, isqrt(N), 5, &mut out);
            }
            out
        }

        /// Closed-form polynomials for `l <= 4`; `out.len()` is 1, 4, 9, 16 or 25.
        // One body serves f32 and f64: literals carry f64 precision and round for f32.
        #[allow(clippy::excessive_precision)]
        #[inline(always)]
        fn $closed(d: $vec, out: &mut [$float]) {
            let (x, y, z) = (d.x, d.y, d.z);
            let n = out.len();
            out[0] = 0.282_094_791_773_878_14;
            if n <= 1 {
                return;
            }
            let c1 = 0.488_602_511_902_919_9;
            out[1] = c1 * y;
            out[2] = c1 * z;
            out[3] = c1 * x;
            if n <= 4 {
                return;
            }
            let (x2, y2, z2) = (x * x, y * y, z * z);
            out[4] = 1.092_548_430_592_079_2 * x * y;
            out[5] = 1.092_548_430_592_079_2 * y * z;
            out[6] = 0.315_391_565_252_520_05 * (3.0 * z2 - 1.0);
            out[7] = 1.092_548_430_592_079_2 * x * z;
            out[8] = 0.546_274_215_296_039_6 * (x2 - y2);
            if n <= 9 {
                return;
            }
            out[9] = 0.590_043_589_926_643_5 * y * (3.0 * x2 - y2);
            out[10] = 2.890_611_442_640_554 * x * y * z;
            out[11] = 0.457_045_799_464_465_8 * y * (5.0 * z2 - 1.0);
            out[12] = 0.373_176_332_590_115_4 * z * (5.0 * z2 - 3.0);
            out[13] = 0.457_045_799_464_465_8 * x * (5.0 * z2 - 1.0);
            out[14] = 1.445_305_721_320_277 * z * (x2 - y2);
            out[15] = 0.590_043_589_926_643_5 * x * (x2 - 3.0 * y2);
            if n <= 16 {
                return;
            }
            out[16] = 2.503_342_941_796_704_6 * x * y * (x2 - y2);
            out[17] = 1.770_130_769_779_930_4 * y * z * (3.0 * x2 - y2);
            out[18] = 0.946_174_695_757_560_1 * x * y * (7.0 * z2 - 1.0);
            out[19] = 0.669_046_543_557_289_2 * y * z * (7.0 * z2 - 3.0);
            out[20] = 0.105_785_546_915_204_31 * (35.0 * z2 * z2 - 30.0 * z2 + 3.0);
            out[21] = 0.669_046_543_557_289_2 * x * z * (7.0 * z2 - 3.0);
            out[22] = 0.473_087_347_878_780_04 * (x2 - y2) * (7.0 * z2 - 1.0);
            out[23] = 1.770_130_769_779_930_4 * x * z * (x2 - 3.0 * y2);
            out[24] = 0.625_835_735_449_176_1 * (x2 * (x2 - 3.0 * y2) - y2 * (3.0 * x2 - y2));
        }

        /// Fully normalised recurrence for bands `first_band..bands`.
        ///
        /// With `Q_l^m(z) = Y_l^m / (√2 · Re/Im (x + iy)^m)` (and `Q_l^0 = Y_l^0`):
        /// `Q_m^m = Q_{m-1}^{m-1} √((2m+1)/2m)`, `Q_{m+1}^m = √(2m+3) z Q_m^m`,
        /// `Q_l^m = a (z Q_{l-1}^m - b Q_{l-2}^m)` with
        /// `a = √((4l²-1)/(l²-m²))`, `b = √(((l-1)²-m²)/(4(l-1)²-1))`.
        /// Every factor is O(1), so nothing overflows or loses precision to cancellation.
        /// Bands advance in the outer loop so the orders' independent chains overlap
        /// (one chain at a time is latency-bound).
        fn $recurrence(d: $vec, bands: usize, first_band: usize, out: &mut [$float]) {
            if bands <= 16 {
                $recurrence_cap::<16>(d, bands, first_band, out)
            } else {
                $recurrence_cap::<MAX_BANDS>(d, bands, first_band, out)
            }
        }

        #[allow(clippy::excessive_precision)]
        #[inline(always)]
        fn $recurrence_cap<const CAP: usize>(
            d: $vec,
            bands: usize,
            first_band: usize,
            out: &mut [$float],
        ) {
            let (x, y, z) = (d.x, d.y, d.z);
            let sqrt2: $float = core::f64::consts::SQRT_2 as $float;
            // Re/Im (x + iy)^m and Q_m^m for every order.
            let mut cm = [0.0 as $float; CAP];
            let mut sm = [0.0 as $float; CAP];
            let mut qmm = [0.0 as $float; CAP];
            cm[0] = 1.0;
            qmm[0] = 0.282_094_791_773_878_14;
            for m in 1..bands {
                cm[m] = x * cm[m - 1] - y * sm[m - 1];
                sm[m] = x * sm[m - 1] + y * cm[m - 1];
                qmm[m] = qmm[m - 1] * recurrence_factors(m, m).0 as $float;
            }
            // Q_{l-1}^m and Q_{l-2}^m per order.
            let mut p1 = [0.0 as $float; CAP];
            let mut p2 = [0.0 as $float; CAP];
            for l in 0..bands {
                let center = l * (l + 1);
                for m in 0..=l {
                    let q = if m == l {
                        qmm[m]
                    } else if m + 1 == l {
                        recurrence_factors(l, m).0 as $float * z * qmm[m]
                    } else {
                        let (a, b) = recurrence_factors(l, m);
                        a as $float * (z * p1[m] - b as $float * p2[m])
                    };
                    p2[m] = p1[m];
                    p1[m] = q;
                    if l >= first_band {
                        if m == 0 {
                            out[center] = q;
                        } else {
                            out[center + m] = sqrt2 * q * cm[m];
                            out[center - m] = sqrt2 * q * sm[m];
                        }
                    }
                }
            }
        }
    };
}

impl_basis!(
    f32,
    Vec3,
    eval_basis,
    eval_basis_fixed,
    recurrence_f32,
    recurrence_cap_f32,
    closed_f32
);
impl_basis!(
    f64,
    DVec3,
    eval_basis_f64,
    eval_basis_fixed_f64,
    recurrence_f64,
    recurrence_cap_f64,
    closed_f64
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_order_is_l_l_plus_1_plus_m() {
        assert_eq!(index(0, 0), 0);
        assert_eq!(index(1, -1), 1);
        assert_eq!(index(1, 1), 3);
        assert_eq!(index(2, -2), 4);
        assert_eq!(index(4, 4), 24);
    }

    #[test]
    fn recurrence_matches_closed_form_on_low_bands() {
        // The two code paths are independent formulas for l <= 4.
        for &d in &[
            DVec3::new(0.3, -0.5, 0.81).normalize(),
            DVec3::new(-0.9, 0.1, -0.2).normalize(),
            DVec3::Z,
        ] {
            let mut closed = [0.0f64; 25];
            closed_f64(d, &mut closed);
            let mut rec = [0.0f64; 25];
            recurrence_f64(d, 5, 0, &mut rec);
            for i in 0..25 {
                assert!(
                    (closed[i] - rec[i]).abs() < 1e-14,
                    "i={i}: {} vs {}",
                    closed[i],
                    rec[i]
                );
            }
        }
    }

    #[test]
    fn const_sqrt_matches_runtime_sqrt() {
        for &x in &[0.5, 1.5, 2.0, 3.0, 7.0 / 6.0, 4095.0, 63.0 / 62.0, 1e-3] {
            let (c, r) = (const_sqrt(x), x.sqrt());
            assert!((c - r).abs() <= 2.0 * f64::EPSILON * r, "{x}: {c} vs {r}");
        }
    }

    #[test]
    fn rejects_non_square_lengths() {
        let mut out = [0.0f32; 10];
        assert!(!eval_basis(Vec3::X, &mut out));
        assert_eq!(bands_of_count(0), None);
        assert_eq!(bands_of_count(81), Some(9));
    }
}
