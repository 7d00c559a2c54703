//! [`Mode::Tricubic`](crate::Mode::Tricubic): Taylor plus a tricubic Hermite
//! correction, blended out towards level junctions.

use core::slice;

use irv_format::layout::Node;
use irv_sh::ShRgb;
use irv_sh::glam::Vec3;

use super::{At, Interpolation, taylor};
use crate::hermite::Hermite;
use crate::kernel::{CornerTerms, Kernel};
use crate::locate::Leaf;
use crate::stencil::{self, PointWeights, StencilOf};
use crate::volume::Volume;

pub(crate) struct Tricubic;

impl Interpolation for Tricubic {
    const NAME: &'static str = "tricubic";
    const WGSL_INDEX: u32 = 4;
    const DIRECT: bool = true;
    const USES_GRADIENTS: bool = true;

    /// Taylor's weights, and where every sample contributes the Hermite correction on
    /// the leaf (values, gradients, and twists estimated from the corner values),
    /// blended in with `B(t)`, the trilinear blend of "this corner is not a level
    /// junction". `B` vanishes wherever leaves of different levels meet, so there the
    /// result is the continuous Taylor scheme, and between equal-level leaves the
    /// Hermite parts match because each face's trace depends only on that face's data.
    fn finish<const C: usize>(s: &mut StencilOf<C>, at: &At<'_, '_>) {
        taylor::add_steps(s, at);
        // Blended out as corners go out of sight, so it stays continuous.
        let fade = at.least_visible;
        if !at.all_valid || fade <= 0.0 {
            return;
        }
        let (node, t) = (at.node, at.local);
        let with_gradient = stencil::gradient_mask(at.inputs, node);
        let corners = stencil::corner_positions(at.inputs.positions(), node);
        let tri = stencil::trilinear_all(t);
        let taylor = stencil::taylor_weights(&tri, at.p, &corners);
        if let Some((dv, dg)) =
            hermite_correction(t, at.size, node.junctions, with_gradient, &tri, &taylor)
        {
            for c in 0..8 {
                s.weights[c] += fade * dv[c];
                s.gradient_weights[c] += fade * dg[c];
            }
        }
    }

    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    fn direct<K: Kernel, const N: usize>(
        volume: &Volume<'_>,
        kernel: K,
        leaf: &Leaf,
        node: &Node,
        p: Vec3,
        out: &mut ShRgb<N>,
    ) -> bool {
        let mut w = stencil::trilinear_all(leaf.local);
        let p = p.clamp(volume.min, volume.max);
        let corners = stencil::corner_positions(volume.file.positions(), node);
        let mut gw = stencil::taylor_weights(&w, p, &corners);
        // Behind a surface: Taylor on the visible corners, the correction (from the plain
        // weights) faded by the least visibility, as the stencil does.
        let mut fade = 1.0;
        let (plain_w, plain_gw) = (w, gw);
        if let Some((seen, least)) =
            stencil::visible_corner_weights(&volume.file, node, leaf.local, &w)
        {
            w = seen;
            gw = stencil::taylor_weights(&w, p, &corners);
            fade = least;
        }
        // Files where every sample has gradients need no lookup per corner.
        let with_gradient = match volume.all_gradients {
            Some(_) => 0xff,
            None => stencil::gradient_mask(&volume.file, node),
        };
        if fade > 0.0
            && let Some((dv, dg)) = hermite_correction(
                leaf.local,
                leaf.size,
                node.junctions,
                with_gradient,
                &plain_w,
                &plain_gw,
            )
        {
            for k in 0..8 {
                w[k] += fade * dv[k];
                gw[k] += fade * dg[k];
            }
        }
        let weights = PointWeights { w: &w, d: &gw };
        let out = slice::from_mut(out);
        volume.corners_into(kernel, &node.corners, &weights, CornerTerms::Gradients, out);
        true
    }
}

/// What tricubic adds to the trilinear-Taylor weights of a leaf's corners: `B(t) · (H −
/// T)`, with `H` the Hermite weights (secants for corners without gradients, twists from
/// the corner values), `T` the trilinear-Taylor ones (`tri`, and `taylor` as
/// [`taylor_weights`] gives them) and `B` the trilinear blend of "not a level junction".
/// `None` when `B = 0` (every corner a junction: plain Taylor). Inlined so that the
/// fused entry points compile it with their features.
#[inline(always)]
fn hermite_correction(
    t: Vec3,
    size: Vec3,
    junctions: u8,
    with_gradient: u8,
    tri: &[f32; 8],
    taylor: &[Vec3; 8],
) -> Option<([f32; 8], [Vec3; 8])> {
    let mut blend = 0.0;
    for (k, w) in tri.iter().enumerate() {
        if junctions >> k & 1 == 0 {
            blend += w;
        }
    }
    if blend <= 0.0 {
        return None;
    }
    // The Hermite interpolant is linear in its data, and with secants for every slope it
    // is exactly trilinear (twists come from the values either way). So H − T is the
    // slope basis times (stored slope − secant), for the corners that store gradients.
    let h = Hermite::new(t);
    let mut values = [0.0f32; 8];
    let mut gradients = [Vec3::ZERO; 8];
    // One call per corner, each with its index fixed at compile time, so that the
    // scattered updates of `values` stay in registers (a loop over the corners is too
    // long for the compiler to unroll).
    let mut corner = HermiteCorner {
        h: &h,
        blend,
        size,
        with_gradient,
        taylor,
        values: &mut values,
        gradients: &mut gradients,
    };
    corner.add::<0>();
    corner.add::<1>();
    corner.add::<2>();
    corner.add::<3>();
    corner.add::<4>();
    corner.add::<5>();
    corner.add::<6>();
    corner.add::<7>();
    Some((values, gradients))
}

/// [`hermite_correction`]'s per-corner step and what it updates.
struct HermiteCorner<'a> {
    h: &'a Hermite,
    blend: f32,
    size: Vec3,
    with_gradient: u8,
    taylor: &'a [Vec3; 8],
    values: &'a mut [f32; 8],
    gradients: &'a mut [Vec3; 8],
}

impl HermiteCorner<'_> {
    /// Corner `C`'s slope correction, if it stores gradients: its gradient weight, and
    /// the values along each axis edge through it.
    #[inline(always)]
    fn add<const C: usize>(&mut self) {
        if self.with_gradient >> C & 1 == 0 {
            return;
        }
        let g = self.h.gradient_weights(C);
        // Local slope = world gradient × cell size; minus the Taylor part already in.
        self.gradients[C] = self.blend * (g * self.size - self.taylor[C]);
        for a in 0..3 {
            let (lo, hi) = (C & !(1 << a), C | (1 << a));
            self.values[hi] -= self.blend * g[a];
            self.values[lo] += self.blend * g[a];
        }
    }
}
