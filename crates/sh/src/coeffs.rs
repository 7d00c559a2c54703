//! RGB coefficient vectors.
//!
//! [`ShRgb<N>`] is a fixed-size expansion of `N = bands²` RGB coefficients in f32 (the
//! storage and runtime type, `Copy`, no allocation); [`ShRgbL1`]..[`ShRgbL8`] name the
//! common sizes. [`DShRgb<N>`] is its f64 twin for accumulating many samples (projection,
//! Monte Carlo) without the drift of f32 sums. [`ShRgbVec`] (with `alloc`) holds any band
//! count chosen at run time. Colour channels are the `x, y, z` lanes of a [`Vec3`] (r, g, b).

use core::ops::{Add, AddAssign, Index, IndexMut, Mul, MulAssign, Neg, Sub, SubAssign};

use glam::{DVec3, Vec3};

use crate::basis::{self, bands_of_count};
use crate::convention::Convention;
use crate::convolve;

/// `N` RGB coefficients of a real SH expansion in irv's convention (see the crate docs).
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct ShRgb<const N: usize> {
    /// Coefficient `i = l(l+1) + m`; lanes are r, g, b.
    pub coeffs: [Vec3; N],
}

/// 1 band (`l = 0`, 1 coefficient): a constant.
pub type ShRgbL0 = ShRgb<1>;
/// Bands `l <= 1`: 4 coefficients.
pub type ShRgbL1 = ShRgb<4>;
/// Bands `l <= 2`: 9 coefficients (what Ramamoorthi–Hanrahan and most engines use).
pub type ShRgbL2 = ShRgb<9>;
/// Bands `l <= 3`: 16 coefficients.
pub type ShRgbL3 = ShRgb<16>;
/// Bands `l <= 4`: 25 coefficients.
pub type ShRgbL4 = ShRgb<25>;
/// Bands `l <= 5`: 36 coefficients (the talk's "6th order").
pub type ShRgbL5 = ShRgb<36>;
/// Bands `l <= 6`: 49 coefficients.
pub type ShRgbL6 = ShRgb<49>;
/// Bands `l <= 7`: 64 coefficients.
pub type ShRgbL7 = ShRgb<64>;
/// Bands `l <= 8`: 81 coefficients.
pub type ShRgbL8 = ShRgb<81>;

const fn bands_const(n: usize) -> usize {
    match bands_of_count(n) {
        Some(b) => b,
        None => panic!("the coefficient count of an SH type must be a perfect square"),
    }
}

impl<const N: usize> Default for ShRgb<N> {
    fn default() -> Self {
        Self::ZERO
    }
}

impl<const N: usize> ShRgb<N> {
    /// Number of bands (`N = BANDS²`); a compile error when `N` is not a square.
    pub const BANDS: usize = bands_const(N);
    /// All coefficients zero.
    pub const ZERO: Self = Self {
        coeffs: [Vec3::ZERO; N],
    };

    /// Wraps coefficients in irv's convention.
    #[inline]
    pub const fn new(coeffs: [Vec3; N]) -> Self {
        Self { coeffs }
    }

    /// Builds from coefficients given in another convention (see [`Convention`]).
    pub fn from_convention(mut coeffs: [Vec3; N], convention: Convention) -> Self {
        convention.to_irv(&mut coeffs);
        Self { coeffs }
    }

    /// Coefficients in another convention.
    pub fn to_convention(&self, convention: Convention) -> [Vec3; N] {
        let mut c = self.coeffs;
        convention.from_irv(&mut c);
        c
    }

    /// A constant function with value `radiance` in every direction.
    pub fn constant(radiance: Vec3) -> Self {
        let mut s = Self::ZERO;
        s.coeffs[0] = radiance * 3.544_907_7; // 2√π, as Y_0 = 1/(2√π)
        s
    }

    /// Coefficients as a slice.
    #[inline]
    pub fn as_slice(&self) -> &[Vec3] {
        &self.coeffs
    }

