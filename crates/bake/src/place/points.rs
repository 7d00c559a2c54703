//! Probes at given points, no volume: what `irv reference` prints, the ground truth
//! interpolation is measured against.

use irv_sh::glam::Vec3;

use crate::BakeError;
use crate::control::BakeControl;
use crate::fixup::check_finite;
use crate::trace::{Batch, MAX_BANDS, TraceBackend};

/// Radiance SH at arbitrary points: `bands²` RGB coefficients per point (flattened,
/// coefficient-major), point `i` traced as probe `i` by `backend`.
pub fn trace_points(
    backend: &mut dyn TraceBackend,
    points: &[Vec3],
    bands: u8,
    rays: u32,
    control: BakeControl<'_>,
) -> Result<Vec<Vec<f32>>, BakeError> {
    if !(1..=MAX_BANDS).contains(&bands) {
        return Err(BakeError::settings(format!(
            "bands {bands} outside 1..={MAX_BANDS}"
        )));
    }
    if let Some((i, p)) = points.iter().enumerate().find(|(_, p)| !p.is_finite()) {
        return Err(BakeError::NonFinite {
            item: format!("point {i} ({p})"),
        });
    }
    let ids: Vec<u64> = (0..points.len() as u64).collect();
    let batch = Batch {
        positions: points,
        ids: &ids,
        bands,
        rays: rays.max(1),
        stage: "points",
    };
    let traced = backend.trace(batch, control, &mut Vec::new())?;
    traced
        .into_iter()
        .enumerate()
        .map(|(s, t)| check_finite(&t.coeffs, s, points[s]).map(|()| t.coeffs))
        .collect()
}
