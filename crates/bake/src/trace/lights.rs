//! Which lights' direct light the probes hold, and which the renderer draws (`[lights]`).

use crate::scene::Light;

/// Who draws a light's direct light: the renderer, with its own shadows (the volume
/// holds only the light's bounces), or the volume.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DirectLight {
    /// The renderer: a probe leaves out the light it sees straight from the light, whose
    /// shadow edge no interpolation between probes can keep sharp.
    #[default]
    Runtime,
    /// The volume: probes hold it, shadows blurred over the spacing.
    Baked,
}

/// `[lights]`: which punctual lights' direct light the probes hold. Every light's
/// bounced light is baked either way (the radiance cache and the paths see all of them);
/// `irv reference` always counts every light.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LightSettings {
    /// Directional lights (a glTF `KHR_lights_punctual` sun): every engine draws the sun
    /// in real time with shadow maps, and a character walking into a sunbeam must change
    /// at the beam's edge.
    pub directional: DirectLight,
}

impl LightSettings {
    /// Whether the probes leave `light`'s direct light to the renderer.
    pub fn at_runtime(&self, light: &Light) -> bool {
        matches!(light, Light::Directional { .. }) && self.directional == DirectLight::Runtime
    }
}