    /// The `2l + 1` coefficients of band `l`.
    #[inline]
    pub fn band(&self, l: usize) -> &[Vec3] {
        &self.coeffs[l * l..(l + 1) * (l + 1)]
    }

    /// Value of the expansion in direction `dir` (unit length), per channel.
    #[inline]
    pub fn eval(&self, dir: Vec3) -> Vec3 {
        let y: [f32; N] = basis::eval_basis_fixed(dir);
        self.dot_basis(&y)
    }

    /// `Σ_i coeffs[i] · basis[i]`, per channel.
    #[inline]
    pub fn dot_basis(&self, basis: &[f32; N]) -> Vec3 {
        let mut acc = Vec3::ZERO;
        for i in 0..N {
            acc += self.coeffs[i] * basis[i];
        }
        acc
    }

    /// Per-channel inner product `∫ f g dω` of two expansions.
    #[inline]
    pub fn dot(&self, other: &Self) -> Vec3 {
        let mut acc = Vec3::ZERO;
        for i in 0..N {
            acc += self.coeffs[i] * other.coeffs[i];
        }
        acc
    }

    /// `self + (other - self) · t`, coefficient-wise (one "lerp of the coefficients").
    #[inline]
    pub fn lerp(&self, other: &Self, t: f32) -> Self {
        let mut out = *self;
        for i in 0..N {
            out.coeffs[i] = self.coeffs[i] + (other.coeffs[i] - self.coeffs[i]) * t;
        }
        out
    }

    /// `self + other · w`: the weighted accumulation interpolation is made of.
    #[inline]
    pub fn add_scaled(&mut self, other: &Self, w: f32) {
        for i in 0..N {
            self.coeffs[i] += other.coeffs[i] * w;
        }
    }

    /// Scales band `l` by `factors[l]` (bands past `factors.len()` are zeroed): the
    /// operation convolution with a zonal kernel and windowing are made of.
    #[inline]
    pub fn scale_bands(&self, factors: &[f32]) -> Self {
        let mut out = *self;
        scale_bands_slice(&mut out.coeffs, factors);
        out
    }

    /// Convolution with the clamped cosine `max(0, n·ω)`: radiance → irradiance
    /// coefficients, `E_lm = Â_l L_lm`.
    pub fn convolve_clamped_cosine(&self) -> Self {
        let mut out = *self;
        convolve::convolve_clamped_cosine(&mut out.coeffs);
        out
    }

    /// Irradiance `E(n) = ∫ L(ω) max(0, n·ω) dω` at a surface with unit normal `n`,
    /// with `self` holding radiance.
    #[inline]
    pub fn irradiance(&self, n: Vec3) -> Vec3 {
        let y: [f32; N] = basis::eval_basis_fixed(n);
        let mut acc = Vec3::ZERO;
        if N <= convolve::ZONAL_BY_INDEX.len() {
            for i in 0..N {
                acc += self.coeffs[i] * (y[i] * convolve::ZONAL_BY_INDEX[i]);
            }
        } else {
            for l in 0..Self::BANDS {
                let a = convolve::clamped_cosine_zonal_f32(l);
                for i in l * l..(l + 1) * (l + 1) {
                    acc += self.coeffs[i] * (y[i] * a);
                }
            }
        }
        acc
    }

    /// Truncates or zero-extends to `M` coefficients.
    pub fn resize<const M: usize>(&self) -> ShRgb<M> {
        let mut out = ShRgb::<M>::ZERO;
        let n = N.min(M);
        out.coeffs[..n].copy_from_slice(&self.coeffs[..n]);
        out
    }

    /// True when every coefficient is finite.
    pub fn is_finite(&self) -> bool {
        self.coeffs.iter().all(|c| c.is_finite())
    }

    /// Widens to f64.
    pub fn as_dshrgb(&self) -> DShRgb<N> {
        let mut out = DShRgb::ZERO;
        for i in 0..N {
            out.coeffs[i] = self.coeffs[i].as_dvec3();
        }
        out
    }
}

