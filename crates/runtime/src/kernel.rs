//! The blend: a stencil's or a direct leaf's weights applied to the samples'
//! coefficients (f32, f16 or 8-bit), by the AVX2 kernels in `simd.rs` where the volume
//! chose them, or a portable loop computing the same.

use irv_sh::ShRgb;
use irv_sh::glam::Vec3;

use crate::query::CornerTerms;
#[cfg(all(feature = "std", target_arch = "x86_64"))]
use crate::simd;
use crate::stencil::CornerWeights;
use crate::volume::Volume;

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
    /// into `out[j]`, with the `terms` given, the checks done once. The corner kernel
    /// where the CPU has it (inlined: the callers are the `*_fused` entry points or run
    /// the portable kernel), the general one otherwise.
    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    pub(crate) fn corners_into<const N: usize, W: CornerWeights>(
        &self,
        corners: &[u32; 8],
        weights: &W,
        terms: CornerTerms,
        out: &mut [ShRgb<N>],
    ) {
        let gradients = terms != CornerTerms::Values;
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        if self.fused && simd::supports(N) {
            let paired = terms == CornerTerms::Taylor;
            let gradients = gradients.then_some(self);
            let nb = self.coefficient_count;
            // SAFETY: `fused` is set only where the CPU has the features (`fused_available`), and
            // optimised builds inline this only into functions compiled with them.
            let done = unsafe {
                match (self.coefficients_f32, self.coefficients_f16) {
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
            };
            if done {
                return;
            }
        }
        for j in weights.points() {
            let Some(out) = out.get_mut(j) else { break };
            let (mut w, mut gw) = ([0.0; 8], [Vec3::ZERO; 8]);
            for c in 0..8 {
                w[c] = weights.weight(j, c);
                gw[c] = weights.step(j, c);
            }
            self.accumulate_into::<N, true>(corners, &w, gradients.then_some(&gw[..]), out)
        }
    }

    /// The kernel every query ends in: `Σ w·value + Σ g·∇value` over the samples, into
    /// `out` (every coefficient written). `INLINE`: the caller is compiled for the fused
    /// features (one of the `*_fused` entry points), so the intrinsics kernel is inlined
    /// into it; otherwise it is called out of line.
    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    pub(crate) fn accumulate_into<const N: usize, const INLINE: bool>(
        &self,
        samples: &[u32],
        weights: &[f32],
        gradient_weights: Option<&[Vec3]>,
        out: &mut ShRgb<N>,
    ) {
        let nb = self.coefficient_count;
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        if self.fused && simd::supports(N) && nb >= N {
            let gradients = gradient_weights.map(|g| (self, g));
            let acc = simd::coefficients_mut(out);
            // SAFETY: `fused` is set only where the CPU has the features (`fused_available`).
            unsafe {
                if let Some(all) = self.coefficients_f32 {
                    return if INLINE {
                        simd::blend::<N, _>(all, nb, samples, weights, gradients, acc)
                    } else {
                        simd::blend_fused::<N, _>(all, nb, samples, weights, gradients, acc)
                    };
                } else if let Some(all) = self.coefficients_f16 {
                    let all = simd::HalfLanes(all);
                    return if INLINE {
                        simd::blend::<N, _>(all, nb, samples, weights, gradients, acc)
                    } else {
                        simd::blend_fused::<N, _>(all, nb, samples, weights, gradients, acc)
                    };
                }
            }
        }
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
