//! What keeping fewer SH bands costs, in the octree's error measure: the RMS over the
//! sphere of the irradiance difference (each band weighted by its clamped-cosine factor,
//! Parseval), relative to the sample's mean irradiance plus a floor.

use irv_format::layout::validity;
use irv_sh::convolve::clamped_cosine_zonal_f32;

/// The octree's error measure: relative RMS irradiance over the sphere.
pub(crate) struct Measure {
    /// Coefficients per sample.
    pub(crate) nb: usize,
    /// `Â_l²` per coefficient (Parseval with the clamped-cosine factors).
    weights: Vec<f32>,
    /// Added to each denominator: `error_floor` × a mean irradiance.
    pub(crate) floor: f32,
}

impl Measure {
    pub(crate) fn new(bands: u8) -> Self {
        let nb = (bands as usize).pow(2);
        let weights = (0..nb)
            .map(|i| clamped_cosine_zonal_f32((i as f32).sqrt() as usize).powi(2))
            .collect();
        Self {
            nb,
            weights,
            floor: 0.0,
        }
    }

    /// The measure with the floor `error_floor` × the mean irradiance of `samples`.
    pub(crate) fn floored<'a>(
        bands: u8,
        error_floor: f32,
        samples: impl ExactSizeIterator<Item = &'a [f32]>,
    ) -> Self {
        let mut measure = Self::new(bands);
        let n = samples.len().max(1) as f64;
        let mean = samples
            .map(|c| measure.mean_irradiance(c).max(0.0) as f64)
            .sum::<f64>()
            / n;
        measure.floor = error_floor * mean as f32;
        measure
    }

    /// Mean irradiance of one RGB SH sample (average over channels).
    pub(crate) fn mean_irradiance(&self, c: &[f32]) -> f32 {
        let y00 = 0.5 * core::f32::consts::FRAC_1_PI.sqrt();
        let a0 = core::f32::consts::PI * y00;
        (c[0] + c[1] + c[2]) / 3.0 * a0
    }

    /// Relative RMS irradiance difference of `diff` (coefficient-major RGB) against the
    /// sample `reference`, the largest over channels; bands `>= from` only.
    pub(crate) fn relative(&self, diff: &[f32], reference: &[f32], from: usize) -> f32 {
        self.rms(diff, from) / (self.mean_irradiance_clamped(reference) + self.floor)
    }

    /// RMS irradiance of `diff` over the sphere, the largest over channels; bands
    /// `>= from` only.
    fn rms(&self, diff: &[f32], from: usize) -> f32 {
        let mut worst = 0.0f32;
        for c in 0..3 {
            let mut sum = 0.0f32;
            for i in from * from..self.nb {
                sum += self.weights[i] * diff[3 * i + c] * diff[3 * i + c];
            }
            worst = worst.max(sum);
        }
        (worst / (4.0 * core::f32::consts::PI)).sqrt()
    }

    /// Relative error of `predicted` against `actual` beyond `noise` (an RMS
    /// irradiance, lux; 0: the plain relative error): zero where the difference is
    /// within it.
    pub(crate) fn error_beyond(&self, actual: &[f32], predicted: &[f32], noise: f32) -> f32 {
        let diff: Vec<f32> = actual.iter().zip(predicted).map(|(a, b)| a - b).collect();
        let excess = (self.rms(&diff, 0) - noise).max(0.0);
        if excess == 0.0 {
            return 0.0;
        }
        excess / (self.mean_irradiance_clamped(actual) + self.floor)
    }

    /// `noise` (an RMS irradiance, lux) relative to the sample `reference`, as
    /// [`relative`](Self::relative) scales a difference.
    pub(crate) fn relative_noise(&self, noise: f32, reference: &[f32]) -> f32 {
        if noise == 0.0 {
            return 0.0;
        }
        noise / (self.mean_irradiance_clamped(reference) + self.floor)
    }

    fn mean_irradiance_clamped(&self, c: &[f32]) -> f32 {
        c[..3].iter().map(|c| c.max(0.0)).sum::<f32>() / 3.0
            * core::f32::consts::PI
            * 0.5
            * core::f32::consts::FRAC_1_PI.sqrt()
    }
}

/// Per band count `b` in `1..=bands`: the mean over valid samples of the relative RMS
/// irradiance error of keeping only bands `< b` (the module's error measure, with the
/// floor `error_floor` × the mean irradiance of the valid samples). `values` holds
/// `bands²` RGB coefficients per sample, `flags` its validity. The last entry is 0.
pub fn band_truncation_errors(
    values: &[f32],
    flags: &[u8],
    bands: u8,
    error_floor: f32,
) -> Vec<f32> {
    let nb = (bands as usize).pow(2);
    let valid: Vec<&[f32]> = values
        .chunks_exact(nb * 3)
        .zip(flags)
        .filter(|(_, f)| **f & validity::VALID != 0)
        .map(|(c, _)| c)
        .collect();
    if valid.is_empty() {
        return vec![0.0; bands as usize];
    }
    let measure = Measure::floored(bands, error_floor, valid.iter().copied());
    (1..=bands as usize)
        .map(|b| {
            let sum: f64 = valid.iter().map(|c| measure.relative(c, c, b) as f64).sum();
            (sum / valid.len() as f64) as f32
        })
        .collect()
}

/// The probes' own Monte Carlo noise in the octree's error measure: each sample's
/// standard error ([`ProbeResult::noise`](crate::trace::integrator::ProbeResult)) over
/// its mean irradiance plus the floor, over the samples valid where they were traced
/// (not relocated or dilated).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NoiseStats {
    /// Mean over the valid samples.
    pub mean: f32,
    /// Largest.
    pub max: f32,
}

/// [`NoiseStats`] of samples of `bands²` RGB coefficients (`values`), their validity
/// `flags` and standard errors `noise`, with the floor `error_floor` × the valid
/// samples' mean irradiance.
pub fn noise_stats(
    values: &[f32],
    flags: &[u8],
    noise: &[f32],
    bands: u8,
    error_floor: f32,
) -> NoiseStats {
    let nb = (bands as usize).pow(2);
    let valid: Vec<(&[f32], f32)> = values
        .chunks_exact(nb * 3)
        .zip(flags)
        .zip(noise)
        .filter(|((_, f), _)| **f == validity::VALID)
        .map(|((c, _), n)| (c, *n))
        .collect();
    if valid.is_empty() {
        return NoiseStats::default();
    }
    let measure = Measure::floored(bands, error_floor, valid.iter().map(|(c, _)| *c));
    let relative: Vec<f32> = valid
        .iter()
        .map(|(c, n)| measure.relative_noise(*n, c))
        .collect();
    NoiseStats {
        mean: (relative.iter().map(|&r| r as f64).sum::<f64>() / relative.len() as f64) as f32,
        max: relative.iter().copied().fold(0.0, f32::max),
    }
}