pub(crate) fn scale_bands_slice(coeffs: &mut [Vec3], factors: &[f32]) {
    let bands = bands_of_count(coeffs.len()).unwrap_or(0);
    for l in 0..bands {
        let f = factors.get(l).copied().unwrap_or(0.0);
        for c in &mut coeffs[l * l..(l + 1) * (l + 1)] {
            *c *= f;
        }
    }
}

impl<const N: usize> Index<usize> for ShRgb<N> {
    type Output = Vec3;
    #[inline]
    fn index(&self, i: usize) -> &Vec3 {
        &self.coeffs[i]
    }
}

impl<const N: usize> IndexMut<usize> for ShRgb<N> {
    #[inline]
    fn index_mut(&mut self, i: usize) -> &mut Vec3 {
        &mut self.coeffs[i]
    }
}

macro_rules! impl_ops {
    ($ty:ident, $scalar:ty) => {
        impl<const N: usize> Add for $ty<N> {
            type Output = Self;
            #[inline]
            fn add(mut self, rhs: Self) -> Self {
                self += rhs;
                self
            }
        }
        impl<const N: usize> AddAssign for $ty<N> {
            #[inline]
            fn add_assign(&mut self, rhs: Self) {
                for i in 0..N {
                    self.coeffs[i] += rhs.coeffs[i];
                }
            }
        }
        impl<const N: usize> Sub for $ty<N> {
            type Output = Self;
            #[inline]
            fn sub(mut self, rhs: Self) -> Self {
                self -= rhs;
                self
            }
        }
        impl<const N: usize> SubAssign for $ty<N> {
            #[inline]
            fn sub_assign(&mut self, rhs: Self) {
                for i in 0..N {
                    self.coeffs[i] -= rhs.coeffs[i];
                }
            }
        }
        impl<const N: usize> Mul<$scalar> for $ty<N> {
            type Output = Self;
            #[inline]
            fn mul(mut self, rhs: $scalar) -> Self {
                self *= rhs;
                self
            }
        }
        impl<const N: usize> MulAssign<$scalar> for $ty<N> {
            #[inline]
            fn mul_assign(&mut self, rhs: $scalar) {
                for c in &mut self.coeffs {
                    *c *= rhs;
                }
            }
        }
        impl<const N: usize> Neg for $ty<N> {
            type Output = Self;
            #[inline]
            fn neg(self) -> Self {
                self * -1.0
            }
        }
    };
}

impl_ops!(ShRgb, f32);
impl_ops!(DShRgb, f64);

/// f64 twin of [`ShRgb`] for accumulation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DShRgb<const N: usize> {
    /// Coefficient `i = l(l+1) + m`; lanes are r, g, b.
    pub coeffs: [DVec3; N],
}

impl<const N: usize> Default for DShRgb<N> {
    fn default() -> Self {
        Self::ZERO
    }
}

impl<const N: usize> DShRgb<N> {
    /// Number of bands.
    pub const BANDS: usize = bands_const(N);
    /// All coefficients zero.
    pub const ZERO: Self = Self {
        coeffs: [DVec3::ZERO; N],
    };

    /// Adds one weighted sample `value · w` arriving from unit direction `dir`
    /// (a quadrature or Monte Carlo term of `∫ f Y_i dω`).
    #[inline]
    pub fn add_sample(&mut self, dir: DVec3, value: DVec3, w: f64) {
        let y: [f64; N] = basis::eval_basis_fixed_f64(dir);
        let v = value * w;
        for i in 0..N {
            self.coeffs[i] += v * y[i];
        }
    }

    /// Value in direction `dir`.
    pub fn eval(&self, dir: DVec3) -> DVec3 {
        let y: [f64; N] = basis::eval_basis_fixed_f64(dir);
        let mut acc = DVec3::ZERO;
        for i in 0..N {
            acc += self.coeffs[i] * y[i];
        }
        acc
    }

    /// Rounds to f32.
    pub fn as_shrgb(&self) -> ShRgb<N> {
        let mut out = ShRgb::ZERO;
        for i in 0..N {
            out.coeffs[i] = self.coeffs[i].as_vec3();
        }
        out
    }
}

