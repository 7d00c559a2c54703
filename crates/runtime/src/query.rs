//! The queries of one point: [`Volume::sample`], [`Volume::stencil`] and
//! [`Volume::apply`], [`Volume::sample_with_fallback`], [`Volume::irradiance`]; where a
//! leaf's query takes its mode's direct path or the general stencil.

use irv_format::layout::Node;
use irv_sh::ShRgb;
use irv_sh::glam::Vec3;

use crate::Mode;
#[cfg(all(feature = "std", target_arch = "x86_64"))]
use crate::kernel::Avx2;
use crate::kernel::{Kernel, Portable};
use crate::locate::Leaf;
use crate::mode::At;
use crate::stencil::{Base, MAX_STENCIL, Stencil, StencilOf};
use crate::volume::Volume;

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

    /// The base stencil of `p` in `leaf`, finished by `mode`.
    pub(crate) fn build<const C: usize>(&self, leaf: &Leaf, p: Vec3, mode: Mode) -> StencilOf<C> {
        let node = &self.file.nodes()[leaf.node as usize];
        let (mut s, base, visible) = StencilOf::<C>::base(&self.file, leaf.node, node, leaf.local);
        if base != Base::Empty {
            let at = At {
                inputs: &self.file,
                node,
                local: leaf.local,
                size: leaf.size,
                p: p.clamp(self.min, self.max),
                all_valid: base == Base::AllValid,
                least_visible: visible,
            };
            mode.finish(&mut s, &at);
        }
        s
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
        if let Some(avx2) = self.avx2() {
            // SAFETY: an `Avx2` exists only where the CPU has the features enabled.
            unsafe { self.sample_fused::<N>(avx2, p.x, p.y, p.z, mode, &mut out) };
            return out;
        }
        self.sample_portable::<N>(p, mode, &mut out);
        out
    }

    /// [`sample`](Self::sample) with the portable kernel. Its own function, out of line
    /// where the AVX2 one may run, so that `sample` is small enough to inline into its
    /// callers and write straight into their value.
    #[cfg_attr(all(feature = "std", target_arch = "x86_64"), inline(never))]
    pub(crate) fn sample_portable<const N: usize>(&self, p: Vec3, mode: Mode, out: &mut ShRgb<N>) {
        self.sample_impl::<_, N>(Portable, p, mode, out)
    }

    /// [`sample`](Self::sample) compiled for AVX2 + FMA + F16C + POPCNT: the descent, the
    /// weights and the blend in one function, the blend's registers never leaving it.
    /// The point comes as three floats, in registers: a `Vec3` is passed by pointer, and
    /// loads that straddle the caller's stores of it stall store forwarding.
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    #[target_feature(enable = "avx2,fma,f16c,popcnt")]
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn sample_fused<const N: usize>(
        &self,
        avx2: Avx2,
        x: f32,
        y: f32,
        z: f32,
        mode: Mode,
        out: &mut ShRgb<N>,
    ) {
        self.sample_impl::<_, N>(avx2, Vec3::new(x, y, z), mode, out)
    }

    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    pub(crate) fn sample_impl<K: Kernel, const N: usize>(
        &self,
        kernel: K,
        p: Vec3,
        mode: Mode,
        out: &mut ShRgb<N>,
    ) {
        let leaf = self.locate(p);
        let node = &self.file.nodes()[leaf.node as usize];
        self.sample_leaf_into(kernel, &leaf, node, self.direct(leaf.node), p, mode, out)
    }

    /// `p`, located in `leaf` (whose node is `node`, and whose
    /// [`direct`](Self::direct) verdict is `direct`), into `out`.
    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn sample_leaf_into<K: Kernel, const N: usize>(
        &self,
        kernel: K,
        leaf: &Leaf,
        node: &Node,
        direct: bool,
        p: Vec3,
        mode: Mode,
        out: &mut ShRgb<N>,
    ) {
        // Most leaves have no links and eight valid, traced corners: the modes that can
        // blend them directly do (the same weights the stencil would give, without
        // building one).
        if direct && mode.direct(self, kernel, leaf, node, p, out) {
            return;
        }
        self.sample_general_into(kernel, leaf, p, mode, out);
    }

    /// Leaves with links or invalid corners, and the modes without a direct path:
    /// through a stencil. Kept out of line so its large stack frame does not burden the
    /// fast path above.
    #[inline(never)]
    pub(crate) fn sample_general_into<K: Kernel, const N: usize>(
        &self,
        kernel: K,
        leaf: &Leaf,
        p: Vec3,
        mode: Mode,
        out: &mut ShRgb<N>,
    ) {
        let node = &self.file.nodes()[leaf.node as usize];
        if node.link_count == 0 {
            self.apply_into(kernel, &self.build::<8>(leaf, p, mode), out)
        } else {
            self.apply_into(kernel, &self.build::<MAX_STENCIL>(leaf, p, mode), out)
        }
    }

    /// Applies a stencil: `Σ w·value + Σ g·∇value` per coefficient.
    pub fn apply<const N: usize, const C: usize>(&self, st: &StencilOf<C>) -> ShRgb<N> {
        let mut out = ShRgb::<N>::ZERO;
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        if let Some(avx2) = self.avx2() {
            self.apply_into(avx2, st, &mut out);
            return out;
        }
        self.apply_into(Portable, st, &mut out);
        out
    }

    /// [`apply`](Self::apply) into `out`, by `kernel` (called out of line: the callers
    /// are not compiled with its features).
    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    pub(crate) fn apply_into<K: Kernel, const N: usize, const C: usize>(
        &self,
        kernel: K,
        st: &StencilOf<C>,
        out: &mut ShRgb<N>,
    ) {
        let len = st.len.min(C);
        self.accumulate_into::<K, N, false>(
            kernel,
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
