//! [`Mode::InverseDistance`](crate::Mode::InverseDistance): inverse squared distance,
//! windowed by the base weights.

use irv_sh::glam::Vec3;

use super::{At, Interpolation};
use crate::stencil::StencilOf;

pub(crate) struct InverseDistance;

impl Interpolation for InverseDistance {
    const NAME: &'static str = "idw";
    const WGSL_INDEX: u32 = 2;
    const USES_GRADIENTS: bool = false;

    /// Inverse squared distance over the samples with positive base weight, windowed by
    /// that weight, so it is continuous across cells and levels.
    fn finish<const C: usize>(s: &mut StencilOf<C>, at: &At<'_, '_>) {
        let eps = 1e-12 * at.size.length_squared();
        let mut total = 0.0;
        for j in 0..s.len {
            let w = s.weights[j].max(0.0);
            if w == 0.0 {
                s.weights[j] = 0.0;
                continue;
            }
            let d2 = (Vec3::from_array(at.inputs.positions()[s.samples[j] as usize]) - at.p)
                .length_squared();
            if d2 <= eps {
                s.weights = [0.0; C];
                s.weights[j] = 1.0;
                return;
            }
            s.weights[j] = w / d2;
            total += s.weights[j];
        }
        if total > 0.0 {
            let inv = 1.0 / total;
            s.weights[..s.len].iter_mut().for_each(|w| *w *= inv);
        }
    }
}
