//! The queries of one point: [`Volume::sample`], [`Volume::stencil`] and
//! [`Volume::apply`], [`Volume::sample_with_fallback`], [`Volume::irradiance`]; where a
//! leaf's query takes the direct path or the general stencil.

use core::slice;

use irv_format::layout::Node;
use irv_sh::ShRgb;
use irv_sh::glam::Vec3;

use crate::Mode;
use crate::locate::Leaf;
use crate::stencil::{self, MAX_STENCIL, PointWeights, Stencil, StencilOf};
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

/// Radiance used outside the volume's bounds, blended in over a distance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fallback<const N: usize> {
    /// The lighting far outside, e.g. the sky's SH.
    pub sh: ShRgb<N>,
    /// Distance outside the bounds (metres) over which the clamped boundary sample blends
    /// linearly into `sh`; at the boundary the volume's value is used unchanged.
    pub blend_distance: f32,
}

impl<'a> Volume<'a> {
    /// The samples `p` is interpolated from under `mode` and their weights: the leaf's
    /// corners and the links whose tents reach `p`. What [`sample`](Self::sample)
    /// applies; also useful for debug views.
    pub fn stencil(&self, p: Vec3, mode: Mode) -> Stencil {
        let leaf = self.locate(p);
        self.build::<MAX_STENCIL>(&leaf, p, mode)
    }

    pub(crate) fn build<const C: usize>(&self, leaf: &Leaf, p: Vec3, mode: Mode) -> StencilOf<C> {
        let node = &self.file.nodes()[leaf.node as usize];
        let p = p.clamp(self.min, self.max);
        StencilOf::<C>::build(&self.file, leaf.node, node, leaf.local, leaf.size, p, mode)
    }

    /// Radiance SH at `p` with `N` coefficients (bands beyond the file's are zero).
    /// Points outside the bounds use the boundary value.
    #[inline]
    pub fn sample<const N: usize>(&self, p: Vec3, mode: Mode) -> ShRgb<N> {
        // Queries write their result through a reference to the caller's value, so the
        // blend's registers are stored once, where the value lives: a returned local
        // would leave a copy whose loads straddle those stores and stall forwarding.
        let mut out = ShRgb::<N>::ZERO;
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        if self.fused {
            // SAFETY: `fused` is set only where the CPU has the features (`fused_available`).
            unsafe { self.sample_fused::<N>(p, mode, &mut out) };
            return out;
        }
        self.sample_impl::<N>(p, mode, &mut out);
        out
    }

    /// [`sample`](Self::sample) compiled for AVX2 + FMA + F16C + POPCNT: the descent, the
    /// weights and the blend in one function, the blend's registers never leaving it.
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    #[target_feature(enable = "avx2,fma,f16c,popcnt")]
    pub(crate) fn sample_fused<const N: usize>(&self, p: Vec3, mode: Mode, out: &mut ShRgb<N>) {
        self.sample_impl::<N>(p, mode, out)
    }

    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    pub(crate) fn sample_impl<const N: usize>(&self, p: Vec3, mode: Mode, out: &mut ShRgb<N>) {
        let leaf = self.locate(p);
        self.sample_in_into::<N>(&leaf, p, mode, out)
    }

    /// [`sample`](Self::sample) for a point already located in `leaf`, into `out`.
    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    pub(crate) fn sample_in_into<const N: usize>(
        &self,
        leaf: &Leaf,
        p: Vec3,
        mode: Mode,
        out: &mut ShRgb<N>,
    ) {
        let node = &self.file.nodes()[leaf.node as usize];
        self.sample_leaf_into(leaf, node, self.direct(leaf.node), p, mode, out)
    }

