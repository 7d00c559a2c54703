//! The passes every placement strategy runs on traced samples, written once: validity
//! (relocation and dilation of probes inside geometry), SH gradients by differences,
//! band truncation errors, probes traced again where they are noisier than asked, the
//! file's encoding and scene identity, and the visibility
//! lattices and the samples nobody can reach (segment tests against the BVH, after
//! relocation).
//!
//! Layer rule: fixups trace only through [`crate::trace::Session`], never a backend by
//! name, and know nothing of how samples were placed (a strategy passes positions,
//! indices and neighbourhoods).

pub(crate) mod bands;
pub(crate) mod encode;
pub(crate) mod gradients;
pub(crate) mod noise;
pub(crate) mod reach;
pub(crate) mod validity;
pub(crate) mod visibility;

use irv_sh::glam::Vec3;

use crate::BakeError;

pub use bands::{NoiseStats, band_truncation_errors, noise_stats};
pub use noise::NoiseRetrace;
pub use reach::UnreachableRegion;
pub use validity::{InvalidProbes, ValiditySettings};

/// The passes on a strategy's finished volume that test segments against the scene:
/// its visibility lattices (segments to where each sample was traced, `traced_at` for
/// the relocated ones) and the flags of the samples nobody can reach, as `validity`
/// asks. Returns the unreachable groups.
pub(crate) fn surface_passes(
    volume: &mut irv_format::VolumeData,
    bvh: &crate::accel::Bvh,
    traced_at: &std::collections::HashMap<u32, Vec3>,
    validity: &ValiditySettings,
    control: crate::control::BakeControl<'_>,
) -> Result<Vec<UnreachableRegion>, BakeError> {
    if validity.visibility {
        volume.visibility = Some(visibility::lattices(volume, bvh, traced_at, control)?);
    }
    if validity.unreachable {
        reach::flag_unreachable(volume, bvh, control)
    } else {
        Ok(Vec::new())
    }
}

/// An error naming sample `s` at `p` when any of its coefficients is NaN or infinite.
pub(crate) fn check_finite(coeffs: &[f32], s: usize, p: Vec3) -> Result<(), BakeError> {
    if coeffs.iter().all(|c| c.is_finite()) {
        Ok(())
    } else {
        Err(BakeError::NonFinite {
            item: format!("probe {s} at {p}"),
        })
    }
}
