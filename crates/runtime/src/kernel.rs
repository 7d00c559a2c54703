//! The blend: a stencil's or a direct leaf's weights applied to the samples'
//! coefficients (f32, f16 or 8-bit), and the [`Kernel`] that runs it: the AVX2 kernels
//! in `simd.rs` ([`Avx2`], where the volume detected the features) or portable loops
//! computing the same ([`Portable`]).
//!
//! Each public query chooses its kernel once, at its entry point, and passes it down as
//! a type parameter: the layers below have no branch on the CPU of their own, and the
//! `Avx2` entry points are compiled with its features so that its kernels inline.

use irv_sh::ShRgb;
use irv_sh::glam::Vec3;

use crate::locate::{Block, LeafCell, lanes_at};
#[cfg(all(feature = "std", target_arch = "x86_64"))]
use crate::simd;
use crate::stencil::{self, CornerWeights, Lanes};
use crate::volume::Volume;

/// What the direct path's blend adds to its corners' values.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(crate) enum CornerTerms {
    /// Nothing (trilinear).
    Values,
    /// Their gradients, each with its own weight (tricubic).
    Gradients,
    /// Their gradients with Taylor's weights, which along each axis are equal and
    /// opposite for the two corners of a pair on a direct leaf (`simd::paired_points`).
    Taylor,
}

/// The instructions a query's blend and lane arithmetic run on. Every method computes
/// what [`Portable`]'s does (the AVX2 blend rounds each multiply-add once, so its sums
/// differ in the last bits; the lane arithmetic is bit for bit the same).
pub(crate) trait Kernel: Copy {
    /// `Σ w·value + Σ g·∇value` over `samples` into `out`, or `false` where this kernel
    /// does not take the file's encoding or `N` (the portable loop runs then). `INLINE`:
    /// the caller is compiled with this kernel's features, so its code is inlined into
    /// it; otherwise it is called out of line.
    fn blend<const N: usize, const INLINE: bool>(
        self,
        volume: &Volume<'_>,
        samples: &[u32],
        weights: &[f32],
        gradient_weights: Option<&[Vec3]>,
        out: &mut ShRgb<N>,
    ) -> bool;

    /// A direct leaf's eight `corners` blended with `weights`' points into `out`, or
    /// `false` where this kernel does not take the case.
    fn blend_corners<const N: usize, W: CornerWeights>(
        self,
        volume: &Volume<'_>,
        corners: &[u32; 8],
        weights: &W,
        terms: CornerTerms,
        out: &mut [ShRgb<N>],
    ) -> bool;

    /// [`stencil::trilinear_lanes`].
    fn trilinear_lanes(self, t: &Lanes<3>) -> Lanes<8>;

    /// [`stencil::taylor_lanes`] for `block`'s points clamped to the bounds.
    fn taylor_lanes(
        self,
        volume: &Volume<'_>,
        w: &Lanes<8>,
        block: Block<'_>,
        corners: &[Vec3; 8],
    ) -> [Lanes<3>; 8];

    /// [`Volume::within_lanes`] for `block`'s points.
    fn block_within(self, volume: &Volume<'_>, c: &LeafCell, block: Block<'_>) -> Option<Lanes<3>>;
}

/// Plain Rust on any target; the compiler vectorises what it can.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Portable;

impl Kernel for Portable {
    #[inline(always)]
    fn blend<const N: usize, const INLINE: bool>(
        self,
        _: &Volume<'_>,
        _: &[u32],
        _: &[f32],
        _: Option<&[Vec3]>,
        _: &mut ShRgb<N>,
    ) -> bool {
        false
    }

    #[inline(always)]
    fn blend_corners<const N: usize, W: CornerWeights>(
        self,
        _: &Volume<'_>,
        _: &[u32; 8],
        _: &W,
        _: CornerTerms,
        _: &mut [ShRgb<N>],
    ) -> bool {
        false
    }

    #[inline(always)]
    fn trilinear_lanes(self, t: &Lanes<3>) -> Lanes<8> {
        stencil::trilinear_lanes(t)
    }

    #[inline(always)]
    fn taylor_lanes(
        self,
        volume: &Volume<'_>,
        w: &Lanes<8>,
        block: Block<'_>,
        corners: &[Vec3; 8],
    ) -> [Lanes<3>; 8] {
        stencil::taylor_lanes(w, &volume.clamp_lanes(lanes_at(block)), corners)
    }