    /// [`sample_in_into`](Self::sample_in_into) with the leaf's node and its
    /// [`direct`](Self::direct) verdict at hand.
    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    pub(crate) fn sample_leaf_into<const N: usize>(
        &self,
        leaf: &Leaf,
        node: &Node,
        direct: bool,
        p: Vec3,
        mode: Mode,
        out: &mut ShRgb<N>,
    ) {
        // Most leaves have no links and eight valid, traced corners: blend them directly
        // (the same weights the stencil would give, without building one).
        if direct && matches!(mode, Mode::Trilinear | Mode::Taylor | Mode::Tricubic) {
            let mut w = stencil::trilinear_all(leaf.local);
            if mode == Mode::Trilinear {
                let weights = PointWeights {
                    w: &w,
                    d: &stencil::NO_STEPS,
                };
                return self.corners_into::<N, _>(
                    &node.corners,
                    &weights,
                    CornerTerms::Values,
                    slice::from_mut(out),
                );
            }
            let p = p.clamp(self.min, self.max);
            let corners = stencil::corner_positions(self.file.positions(), node);
            let mut gw = stencil::taylor_weights(&w, p, &corners);
            if mode == Mode::Tricubic {
                // Files where every sample has gradients need no lookup per corner.
                let with_gradient = match self.all_gradients {
                    Some(_) => 0xff,
                    None => stencil::gradient_mask(&self.file, node),
                };
                if let Some((dv, dg)) = stencil::hermite_correction(
                    leaf.local,
                    leaf.size,
                    node.junctions,
                    with_gradient,
                    &w,
                    &gw,
                ) {
                    for k in 0..8 {
                        w[k] += dv[k];
                        gw[k] += dg[k];
                    }
                }
            }
            let weights = PointWeights { w: &w, d: &gw };
            let terms = match mode {
                Mode::Taylor => CornerTerms::Taylor,
                _ => CornerTerms::Gradients,
            };
            return self.corners_into::<N, _>(&node.corners, &weights, terms, slice::from_mut(out));
        }
        self.sample_general_into(leaf, p, mode, out);
    }

    /// Leaves with links or invalid corners, and the nearest and inverse-distance modes:
    /// through a stencil. Kept out of line so its large stack frame does not burden the
    /// fast path above.
    #[inline(never)]
    pub(crate) fn sample_general_into<const N: usize>(
        &self,
        leaf: &Leaf,
        p: Vec3,
        mode: Mode,
        out: &mut ShRgb<N>,
    ) {
        let node = &self.file.nodes()[leaf.node as usize];
        if node.link_count == 0 {
            self.apply_into(&self.build::<8>(leaf, p, mode), out)
        } else {
            self.apply_into(&self.build::<MAX_STENCIL>(leaf, p, mode), out)
        }
    }

    /// Applies a stencil: `Σ w·value + Σ g·∇value` per coefficient.
    pub fn apply<const N: usize, const C: usize>(&self, st: &StencilOf<C>) -> ShRgb<N> {
        let mut out = ShRgb::<N>::ZERO;
        self.apply_into(st, &mut out);
        out
    }

    /// [`apply`](Self::apply) into `out`.
    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    pub(crate) fn apply_into<const N: usize, const C: usize>(
        &self,
        st: &StencilOf<C>,
        out: &mut ShRgb<N>,
    ) {
        let len = st.len.min(C);
        self.accumulate_into::<N, false>(
            &st.samples[..len],
            &st.weights[..len],
            st.uses_gradients.then_some(&st.gradient_weights[..len]),
            out,
        )
    }

    /// Like [`sample`](Self::sample), blending into `fallback` outside the bounds.
    pub fn sample_with_fallback<const N: usize>(
        &self,
        p: Vec3,
        mode: Mode,
        fallback: &Fallback<N>,
    ) -> ShRgb<N> {
        let inside = self.sample::<N>(p, mode);
        let outside = (p - p.clamp(self.min, self.max)).length();
        if outside <= 0.0 {
            return inside;
        }
        let t = if fallback.blend_distance > 0.0 {
            (outside / fallback.blend_distance).min(1.0)
        } else {
            1.0
        };
        inside.lerp(&fallback.sh, t)
    }

    /// Irradiance at `p` for a surface with unit normal `n`, from L2 (or fewer) bands.
    pub fn irradiance(&self, p: Vec3, n: Vec3, mode: Mode) -> Vec3 {
        self.sample::<9>(p, mode).irradiance(n)
    }
}