#[cfg(feature = "alloc")]
pub use dynamic::ShRgbVec;

#[cfg(feature = "alloc")]
mod dynamic {
    use alloc::vec;
    use alloc::vec::Vec;

    use glam::Vec3;

    use super::scale_bands_slice;
    use crate::basis::{self, MAX_BANDS, coefficient_count};
    use crate::convention::Convention;
    use crate::{ShError, convolve};

    /// An RGB expansion whose band count is chosen at run time (`1..=MAX_BANDS`).
    #[derive(Clone, Debug, PartialEq)]
    pub struct ShRgbVec {
        bands: usize,
        coeffs: Vec<Vec3>,
    }

    impl ShRgbVec {
        /// All-zero coefficients for `bands` bands.
        pub fn zeros(bands: usize) -> Result<Self, ShError> {
            check_bands(bands)?;
            Ok(Self {
                bands,
                coeffs: vec![Vec3::ZERO; coefficient_count(bands)],
            })
        }

        /// Wraps coefficients (irv convention); their count must be a square.
        pub fn from_coeffs(coeffs: Vec<Vec3>) -> Result<Self, ShError> {
            let bands = basis::bands_of_count(coeffs.len()).ok_or(ShError::NotSquare {
                count: coeffs.len(),
            })?;
            Ok(Self { bands, coeffs })
        }

        /// Number of bands.
        pub fn bands(&self) -> usize {
            self.bands
        }

        /// Coefficients in irv's convention.
        pub fn coeffs(&self) -> &[Vec3] {
            &self.coeffs
        }

        /// Mutable coefficients.
        pub fn coeffs_mut(&mut self) -> &mut [Vec3] {
            &mut self.coeffs
        }

        /// Consumes into the coefficient vector.
        pub fn into_coeffs(self) -> Vec<Vec3> {
            self.coeffs
        }

        /// Coefficients converted to another convention.
        pub fn to_convention(&self, convention: Convention) -> Vec<Vec3> {
            let mut c = self.coeffs.clone();
            convention.from_irv(&mut c);
            c
        }

        /// Value in direction `dir` (unit length).
        pub fn eval(&self, dir: Vec3) -> Vec3 {
            let mut y = vec![0.0f32; self.coeffs.len()];
            basis::eval_basis(dir, &mut y);
            self.coeffs
                .iter()
                .zip(&y)
                .fold(Vec3::ZERO, |acc, (c, y)| acc + *c * *y)
        }

        /// Convolution with the clamped cosine (radiance → irradiance coefficients).
        pub fn convolve_clamped_cosine(&self) -> Self {
            let mut out = self.clone();
            convolve::convolve_clamped_cosine(&mut out.coeffs);
            out
        }

        /// Irradiance at a surface with unit normal `n` (`self` holds radiance).
        pub fn irradiance(&self, n: Vec3) -> Vec3 {
            self.convolve_clamped_cosine().eval(n)
        }

        /// Scales band `l` by `factors[l]` (missing factors zero the band).
        pub fn scale_bands(&self, factors: &[f32]) -> Self {
            let mut out = self.clone();
            scale_bands_slice(&mut out.coeffs, factors);
            out
        }

        /// Truncates or zero-extends to `bands` bands.
        pub fn resized(&self, bands: usize) -> Result<Self, ShError> {
            let mut out = Self::zeros(bands)?;
            let n = out.coeffs.len().min(self.coeffs.len());
            out.coeffs[..n].copy_from_slice(&self.coeffs[..n]);
            Ok(out)
        }
    }

    pub(crate) fn check_bands(bands: usize) -> Result<(), ShError> {
        if bands == 0 || bands > MAX_BANDS {
            return Err(ShError::BandCount {
                bands,
                max: MAX_BANDS,
            });
        }
        Ok(())
    }
}

#[cfg(feature = "alloc")]
pub(crate) use dynamic::check_bands;
