//! Probes inside geometry: found by their back-face hits, moved out through the nearest
//! back face they saw (relocation, a virtual offset), or filled from valid neighbours
//! (dilation). Every placement strategy uses these; only the neighbourhood differs.

use irv_format::layout::validity;
use irv_sh::glam::Vec3;

use crate::BakeError;
use crate::fixup::check_finite;
use crate::trace::{Session, Traced};

/// What to do with probes inside geometry (most of their rays hit back faces). In a bake
/// config: `"keep"`, `"relocate"`, `"dilate"`, `"relocate-then-dilate"`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum InvalidProbes {
    /// Mark them invalid; the runtime interpolates around them.
    Keep,
    /// Move each out through the nearest back face it saw (at most `max_relocation` ×
    /// spacing) and bake it there (flag `RELOCATED`).
    Relocate,
    /// Fill each from the mean of its valid neighbours, repeatedly (flag `DILATED`).
    Dilate,
    /// Relocate; fill those that cannot be relocated by dilation.
    #[default]
    RelocateThenDilate,
}

/// Which probes are inside geometry and what becomes of them; `[validity]` in a bake
/// config.
#[derive(Clone, Copy, Debug, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ValiditySettings {
    /// A probe whose rays hit back faces more often than this is inside geometry.
    pub max_back_face_fraction: f32,
    /// What to do with such probes.
    pub invalid: InvalidProbes,
    /// Furthest a probe may be relocated, in units of the spacing (of the cell's size in
    /// an octree).
    pub max_relocation: f32,
    /// Dilation passes: a probe is filled only if a valid probe lies within this many
    /// grid steps.
    pub dilation_passes: u32,
    /// Store, per leaf that contains geometry, which corners each part of it sees, so
    /// queries take no light from behind a surface (the file's visibility section).
    pub visibility: bool,
    /// Flag the samples that received no light and that surfaces cut off from every
    /// sample that did (under floor slabs, outside closed buildings), so queries blend
    /// them only where nothing else has weight; the summary says where they are.
    pub unreachable: bool,
}

impl Default for ValiditySettings {
    fn default() -> Self {
        Self {
            max_back_face_fraction: 0.25,
            invalid: InvalidProbes::default(),
            max_relocation: 0.5,
            dilation_passes: 2,
            visibility: true,
            unreachable: true,
        }
    }
}

impl InvalidProbes {
    /// Whether probes inside geometry are moved out.
    pub fn relocates(self) -> bool {
        matches!(self, Self::Relocate | Self::RelocateThenDilate)
    }

    /// Whether probes still invalid are filled from their neighbours.
    pub fn dilates(self) -> bool {
        matches!(self, Self::Dilate | Self::RelocateThenDilate)
    }
}

/// The validity flag of a traced probe: inside geometry when more than
/// `max_back_face_fraction` of its rays hit back faces.
pub(crate) fn flag(t: &Traced, max_back_face_fraction: f32) -> u8 {
    if t.back_face_fraction > max_back_face_fraction {
        validity::INSIDE_GEOMETRY
    } else {
        validity::VALID
    }
}

/// Where relocation moves a probe at `p` that is inside geometry: through the nearest
/// back face its rays saw, `push` past it (so it does not sit on the face), when that is
/// at most `limit` away.
pub(crate) fn relocation_target(t: &Traced, p: Vec3, limit: f32, push: f32) -> Option<Vec3> {
    let (d, dir) = t.nearest_back_face?;
    (d + push <= limit).then(|| p + dir * (d + push))
}

/// Traces the moved probes again (`moves[k]`: a sample and its new position, traced as
/// probe `ids[k]`) and keeps those that came out valid: their coefficients and noise
/// replace the sample's (`width` values each) and their flag becomes
/// `VALID | RELOCATED`. Returns how many moved and the rays traced.
#[allow(clippy::too_many_arguments)]
pub(crate) fn relocate(
    run: &mut Session<'_, '_>,
    moves: &[(usize, Vec3)],
    ids: &[u64],
    max_back_face_fraction: f32,
    values: &mut [f32],
    flags: &mut [u8],
    noise: &mut [f32],
    width: usize,
) -> Result<(usize, u64), BakeError> {
    let at: Vec<Vec3> = moves.iter().map(|m| m.1).collect();
    let again = run.trace(&at, ids, "relocation")?;
    let (mut relocated, mut rays) = (0, 0);
    for ((s, p), t) in moves.iter().zip(&again) {
        rays += t.rays;
        if t.back_face_fraction <= max_back_face_fraction {
            check_finite(&t.coeffs, *s, *p)?;
            values[s * width..(s + 1) * width].copy_from_slice(&t.coeffs);
            noise[*s] = t.noise;
            flags[*s] = validity::VALID | validity::RELOCATED;
            relocated += 1;
        }
    }
    Ok((relocated, rays))
}

/// Dilation: up to `passes` times, each invalid sample with valid neighbours takes their
/// mean (summed in f64 in the order `neighbours` lists them) and the flag
/// `VALID | DILATED`. A pass's fills apply after the pass, so the result does not depend
/// on the visiting order. Returns how many samples were filled.
pub(crate) fn dilate(
    passes: u32,
    values: &mut [f32],
    flags: &mut [u8],
    width: usize,
    neighbours: impl Fn(usize, &mut Vec<usize>),
) -> usize {
    let mut dilated = 0;
    let mut around = Vec::new();
    for _ in 0..passes {
        let mut fills: Vec<(usize, Vec<f32>)> = Vec::new();
        for s in 0..flags.len() {
            if flags[s] & validity::VALID != 0 {
                continue;
            }
            around.clear();
            neighbours(s, &mut around);
            let mut sum = vec![0.0f64; width];
            let mut count = 0;
            for &n in &around {
                if flags[n] & validity::VALID != 0 {
                    for (a, v) in sum.iter_mut().zip(&values[n * width..(n + 1) * width]) {
                        *a += *v as f64;
                    }
                    count += 1;
                }
            }
            if count > 0 {
                fills.push((s, sum.iter().map(|a| (a / count as f64) as f32).collect()));
            }
        }
        if fills.is_empty() {
            break;
        }
        for (s, v) in fills {
            values[s * width..(s + 1) * width].copy_from_slice(&v);
            flags[s] = validity::VALID | validity::DILATED;
            dilated += 1;
        }
    }
    dilated
}
