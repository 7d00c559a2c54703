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

    /// Mean irradiance of one RGB SH sample (average over channels).
    pub(crate) fn mean_irradiance(&self, c: &[f32]) -> f32 {
        let y00 = 0.5 * core::f32::consts::FRAC_1_PI.sqrt();
        let a0 = core::f32::consts::PI * y00;
        (c[0] + c[1] + c[2]) / 3.0 * a0
    }

    /// Relative RMS irradiance difference of `diff` (coefficient-major RGB) against the
    /// sample `reference`, the largest over channels; bands `>= from` only.
    pub(crate) fn relative(&self, diff: &[f32], reference: &[f32], from: usize) -> f32 {
        let mean = reference[..3].iter().map(|c| c.max(0.0)).sum::<f32>() / 3.0
            * core::f32::consts::PI
            * 0.5
            * core::f32::consts::FRAC_1_PI.sqrt();
        let mut worst = 0.0f32;
        for c in 0..3 {
            let mut sum = 0.0f32;
            for i in from * from..self.nb {
                sum += self.weights[i] * diff[3 * i + c] * diff[3 * i + c];
            }
            worst = worst.max(sum);
        }
        let rms = (worst / (4.0 * core::f32::consts::PI)).sqrt();
        rms / (mean + self.floor)
    }

    /// Relative error of `predicted` against `actual`.
    pub(crate) fn error(&self, actual: &[f32], predicted: &[f32]) -> f32 {
        let diff: Vec<f32> = actual.iter().zip(predicted).map(|(a, b)| a - b).collect();
        self.relative(&diff, actual, 0)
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
    let mut measure = Measure::new(bands);
    let nb = measure.nb;
    let valid: Vec<&[f32]> = values
        .chunks_exact(nb * 3)
        .zip(flags)
        .filter(|(_, f)| **f & validity::VALID != 0)
        .map(|(c, _)| c)
        .collect();
    if valid.is_empty() {
        return vec![0.0; bands as usize];
    }
    let mean = valid
        .iter()
        .map(|c| measure.mean_irradiance(c).max(0.0) as f64)
        .sum::<f64>()
        / valid.len() as f64;
    measure.floor = error_floor * mean as f32;
    (1..=bands as usize)
        .map(|b| {
            let sum: f64 = valid.iter().map(|c| measure.relative(c, c, b) as f64).sum();
            (sum / valid.len() as f64) as f32
        })
        .collect()
}
