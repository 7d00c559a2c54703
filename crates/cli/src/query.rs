//! `irv query`: sample a volume at points from a CSV file.

use std::path::Path;

use anyhow::{Context, Result, bail};
use irv_bake::trace::integrator::{DirectLight, LightSettings, PathSettings, Tracer};
use irv_bake::{Bvh, Scene, Sky};
use irv_format::AlignedBytes;
use irv_runtime::{Volume, VolumeSet};
use irv_sh::glam::Vec3;
use serde::Serialize;

use crate::QueryArgs;

/// One output row of `irv query` and `irv reference`.
#[derive(Serialize)]
pub(crate) struct Row {
    pub(crate) p: [f32; 3],
    pub(crate) sh: Vec<[f32; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) irradiance: Option<[f32; 3]>,
}

/// `x,y,z` as a vector; errors start with `what` (a file and line, an option's name).
pub(crate) fn parse_xyz(s: &str, what: &str) -> Result<Vec3> {
    let v: Vec<f32> = s
        .split(',')
        .map(|f| f.trim().parse::<f32>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("{what}: expected x,y,z numbers, found `{s}`"))?;
    if v.len() != 3 || v.iter().any(|x| !x.is_finite()) {
        bail!("{what}: expected three finite numbers x,y,z, found `{s}`");
    }
    Ok(Vec3::new(v[0], v[1], v[2]))
}

/// Reads `x,y,z` lines (blank lines and `#` comments skipped); errors name the line.
pub(crate) fn read_vectors(path: &Path) -> Result<Vec<Vec3>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        out.push(parse_xyz(line, &format!("{}:{}", path.display(), i + 1))?);
    }
    Ok(out)
}

/// `$vol`'s SH at `$p`, plus what `$direct` (a [`Tracer`], if any) leaves to the renderer
/// there, as `[r, g, b]` per coefficient.
macro_rules! sample_dyn {
    ($vol:expr, $direct:expr, $p:expr, $mode:expr, $bands:expr, $($b:literal => $n:literal),*) => {
        match $bands {
            $($b => {
                let mut sh = $vol.sample::<$n>($p, $mode);
                if let Some(t) = $direct {
                    sh += t.runtime_light_sh::<$n>($p);
                }
                sh.coeffs.iter().map(|c| c.to_array()).collect::<Vec<_>>()
            })*
            other => bail!("unsupported band count {other}"),
        }
    };
}

/// The scene at `path` and its BVH, for `--scene`.
fn load_scene(path: &Path) -> Result<(Scene, Bvh)> {
    let scene = Scene::load(path).with_context(|| format!("{}: cannot load", path.display()))?;
    let bvh = Bvh::build(&scene.triangles);
    Ok((scene, bvh))
}

pub(crate) fn run(args: &QueryArgs) -> Result<()> {
    let points = read_vectors(&args.points)?;
    let normals = match &args.normals {
        Some(n) => {
            let v = read_vectors(n)?;
            if v.len() != points.len() {
                bail!(
                    "{} holds {} normals for {} points",
                    n.display(),
                    v.len(),
                    points.len()
                );
            }
            Some(v)
        }
        None => None,
    };
    let mode = args.mode;
    let scene = args.scene.as_deref().map(load_scene).transpose()?;
    let sky = Sky::default();
    let tracer = scene.as_ref().map(|(scene, bvh)| {
        Tracer::new(scene, bvh, &sky, PathSettings::default(), 0).with_lights(LightSettings {
            directional: DirectLight::Runtime,
        })
    });
    let row = |vol: &Volume<'_>, i: usize, p: &Vec3| -> Result<Row> {
        let bands = vol.file().bands();
        // Only a volume that left its lights to the renderer gets them added.
        let direct = tracer
            .as_ref()
            .filter(|_| !vol.file().metadata().runtime_lights.is_empty());
        let sh = sample_dyn!(vol, direct, *p, mode, bands,
            1 => 1, 2 => 4, 3 => 9, 4 => 16, 5 => 25, 6 => 36, 7 => 49, 8 => 64,
            9 => 81, 10 => 100, 11 => 121, 12 => 144, 13 => 169, 14 => 196, 15 => 225, 16 => 256);
        let irradiance = normals.as_ref().map(|n| {
            let n = n[i].normalize_or_zero();
            // Irradiance from every stored band (the clamped cosine's odd bands vanish).
            let full: Vec<Vec3> = sh.iter().map(|c| Vec3::from_array(*c)).collect();
            irv_sh::ShRgbVec::from_coeffs(full)
                .map(|s| s.irradiance(n).to_array())
                .unwrap_or([0.0; 3])
        });
        Ok(Row {
            p: p.to_array(),
            sh,
            irradiance,
        })
    };
    let mut rows = Vec::with_capacity(points.len());
    if args.file.extension().is_some_and(|e| e == "irvset") {
        // A tiled bake: each point from the tile holding it (the nearest point of the
        // set's box outside it, as a volume answers outside its bounds).
        let mut set = VolumeSet::open(&args.file, usize::MAX)
            .map_err(|e| anyhow::anyhow!("{}: {e}", args.file.display()))?;
        let b = set.index().bounds;
        let (lo, hi) = (Vec3::from_array(b.min), Vec3::from_array(b.max));
        let inside: Vec<Vec3> = points.iter().map(|p| p.clamp(lo, hi)).collect();
        for q in &inside {
            set.request(*q, *q);
        }
        set.load_requested()
            .map_err(|e| anyhow::anyhow!("{}: {e}", args.file.display()))?;
        for (i, (p, q)) in points.iter().zip(&inside).enumerate() {
            let (_, vol) = set
                .volume_at(*q)
                .ok_or_else(|| anyhow::anyhow!("no tile holds {p}"))?;
            rows.push(row(vol, i, p)?);
        }
    } else {
        let bytes = AlignedBytes::read_file(&args.file)?;
        let vol = Volume::from_bytes(bytes.as_bytes())
            .map_err(|e| anyhow::anyhow!("{}: {e}", args.file.display()))?;
        for (i, p) in points.iter().enumerate() {
            rows.push(row(&vol, i, p)?);
        }
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        for r in &rows {
            match r.irradiance {
                Some(e) => println!("{:?}: irradiance {:?}", r.p, e),
                None => println!("{:?}: L0 {:?}", r.p, r.sh[0]),
            }
        }
    }
    Ok(())
}
