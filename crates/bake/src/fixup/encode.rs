//! What goes into the file besides the samples: the coefficient encoding and the scene's
//! identity.

use irv_format::{Coefficients, Encoding};

use crate::scene::Scene;
use crate::trace::integrator::hash64;

/// Encodes the baked coefficients, warning where f16 saturated some of them.
pub(crate) fn encode_coefficients(
    values: &[f32],
    bands: u8,
    encoding: Encoding,
    warnings: &mut Vec<String>,
) -> Coefficients {
    let (coefficients, report) = Coefficients::encode(values, bands as u32, encoding);
    if report.saturated > 0 {
        warnings.push(format!(
            "{} of {} coefficients exceed the {encoding:?} range (±65504) and were clamped; \
             use encoding = \"f32\" for this scene",
            report.saturated,
            values.len()
        ));
    }
    coefficients
}

/// A hash of what the bake depends on (geometry and emission), so a stale volume can be
/// told from a current one.
pub(crate) fn scene_hash(scene: &Scene) -> u64 {
    let mut h = 0u64;
    let mut mix = |x: u32| h = hash64(h ^ x as u64);
    for t in &scene.triangles {
        for p in t.p {
            p.to_array().iter().for_each(|v| mix(v.to_bits()));
        }
        mix(t.material);
    }
    for m in &scene.materials {
        m.emissive.to_array().iter().for_each(|v| mix(v.to_bits()));
        m.base_color
            .to_array()
            .iter()
            .for_each(|v| mix(v.to_bits()));
    }
    for l in &scene.lights {
        format!("{l:?}").bytes().for_each(|b| mix(b as u32));
    }
    h
}
