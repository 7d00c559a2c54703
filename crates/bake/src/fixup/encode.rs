//! What goes into the file besides the samples: the coefficient encoding and the scene's
//! identity.

use std::collections::BTreeMap;

use irv_format::{Coefficients, Encoding, Metadata, RuntimeLight};

use crate::scene::{Light, Scene};
use crate::trace::integrator::hash64;
use crate::trace::probe::{DirectLight, ProbeSettings};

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

/// The file's metadata: the generator, the scene's hash, and the settings every bake
/// records (bounces, rays, seed, spacing, the firefly clamp, gradient step and noise
/// target when set, who draws the sun where the scene has one) with a strategy's own `extra` keys, and
/// the lights left to the renderer.
pub(crate) fn metadata(
    scene: &Scene,
    probe: &ProbeSettings,
    spacing: f32,
    gradient_step: Option<f32>,
    extra: impl IntoIterator<Item = (&'static str, serde_json::Value)>,
) -> Metadata {
    use serde_json::json;
    let mut settings = BTreeMap::new();
    let path = &probe.path;
    settings.insert("bounces".to_owned(), json!(path.bounces));
    settings.insert("rays_per_probe".to_owned(), json!(probe.rays));
    settings.insert("seed".to_owned(), json!(probe.seed));
    settings.insert("spacing".to_owned(), json!(spacing));
    if let Some(c) = path.firefly_clamp {
        settings.insert("firefly_clamp".to_owned(), json!(c));
    }
    if let Some(h) = gradient_step {
        settings.insert("gradient_step".to_owned(), json!(h));
    }
    if let Some(t) = probe.noise_target {
        settings.insert("noise_target".to_owned(), json!(t));
        settings.insert(
            "noisy_probe_rays".to_owned(),
            json!(probe.noisy_probe_rays()),
        );
    }
    if scene
        .lights
        .iter()
        .any(|l| matches!(l, Light::Directional { .. }))
    {
        settings.insert(
            "directional_lights".to_owned(),
            json!(match probe.lights.directional {
                DirectLight::Runtime => "runtime",
                DirectLight::Baked => "baked",
            }),
        );
    }
    settings.extend(extra.into_iter().map(|(k, v)| (k.to_owned(), v)));
    let mut metadata = Metadata {
        generator: format!("irv-bake {}", env!("CARGO_PKG_VERSION")),
        scene_hash: format!("{:016x}", scene_hash(scene)),
        settings,
        ..Default::default()
    };
    metadata.runtime_lights = scene
        .lights
        .iter()
        .filter(|l| probe.lights.at_runtime(l))
        .filter_map(|l| match *l {
            Light::Directional {
                direction,
                illuminance,
            } => Some(RuntimeLight::Directional {
                direction: direction.to_array(),
                illuminance: illuminance.to_array(),
            }),
            _ => None,
        })
        .collect();
    metadata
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