    #[inline(always)]
    fn block_within(self, volume: &Volume<'_>, c: &LeafCell, block: Block<'_>) -> Option<Lanes<3>> {
        volume.within_lanes(c, lanes_at(block))
    }
}

/// AVX2, FMA, F16C and POPCNT intrinsics (`simd.rs`). Only [`Volume::avx2`] makes one,
/// where the volume detected the features: holding one is what makes the intrinsics
/// sound to call.
#[cfg(all(feature = "std", target_arch = "x86_64"))]
#[derive(Clone, Copy, Debug)]
pub(crate) struct Avx2 {
    _detected: (),
}

#[cfg(all(feature = "std", target_arch = "x86_64"))]
impl Kernel for Avx2 {
    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    fn blend<const N: usize, const INLINE: bool>(
        self,
        volume: &Volume<'_>,
        samples: &[u32],
        weights: &[f32],
        gradient_weights: Option<&[Vec3]>,
        out: &mut ShRgb<N>,
    ) -> bool {
        let nb = volume.coefficient_count;
        if !simd::supports(N) || nb < N {
            return false;
        }
        let gradients = gradient_weights.map(|g| (volume, g));
        let acc = simd::coefficients_mut(out);
        // SAFETY: an `Avx2` exists only where the CPU has the features.
        unsafe {
            if let Some(all) = volume.coefficients_f32 {
                if INLINE {
                    simd::blend::<N, _>(all, nb, samples, weights, gradients, acc)
                } else {
                    simd::blend_fused::<N, _>(all, nb, samples, weights, gradients, acc)
                }
                return true;
            }
            if let Some(all) = volume.coefficients_f16 {
                let all = simd::HalfLanes(all);
                if INLINE {
                    simd::blend::<N, _>(all, nb, samples, weights, gradients, acc)
                } else {
                    simd::blend_fused::<N, _>(all, nb, samples, weights, gradients, acc)
                }
                return true;
            }
        }
        false
    }

    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    fn blend_corners<const N: usize, W: CornerWeights>(
        self,
        volume: &Volume<'_>,
        corners: &[u32; 8],
        weights: &W,
        terms: CornerTerms,
        out: &mut [ShRgb<N>],
    ) -> bool {
        if !simd::supports(N) {
            return false;
        }
        let paired = terms == CornerTerms::Taylor;
        let gradients = (terms != CornerTerms::Values).then_some(volume);
        let nb = volume.coefficient_count;
        // SAFETY: an `Avx2` exists only where the CPU has the features; optimised
        // builds inline this only into functions compiled with them.
        unsafe {
            match (volume.coefficients_f32, volume.coefficients_f16) {
                (Some(all), _) => simd::blend_corners::<N, _, W>(
                    all, nb, corners, weights, gradients, paired, out,
                ),
                (None, Some(all)) => simd::blend_corners::<N, _, W>(
                    simd::HalfLanes(all),
                    nb,
                    corners,
                    weights,
                    gradients,
                    paired,
                    out,
                ),
                _ => false,
            }
        }
    }

    #[inline(always)]
    fn trilinear_lanes(self, t: &Lanes<3>) -> Lanes<8> {
        // SAFETY: an `Avx2` exists only where the CPU has the features.
        unsafe { simd::block_trilinear(t) }
    }

    #[inline(always)]
    fn taylor_lanes(
        self,
        volume: &Volume<'_>,
        w: &Lanes<8>,
        block: Block<'_>,
        corners: &[Vec3; 8],
    ) -> [Lanes<3>; 8] {
        let (x, y, z, start) = block;
        // SAFETY: an `Avx2` exists only where the CPU has the features.
        unsafe {
            match simd::block_points(x, y, z, start, volume.min, volume.max) {
                Some(p) => simd::block_taylor(w, &p, corners),
                // A short last block: the same values lane by lane.
                None => Portable.taylor_lanes(volume, w, block, corners),
            }
        }
    }

    #[inline(always)]
    fn block_within(self, volume: &Volume<'_>, c: &LeafCell, block: Block<'_>) -> Option<Lanes<3>> {
        let (x, y, z, start) = block;
        // SAFETY: an `Avx2` exists only where the CPU has the features.
        unsafe {
            let p = simd::block_points(x, y, z, start, volume.min, volume.max)?;
            simd::block_within(&p, volume.min, volume.inv_root_cell, c.scale, c.cell)
        }
    }
}

