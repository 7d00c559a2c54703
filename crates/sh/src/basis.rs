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

macro_rules! impl_basis {
    ($float:ty, $vec:ty, $eval:ident, $eval_fixed:ident, $recurrence:ident, $closed:ident) => {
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

        /// Evaluates `N` basis functions (`N` a square number of at most 25 for the
        /// closed-form path, any square otherwise) into an array.
        #[inline]
        pub fn $eval_fixed<const N: usize>(dir: $vec) -> [$float; N] {
            let mut out = [0.0; N];
            let ok = $eval(dir, &mut out);
            debug_assert!(ok, "N must be a perfect square");
            out
        }

        /// Closed-form polynomials for `l <= 4`; `out.len()` is 1, 4, 9, 16 or 25.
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
        fn $recurrence(d: $vec, bands: usize, first_band: usize, out: &mut [$float]) {
            let (x, y, z) = (d.x, d.y, d.z);
            let sqrt2: $float = core::f64::consts::SQRT_2 as $float;
            // (x + iy)^m, built incrementally.
            let (mut cm, mut sm): ($float, $float) = (1.0, 0.0);
            let mut qmm: $float = 0.282_094_791_773_878_14;
            for m in 0..bands {
                if m > 0 {
                    let mf = m as $float;
                    qmm *= libm_sqrt((2.0 * mf + 1.0) / (2.0 * mf));
                    let c = x * cm - y * sm;
                    sm = x * sm + y * cm;
                    cm = c;
                }
                let mf = m as $float;
                let mut q_prev2: $float = 0.0;
                let mut q_prev: $float = qmm;
                for l in m..bands {
                    let q = if l == m {
                        qmm
                    } else if l == m + 1 {
                        libm_sqrt(2.0 * mf + 3.0) * z * qmm
                    } else {
                        let lf = l as $float;
                        let a = libm_sqrt((4.0 * lf * lf - 1.0) / (lf * lf - mf * mf));
                        let lm1 = lf - 1.0;
                        let b = libm_sqrt((lm1 * lm1 - mf * mf) / (4.0 * lm1 * lm1 - 1.0));
                        a * (z * q_prev - b * q_prev2)
                    };
                    if l > m {
                        q_prev2 = q_prev;
                        q_prev = q;
                    }
                    if l >= first_band {
                        let center = l * (l + 1);
                        if m == 0 {
                            out[center] = q;
                        } else {
                            out[center + m] = sqrt2 * q * cm;
                            out[center - m] = sqrt2 * q * sm;
                        }
                    }
                }
            }
        }
    };
}

#[inline(always)]
fn libm_sqrt<F: SqrtFloat>(x: F) -> F {
    x.sqrt_()
}

trait SqrtFloat {
    fn sqrt_(self) -> Self;
}
impl SqrtFloat for f32 {
    #[inline(always)]
    fn sqrt_(self) -> f32 {
        crate::math::sqrtf(self)
    }
}
impl SqrtFloat for f64 {
    #[inline(always)]
    fn sqrt_(self) -> f64 {
        crate::math::sqrt(self)
    }
}

impl_basis!(
    f32,
    Vec3,
    eval_basis,
    eval_basis_fixed,
    recurrence_f32,
    closed_f32
);
impl_basis!(
    f64,
    DVec3,
    eval_basis_f64,
    eval_basis_fixed_f64,
    recurrence_f64,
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
    fn rejects_non_square_lengths() {
        let mut out = [0.0f32; 10];
        assert!(!eval_basis(Vec3::X, &mut out));
        assert_eq!(bands_of_count(0), None);
        assert_eq!(bands_of_count(81), Some(9));
    }
}
