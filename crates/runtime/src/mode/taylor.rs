//! [`Mode::Taylor`](crate::Mode::Taylor): each sample extrapolated to the point by its
//! gradient (first-order Taylor), then blended with the base weights.

use core::ops::Range;
use core::slice;

use irv_format::layout::Node;
use irv_sh::ShRgb;
use irv_sh::glam::Vec3;

use super::{At, Interpolation};
use crate::kernel::{CornerTerms, Kernel};
use crate::locate::{Block, Leaf};
use crate::stencil::{self, LaneWeights, Lanes, PointWeights, StencilOf};
use crate::volume::Volume;

pub(crate) struct Taylor;

/// Gives every weighted sample of `s` the gradient weight `w · (p − sample)`: the
/// first-order step from the sample to `p`.
pub(super) fn add_steps<const C: usize>(s: &mut StencilOf<C>, at: &At<'_, '_>) {
    s.uses_gradients = true;
    // Set for every weighted sample; samples without gradients ignore it when the
    // stencil is applied (looking that up once, there, is cheaper).
    let positions = at.inputs.positions();
    for j in 0..s.len {
        if s.weights[j] != 0.0 {
            let sample = Vec3::from_array(positions[s.samples[j] as usize]);
            s.gradient_weights[j] = s.weights[j] * (at.p - sample);
        }
    }
}

impl Interpolation for Taylor {
    const NAME: &'static str = "taylor";
    const WGSL_INDEX: u32 = 3;
    const DIRECT: bool = true;
    const USES_GRADIENTS: bool = true;
    const LANES: bool = true;

    fn finish<const C: usize>(s: &mut StencilOf<C>, at: &At<'_, '_>) {
        add_steps(s, at);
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
        let w = stencil::visible_trilinear(&volume.file, node, leaf.local);
        let p = p.clamp(volume.min, volume.max);
        let corners = stencil::corner_positions(volume.file.positions(), node);
        let gw = stencil::taylor_weights(&w, p, &corners);
        let weights = PointWeights { w: &w, d: &gw };
        let out = slice::from_mut(out);
        volume.corners_into(kernel, &node.corners, &weights, CornerTerms::Taylor, out);
        true
    }

    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    fn direct_lanes<K: Kernel, const N: usize>(
        volume: &Volume<'_>,
        kernel: K,
        node: &Node,
        local: &Lanes<3>,
        points: Range<usize>,
        block: Block<'_>,
        out: &mut [ShRgb<N>],
    ) -> bool {
        let w = kernel.trilinear_lanes(local);
        let corners = stencil::corner_positions(volume.file.positions(), node);
        let d = kernel.taylor_lanes(volume, &w, block, &corners);
        let weights = LaneWeights {
            points,
            w: &w,
            d: &d,
        };
        volume.corners_into(kernel, &node.corners, &weights, CornerTerms::Taylor, out);
        true
    }
}