impl Volume<'_> {
    /// The AVX2 kernel, where this volume runs it ([`uses_fused_kernel`]).
    ///
    /// [`uses_fused_kernel`]: Volume::uses_fused_kernel
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    #[inline(always)]
    pub(crate) fn avx2(&self) -> Option<Avx2> {
        // `fused` is set only where the CPU reports the features (`fused_available`).
        self.fused.then_some(Avx2 { _detected: () })
    }
}

/// Coefficients the dense kernel reads: f32 in place, or f16 converted on load. Callers
/// check `at + 8 <= len()` (`at < len()` for `one`).
pub(crate) trait DenseCoefficients: Copy {
    fn len(&self) -> usize;
    fn chunk(&self, at: usize) -> [f32; 8];
    fn one(&self, at: usize) -> f32;
}

impl DenseCoefficients for &[f32] {
    #[inline(always)]
    fn len(&self) -> usize {
        <[f32]>::len(self)
    }
    #[inline(always)]
    fn chunk(&self, at: usize) -> [f32; 8] {
        self[at..at + 8].try_into().unwrap_or([0.0; 8])
    }
    #[inline(always)]
    fn one(&self, at: usize) -> f32 {
        self[at]
    }
}

/// f16 coefficients, converted as they are loaded.
#[derive(Clone, Copy)]
pub(crate) struct Halves<'a>(&'a [u16]);

impl DenseCoefficients for Halves<'_> {
    #[inline(always)]
    fn len(&self) -> usize {
        self.0.len()
    }
    #[inline(always)]
    fn chunk(&self, at: usize) -> [f32; 8] {
        let h: [u16; 8] = self.0[at..at + 8].try_into().unwrap_or([0; 8]);
        // A plain loop, not `array::map`, which is left as a call and does not vectorise.
        let mut out = [0.0f32; 8];
        for l in 0..8 {
            out[l] = irv_sh::half::f16_to_f32(h[l]);
        }
        out
    }
    #[inline(always)]
    fn one(&self, at: usize) -> f32 {
        irv_sh::half::f16_to_f32(self.0[at])
    }
}

impl<'a> Volume<'a> {
    /// The direct path's blend of a leaf's eight valid corners: `weights`' point `j`
    /// into `out[j]`, with the `terms` given, the checks done once. `kernel`'s corner
    /// blend where it takes the case, the general one otherwise.
    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    pub(crate) fn corners_into<K: Kernel, const N: usize, W: CornerWeights>(
        &self,
        kernel: K,
        corners: &[u32; 8],
        weights: &W,
        terms: CornerTerms,
        out: &mut [ShRgb<N>],
    ) {
        if kernel.blend_corners(self, corners, weights, terms, out) {
            return;
        }
        let gradients = terms != CornerTerms::Values;
        for j in weights.points() {
            let Some(out) = out.get_mut(j) else { break };
            let (mut w, mut gw) = ([0.0; 8], [Vec3::ZERO; 8]);
            for c in 0..8 {
                w[c] = weights.weight(j, c);
                gw[c] = weights.step(j, c);
            }
            self.accumulate_into::<K, N, true>(
                kernel,
                corners,
                &w,
                gradients.then_some(&gw[..]),
                out,
            )
        }
    }

    /// The blend every query ends in: `Σ w·value + Σ g·∇value` over the samples, into
    /// `out` (every coefficient written), by `kernel` where it takes the case. `INLINE`:
    /// as in [`Kernel::blend`].
    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    pub(crate) fn accumulate_into<K: Kernel, const N: usize, const INLINE: bool>(
        &self,
        kernel: K,
        samples: &[u32],
        weights: &[f32],
        gradient_weights: Option<&[Vec3]>,
        out: &mut ShRgb<N>,
    ) {
        if kernel.blend::<N, INLINE>(self, samples, weights, gradient_weights, out) {
            return;
        }
        let nb = self.coefficient_count;
        let acc = match (self.coefficients_f32, self.coefficients_f16) {
            (Some(all), _) if nb >= N => {
                self.accumulate_f32::<N, _>(all, samples, weights, gradient_weights, nb)
            }
            (None, Some(all)) if nb >= N => {
                self.accumulate_f32::<N, _>(Halves(all), samples, weights, gradient_weights, nb)
            }
            _ => self.accumulate_any::<N>(samples, weights, gradient_weights, nb),
        };
        for (o, a) in out.coeffs.iter_mut().zip(&acc) {
            *o = Vec3::from_array(*a);
        }
    }

