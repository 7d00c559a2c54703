//! Probes that converge where they need to: samples whose own Monte Carlo noise
//! ([`ProbeResult::noise`](crate::trace::integrator::ProbeResult)) is above a target,
//! in the measure of the bake summary's "probe noise" (standard error over the
//! sample's mean irradiance plus the error floor × the volume's mean), are traced
//! again with more rays. Dark places (a wall's shadow, under furniture) are where a
//! probe's relative noise is largest, and where objects stand.

use irv_format::layout::validity;
use irv_sh::glam::Vec3;

use crate::BakeError;
use crate::fixup::bands::Measure;
use crate::fixup::check_finite;
use crate::fixup::validity::flag;
use crate::trace::Session;

/// The probes a bake traced again for `[probes] noise_target`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NoiseRetrace {
    /// Samples over the target, traced again.
    pub samples: usize,
    /// The rays each was traced with.
    pub rays: u32,
    /// Rays traced for them, shadow rays included.
    pub rays_traced: u64,
}

/// The valid samples (`flags`' valid bit) of `values` (`bands²` RGB coefficients
/// each) whose standard error `noise` over their mean irradiance plus `floor` × the
/// valid samples' mean is above `target`.
pub(crate) fn over_target(
    values: &[f32],
    flags: &[u8],
    noise: &[f32],
    bands: u8,
    floor: f32,
    target: f32,
) -> Vec<usize> {
    let width = (bands as usize).pow(2) * 3;
    let valid = |s: &usize| flags[*s] & validity::VALID != 0;
    let samples = || (0..flags.len()).filter(valid);
    let measure = Measure::floored(
        bands,
        floor,
        samples()
            .map(|s| &values[s * width..(s + 1) * width])
            .collect::<Vec<_>>()
            .into_iter(),
    );
    samples()
        .filter(|&s| measure.relative_noise(noise[s], &values[s * width..(s + 1) * width]) > target)
        .collect()
}

/// Traces the samples over `target` ([`over_target`]) again with `rays` rays each, at
/// `at(s)` (where sample `s` was traced, and its probe id), and takes their new
/// values and noise. A sample whose new trace is not valid where the first was (its
/// back-face count moved over the limit) keeps its first values.
#[allow(clippy::too_many_arguments)]
pub(crate) fn trace_noisy_again(
    run: &mut Session<'_, '_>,
    values: &mut [f32],
    flags: &[u8],
    noise: &mut [f32],
    bands: u8,
    floor: f32,
    target: f32,
    rays: u32,
    max_back_face_fraction: f32,
    at: impl Fn(usize) -> (Vec3, u64),
) -> Result<NoiseRetrace, BakeError> {
    let which = over_target(values, flags, noise, bands, floor, target);
    if which.is_empty() {
        return Ok(NoiseRetrace::default());
    }
    let (positions, ids): (Vec<Vec3>, Vec<u64>) = which.iter().map(|&s| at(s)).unzip();
    let before = run.set_rays(rays);
    let traced = run.trace(&positions, &ids, "noisy probes");
    run.set_rays(before);
    let traced = traced?;
    let width = (bands as usize).pow(2) * 3;
    let mut rays_traced = 0;
    for ((&s, t), &p) in which.iter().zip(&traced).zip(&positions) {
        check_finite(&t.coeffs, s, p)?;
        rays_traced += t.rays;
        if flag(t, max_back_face_fraction) == validity::VALID {
            values[s * width..(s + 1) * width].copy_from_slice(&t.coeffs);
            noise[s] = t.noise;
        }
    }
    Ok(NoiseRetrace {
        samples: which.len(),
        rays,
        rays_traced,
    })
}
