//! A uniform grid of probes over a box, written as an `irv-format` volume (issue 5's
//! first end-to-end bake; for now with what each probe sees directly, `bounces = 0`).

use std::collections::BTreeMap;

use irv_format::layout::validity;
use irv_format::{Coefficients, Encoding, Metadata, VolumeData, build_octree};
use irv_sh::ShRgb;

use crate::BakeError;
use crate::bvh::Bvh;
use crate::probe::{ProbeSettings, hash64, trace_probe};
use crate::scene::{Aabb, Scene};

/// Most probes one grid may hold (a 256³ grid); more is almost certainly a unit mistake.
pub const MAX_PROBES: u64 = 1 << 24;

/// How to lay out and bake a grid.
#[derive(Clone, Debug, PartialEq)]
pub struct GridSettings {
    /// Distance between neighbouring probes (metres).
    pub spacing: f32,
    /// SH bands per probe, 1..=5.
    pub bands: u8,
    /// Per-probe settings.
    pub probe: ProbeSettings,
    /// A probe whose rays hit back faces more often than this is inside geometry and
    /// marked invalid (the runtime never uses it).
    pub max_back_face_fraction: f32,
}

impl Default for GridSettings {
    fn default() -> Self {
        Self {
            spacing: 0.5,
            bands: 3,
            probe: ProbeSettings::default(),
            max_back_face_fraction: 0.5,
        }
    }
}

/// A baked grid.
#[derive(Clone, Debug, PartialEq)]
pub struct GridBake {
    /// The volume, ready for `irv_format::to_bytes`.
    pub volume: VolumeData,
    /// Probes baked.
    pub probes: usize,
    /// Probes marked invalid (inside geometry).
    pub invalid: usize,
}

/// Bakes probes at the corners of a grid of `spacing` covering `bounds` (the box grows to
/// a whole number of cells).
pub fn bake_grid(
    scene: &Scene,
    bvh: &Bvh,
    bounds: Aabb,
    settings: &GridSettings,
) -> Result<GridBake, BakeError> {
    let bad = |what: String| BakeError::Settings { what };
    if !(settings.spacing.is_finite() && settings.spacing > 0.0) {
        return Err(bad(format!(
            "spacing {} must be a positive length",
            settings.spacing
        )));
    }
    if !(1..=5).contains(&settings.bands) {
        return Err(bad(format!("bands {} outside 1..=5", settings.bands)));
    }
    if bounds.is_empty() || !bounds.min.is_finite() || !bounds.max.is_finite() {
        return Err(bad("the bake box is empty or not finite".into()));
    }
    let extent = bounds.max - bounds.min;
    let cells = (extent / settings.spacing)
        .ceil()
        .max(irv_sh::glam::Vec3::ONE);
    let probes = (cells + 1.0)
        .to_array()
        .iter()
        .map(|&c| c as u64)
        .product::<u64>();
    if probes > MAX_PROBES {
        return Err(bad(format!(
            "{probes} probes at spacing {} m over a {extent} m box (limit {MAX_PROBES}); raise the spacing",
            settings.spacing
        )));
    }
    let dims = cells.to_array().map(|c| c as u32);
    let max = bounds.min + cells * settings.spacing;
    let tree = build_octree(bounds.min.to_array(), max.to_array(), dims, 0, |_, _, _| {
        false
    })
    .map_err(|e| bad(format!("grid layout: {e}")))?;
    let n = tree.positions.len();
    let nb = (settings.bands as usize).pow(2);
    let mut values = Vec::with_capacity(n * nb * 3);
    let mut flags = Vec::with_capacity(n);
    let mut invalid = 0;
    for (s, p) in tree.positions.iter().enumerate() {
        let p = irv_sh::glam::Vec3::from_array(*p);
        let (coeffs, back) = match settings.bands {
            1 => probe::<1>(scene, bvh, p, s, settings),
            2 => probe::<4>(scene, bvh, p, s, settings),
            3 => probe::<9>(scene, bvh, p, s, settings),
            4 => probe::<16>(scene, bvh, p, s, settings),
            _ => probe::<25>(scene, bvh, p, s, settings),
        };
        if coeffs.iter().any(|c| !c.is_finite()) {
            return Err(BakeError::NonFinite {
                item: format!("probe {s} at {p}"),
            });
        }
        values.extend(coeffs);
        if back > settings.max_back_face_fraction {
            flags.push(validity::INSIDE_GEOMETRY);
            invalid += 1;
        } else {
            flags.push(validity::VALID);
        }
    }
    let (coefficients, _) = Coefficients::encode(&values, settings.bands as u32, Encoding::F32);
    let mut meta = BTreeMap::new();
    meta.insert("bounces".to_owned(), serde_json::json!(0));
    meta.insert(
        "rays_per_probe".to_owned(),
        serde_json::json!(settings.probe.rays),
    );
    meta.insert("seed".to_owned(), serde_json::json!(settings.probe.seed));
    meta.insert("spacing".to_owned(), serde_json::json!(settings.spacing));
    Ok(GridBake {
        volume: VolumeData {
            bounds_min: bounds.min.to_array(),
            bounds_max: max.to_array(),
            root_dims: dims,
            min_level: 0,
            max_level: 0,
            bands: settings.bands,
            nodes: tree.nodes,
            links: tree.links,
            positions: tree.positions,
            coefficients,
            gradients: None,
            validity: flags,
            metadata: Metadata {
                generator: format!("irv-bake {}", env!("CARGO_PKG_VERSION")),
                scene_hash: format!("{:016x}", scene_hash(scene)),
                settings: meta,
                ..Default::default()
            },
            path: None,
        },
        probes: n,
        invalid,
    })
}

fn probe<const N: usize>(
    scene: &Scene,
    bvh: &Bvh,
    p: irv_sh::glam::Vec3,
    s: usize,
    settings: &GridSettings,
) -> (Vec<f32>, f32) {
    let r = trace_probe::<N>(scene, bvh, p, s as u64, &settings.probe);
    let sh: ShRgb<N> = r.sh;
    (
        sh.coeffs.iter().flat_map(|c| c.to_array()).collect(),
        r.back_face_fraction,
    )
}

/// A hash of what the bake depends on (geometry and emission), so a stale volume can be
/// told from a current one.
fn scene_hash(scene: &Scene) -> u64 {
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
    h
}
