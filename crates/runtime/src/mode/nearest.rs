//! [`Mode::Nearest`](crate::Mode::Nearest): the nearest of the samples a point is
//! interpolated from.

use irv_sh::glam::Vec3;

use super::{At, Interpolation};
use crate::stencil::StencilOf;

pub(crate) struct Nearest;

impl Interpolation for Nearest {
    const NAME: &'static str = "nearest";
    const WGSL_INDEX: u32 = 0;
    const USES_GRADIENTS: bool = false;

    /// All the weight on the nearest sample with positive base weight.
    fn finish<const C: usize>(s: &mut StencilOf<C>, at: &At<'_, '_>) {
        let mut best = None;
        let mut best_d2 = f32::INFINITY;
        for j in 0..s.len {
            if s.weights[j] > 0.0 {
                let d2 = (Vec3::from_array(at.inputs.positions()[s.samples[j] as usize]) - at.p)
                    .length_squared();
                if d2 < best_d2 {
                    best_d2 = d2;
                    best = Some(j);
                }
            }
        }
        s.weights = [0.0; C];
        if let Some(j) = best {
            s.weights[j] = 1.0;
        }
    }
}
