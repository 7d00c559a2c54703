//! [`Mode::Trilinear`](crate::Mode::Trilinear): the base stencil as it is.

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

pub(crate) struct Trilinear;

impl Interpolation for Trilinear {
    const NAME: &'static str = "trilinear";
    const WGSL_INDEX: u32 = 1;
    const DIRECT: bool = true;
    const USES_GRADIENTS: bool = false;
    const LANES: bool = true;

    #[inline(always)]
    fn finish<const C: usize>(_: &mut StencilOf<C>, _: &At<'_, '_>) {}

    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    fn direct<K: Kernel, const N: usize>(
        volume: &Volume<'_>,
        kernel: K,
        leaf: &Leaf,
        node: &Node,
        _: Vec3,
        out: &mut ShRgb<N>,
    ) -> bool {
        let w = stencil::visible_trilinear(&volume.file, node, leaf.local);
        let weights = PointWeights {
            w: &w,
            d: &stencil::NO_STEPS,
        };
        let out = slice::from_mut(out);
        volume.corners_into(kernel, &node.corners, &weights, CornerTerms::Values, out);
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
        _: Block<'_>,
        out: &mut [ShRgb<N>],
    ) -> bool {
        let w = kernel.trilinear_lanes(local);
        let weights = LaneWeights {
            points,
            w: &w,
            d: &stencil::NO_LANE_STEPS,
        };
        volume.corners_into(kernel, &node.corners, &weights, CornerTerms::Values, out);
        true
    }
}