    /// f32 (or f16) files with at least `N` coefficients: the `3N` floats as 8-float
    /// chunks (two SSE / NEON registers or one AVX register) with constant trip counts, so
    /// the accumulators stay in registers whatever the inliner decides.
    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    pub(crate) fn accumulate_f32<const N: usize, C: DenseCoefficients>(
        &self,
        all: C,
        samples: &[u32],
        weights: &[f32],
        gradient_weights: Option<&[Vec3]>,
        nb: usize,
    ) -> [[f32; 3]; N] {
        // Chunks of 8 floats with constant trip counts: two SSE or one AVX register each.
        let mut acc = [[0.0f32; 8]; N];
        let full = 3 * N / 8;
        let tail = 3 * N - 8 * full;
        for (j, (&s, &w)) in samples.iter().zip(weights).enumerate() {
            let s = s as usize;
            // Sample indices were validated against the sample count.
            let at = s * 3 * nb;
            if w != 0.0 && at + 3 * N <= all.len() {
                for k in 0..full {
                    let c = all.chunk(at + 8 * k);
                    for l in 0..8 {
                        acc[k][l] += w * c[l];
                    }
                }
                for r in 0..tail {
                    acc[full][r] += w * all.one(at + 8 * full + r);
                }
            }
            if let Some(gw) = gradient_weights
                && let Some(g) = self.gradient(s)
            {
                // One block per axis, laid out like the coefficients.
                let d = gw[j];
                let (gx, gy, gz) = (
                    &g[..3 * N],
                    &g[3 * nb..3 * nb + 3 * N],
                    &g[6 * nb..6 * nb + 3 * N],
                );
                for k in 0..full {
                    let x: &[f32; 8] = gx[8 * k..8 * k + 8].try_into().unwrap_or(&[0.0; 8]);
                    let y: &[f32; 8] = gy[8 * k..8 * k + 8].try_into().unwrap_or(&[0.0; 8]);
                    let z: &[f32; 8] = gz[8 * k..8 * k + 8].try_into().unwrap_or(&[0.0; 8]);
                    for l in 0..8 {
                        acc[k][l] += d.x * x[l] + d.y * y[l] + d.z * z[l];
                    }
                }
                for r in 0..tail {
                    let k = 8 * full + r;
                    acc[full][r] += d.x * gx[k] + d.y * gy[k] + d.z * gz[k];
                }
            }
        }
        let mut out = [[0.0f32; 3]; N];
        let flat = out.as_flattened_mut();
        for k in 0..full {
            flat[8 * k..8 * k + 8].copy_from_slice(&acc[k]);
        }
        for r in 0..tail {
            flat[8 * full + r] = acc[full][r];
        }
        out
    }

    /// Any encoding and band count: each sample's lowest `min(N, bands²)` coefficients
    /// decoded at once into a stack buffer (one pass over its bytes, which 8-bit
    /// coefficients need anyway: they are scaled by the sample's L0), then accumulated.
    pub(crate) fn accumulate_any<const N: usize>(
        &self,
        samples: &[u32],
        weights: &[f32],
        gradient_weights: Option<&[Vec3]>,
        nb: usize,
    ) -> [[f32; 3]; N] {
        let count = nb.min(N);
        let mut acc = [[0.0f32; 3]; N];
        let mut decoded = [[0.0f32; 3]; N];
        for (j, (&s, &w)) in samples.iter().zip(weights).enumerate() {
            let s = s as usize;
            if w != 0.0
                && self
                    .file
                    .sample_coefficients(s, &mut decoded.as_flattened_mut()[..3 * count])
            {
                for (a, c) in acc.iter_mut().zip(&decoded).take(count) {
                    for k in 0..3 {
                        a[k] += w * c[k];
                    }
                }
            }
            if let Some(gw) = gradient_weights
                && let Some(g) = self.gradient(s)
            {
                let d = gw[j];
                for (i, a) in acc.iter_mut().enumerate().take(count) {
                    for c in 0..3 {
                        let k = 3 * i + c;
                        a[c] += d.x * g[k] + d.y * g[3 * nb + k] + d.z * g[6 * nb + k];
                    }
                }
            }
        }
        acc
    }
}
