//! `irv export bevy`: a volume resampled onto a regular grid of Valve ambient cubes and
//! written as the 3D texture Bevy's `IrradianceVolume` reads, with the transform and
//! intensity that place it, and what the conversion costs in accuracy.
//!
//! Bevy's layout (`bevy_pbr::irradiance_volume`): a light probe is the unit cube about
//! the origin, scaled and placed by its entity's transform; its texture of X × 2Y × 3Z
//! texels holds, for voxel (x, y, z), the faces +X, +Y, +Z at (x, y, z + kZ), k = 0, 1, 2,
//! and -X, -Y, -Z at (x, y + Y, z + kZ). The shader clamps the point to the voxel
//! centres, samples the three faces the normal points to trilinearly and blends them by
//! the normal's squared components; the diffuse light is that times the albedo and the
//! volume's intensity. So a voxel stores irradiance / π, sampled at the voxel's centre
//! (`min + (i + ½) · size / resolution`), and the transform's scale is the bounds' size.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use irv_format::ktx2::{TexelFormat, texture_3d_to_ktx2};
use irv_runtime::{Mode, Volume};
use irv_sh::glam::Vec3;
use irv_sh::{AmbientCube, ShRgbL2};
use serde::Serialize;

/// `irv export`'s targets.
#[derive(clap::Subcommand)]
pub(crate) enum ExportCommand {
    /// Bevy's irradiance volume: a KTX2 3D texture of ambient cubes, and beside it (same
    /// name, `.json`) the transform, intensity and errors.
    Bevy(BevyArgs),
}

/// `--format`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum FormatArg {
    /// Half floats, 8 bytes a texel (what Bevy's own examples ship).
    Rgba16f,
    /// Floats, 16 bytes a texel.
    Rgba32f,
}

/// Arguments of `irv export bevy`.
#[derive(clap::Args)]
pub(crate) struct BevyArgs {
    /// The baked `.irv` volume.
    volume: PathBuf,
    /// The KTX2 file to write.
    #[arg(short, long)]
    output: PathBuf,
    /// Voxels per axis `X,Y,Z`.
    #[arg(long, conflicts_with = "spacing")]
    resolution: Option<String>,
    /// Voxel size in metres (rounded so that whole voxels fill the bounds). Default: the
    /// volume's finest cell size, coarsened where the texture would exceed 2048 texels a
    /// side.
    #[arg(long)]
    spacing: Option<f32>,
    /// How far the texture's box reaches past the volume's bounds on every side (metres;
    /// default: one voxel): Bevy lights only what lies inside the box, and a bake box
    /// commonly stops short of the walls, floors and ceilings it is fitted to. The volume answers there as it
    /// does outside its bounds, from the nearest samples.
    #[arg(long)]
    margin: Option<f32>,
    /// Texel format.
    #[arg(long, value_enum, default_value_t = FormatArg::Rgba16f)]
    format: FormatArg,
    /// How the volume is read at the voxel centres.
    #[arg(long, default_value_t = Mode::Trilinear, value_parser = crate::mode_parser())]
    mode: Mode,
}

/// Largest side of a 3D texture every wgpu device takes (`max_texture_dimension_3d`).
const MAX_TEXTURE_SIDE: u32 = 2048;

/// Points at which the resampling error is measured (a fixed sequence: reruns agree).
const ERROR_POINTS: usize = 4096;

/// What `irv export bevy` writes beside the texture.
#[derive(Serialize)]
struct BevySidecar {
    /// The texture, as named beside this file.
    voxels: String,
    /// Voxels per axis.
    resolution: [u32; 3],
    /// The texture's size in texels (X, 2Y, 3Z).
    texture_size: [u32; 3],
    format: &'static str,
    /// The entity's `Transform`: the bounds' centre, no rotation, the bounds' size.
    translation: [f32; 3],
    rotation: [f32; 4],
    scale: [f32; 3],
    /// `IrradianceVolume::intensity`.
    intensity: f32,
    /// What a texel holds.
    units: &'static str,
    /// Interpolation mode used at the voxel centres.
    mode: String,
    /// The scale the errors below are relative to: the mean over the voxels of their
    /// irradiance's luminance (up and down averaged), in the bake's units.
    mean_irradiance: f32,
    /// Ambient-cube fit error per voxel: RMS over the sphere of the blend against the
    /// voxel's SH irradiance, over its RMS irradiance (luminance).
    fit_rms_per_voxel: ErrorStats,
    /// Ambient-cube fit error where Bevy reads it: at fixed pseudo-random points and
    /// normals inside the bounds, |trilinear of the voxels' cubes − trilinear of their SH
    /// irradiance| over `mean_irradiance` (luminance).
    fit_error: ErrorStats,
    /// Resampling error at the same points: |trilinear of the voxels' SH irradiance − the
    /// volume's irradiance| over `mean_irradiance`.
    resample_error: ErrorStats,
    /// What Bevy reads (the fitted cubes) against the volume, at the same points; at
    /// most the sum of the two above.
    total_error: ErrorStats,
    /// Lights the volume leaves out (its metadata's `runtime_lights`): Bevy must draw
    /// them, a sun as a `DirectionalLight` with shadows.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    runtime_lights: Vec<irv_format::RuntimeLight>,
}

#[derive(Serialize)]
struct ErrorStats {
    mean: f32,
    p95: f32,
    max: f32,
}

impl ErrorStats {
    fn of(mut v: Vec<f32>) -> Self {
        if v.is_empty() {
            return Self {
                mean: 0.0,
                p95: 0.0,
                max: 0.0,
            };
        }
        v.sort_by(f32::total_cmp);
        Self {
            mean: v.iter().sum::<f32>() / v.len() as f32,
            p95: v[(v.len() * 95 / 100).min(v.len() - 1)],
            max: v[v.len() - 1],
        }
    }
}

fn luma(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

pub(crate) fn run(command: &ExportCommand) -> Result<()> {
    match command {
        ExportCommand::Bevy(args) => bevy(args),
    }
}

/// The box the texture covers and its voxel counts: the volume's bounds grown by
/// `--margin` (default: one voxel), in voxels from `--resolution`, `--spacing`, or the
/// volume's finest cell size.
fn grid(args: &BevyArgs, volume: &Volume<'_>) -> Result<(Vec3, Vec3, [u32; 3])> {
    let (min, max) = volume.bounds();
    let size = max - min;
    if let Some(m) = args.margin
        && !(m.is_finite() && m >= 0.0)
    {
        bail!("--margin must be a non-negative number of metres");
    }
    let fits = |r: [u32; 3]| {
        r[0] <= MAX_TEXTURE_SIDE && 2 * r[1] <= MAX_TEXTURE_SIDE && 3 * r[2] <= MAX_TEXTURE_SIDE
    };
    // The grown box and its counts for voxels of about `s` metres.
    let with_spacing = |s: f32| -> (Vec3, Vec3, [u32; 3]) {
        let m = Vec3::splat(args.margin.unwrap_or(s));
        let grown = size + 2.0 * m;
        let r = core::array::from_fn(|a| ((grown[a] / s).round() as u32).max(1));
        (min - m, max + m, r)
    };
    if let Some(text) = &args.resolution {
        let r: Vec<u32> = text
            .split(',')
            .map(|v| v.trim().parse::<u32>())
            .collect::<Result<_, _>>()
            .with_context(|| {
                format!("--resolution: expected X,Y,Z voxel counts, found `{text}`")
            })?;
        let r: [u32; 3] = r
            .try_into()
            .map_err(|_| anyhow::anyhow!("--resolution: expected three counts X,Y,Z"))?;
        if r.contains(&0) {
            bail!("--resolution: every count must be at least 1");
        }
        if !fits(r) {
            bail!(
                "--resolution {r:?}: the texture would be {} x {} x {} texels; Bevy's \
                 devices take at most {MAX_TEXTURE_SIDE} a side (X, 2Y and 3Z)",
                r[0],
                2 * r[1],
                3 * r[2]
            );
        }
        let voxel = (0..3)
            .map(|a| size[a] / r[a] as f32)
            .fold(f32::INFINITY, f32::min);
        let m = Vec3::splat(args.margin.unwrap_or(voxel));
        return Ok((min - m, max + m, r));
    }
    if let Some(s) = args.spacing {
        if !(s.is_finite() && s > 0.0) {
            bail!("--spacing must be a positive number of metres");
        }
        let g = with_spacing(s);
        if !fits(g.2) {
            bail!(
                "--spacing {s}: {:?} voxels would exceed {MAX_TEXTURE_SIDE} texels a side \
                 (X, 2Y, 3Z); give a larger spacing",
                g.2
            );
        }
        return Ok(g);
    }
    let rec = volume.file().record();
    let dims = rec.root_dims;
    let finest = (0..3)
        .map(|a| size[a] / dims[a] as f32 / (1u32 << rec.max_level) as f32)
        .fold(f32::INFINITY, f32::min);
    let mut s = finest;
    while !fits(with_spacing(s).2) {
        s *= 1.25;
    }
    Ok(with_spacing(s))
}

fn bevy(args: &BevyArgs) -> Result<()> {
    let bytes = irv_format::AlignedBytes::read_file(&args.volume)?;
    let volume = Volume::from_bytes(bytes.as_bytes())
        .map_err(|e| anyhow::anyhow!("{}: {e}", args.volume.display()))?;
    let (min, max, res) = grid(args, &volume)?;
    let size = max - min;
    let cell = size / Vec3::new(res[0] as f32, res[1] as f32, res[2] as f32);
    let [nx, ny, nz] = res.map(|r| r as usize);
    let centre =
        |x: usize, y: usize, z: usize| min + (Vec3::new(x as f32, y as f32, z as f32) + 0.5) * cell;
    // Each voxel's irradiance SH (L2: what the fit reads) and its fitted cube.
    let mut irradiance_sh = Vec::with_capacity(nx * ny * nz);
    let mut cubes = Vec::with_capacity(nx * ny * nz);
    let mut fit_errors = Vec::with_capacity(nx * ny * nz);
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                let radiance: ShRgbL2 = volume.sample::<9>(centre(x, y, z), args.mode);
                let cube = AmbientCube::fit(&radiance);
                fit_errors.push(cube.fit_error(&radiance));
                cubes.push(cube);
                irradiance_sh.push(radiance);
            }
        }
    }
    // A texel holds irradiance / π: Bevy multiplies by the albedo for the diffuse light.
    let peak = cubes
        .iter()
        .flat_map(|c| c.faces.iter())
        .map(|f| f.max_element())
        .fold(0.0f32, f32::max)
        / core::f32::consts::PI;
    let format = match args.format {
        FormatArg::Rgba16f => TexelFormat::Rgba16Float,
        FormatArg::Rgba32f => TexelFormat::Rgba32Float,
    };
    // Half floats end at 65504: scale bright volumes down by a power of two (exact) and
    // give it back through the intensity.
    let mut intensity = 1.0f32;
    if format == TexelFormat::Rgba16Float {
        while peak / intensity > 32768.0 {
            intensity *= 2.0;
        }
    }
    let scale = 1.0 / (core::f32::consts::PI * intensity);
    let (tx, ty, tz) = (nx, 2 * ny, 3 * nz);
    let mut texels = vec![[0.0f32, 0.0, 0.0, 1.0]; tx * ty * tz];
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                let cube = &cubes[x + nx * (y + ny * z)];
                for axis in 0..3 {
                    for negative in 0..2 {
                        let face = cube.faces[2 * axis + negative] * scale;
                        let (ay, az) = (y + negative * ny, z + axis * nz);
                        texels[x + tx * (ay + ty * az)] = [face.x, face.y, face.z, 1.0];
                    }
                }
            }
        }
    }
    let ktx2 = texture_3d_to_ktx2(tx as u32, ty as u32, tz as u32, format, &texels)
        .map_err(|e| anyhow::anyhow!("{}: {e}", args.output.display()))?;

    // Errors at fixed pseudo-random points and normals.
    let mean_irradiance = {
        let mut sum = 0.0f64;
        for sh in &irradiance_sh {
            sum += luma(sh.irradiance(Vec3::Y) + sh.irradiance(-Vec3::Y)) as f64 / 2.0;
        }
        ((sum / irradiance_sh.len() as f64) as f32).max(1e-12)
    };
    let grid_weights = |p: Vec3| -> [(usize, f32); 8] {
        let s = ((p - min) / cell - 0.5)
            .clamp(Vec3::ZERO, Vec3::new(nx as f32, ny as f32, nz as f32) - 1.0);
        let i0 = [s.x as usize, s.y as usize, s.z as usize];
        let f = s - Vec3::new(i0[0] as f32, i0[1] as f32, i0[2] as f32);
        core::array::from_fn(|k| {
            let (dx, dy, dz) = (k & 1, (k >> 1) & 1, (k >> 2) & 1);
            let (x, y, z) = (
                (i0[0] + dx).min(nx - 1),
                (i0[1] + dy).min(ny - 1),
                (i0[2] + dz).min(nz - 1),
            );
            let w = (if dx == 1 { f.x } else { 1.0 - f.x })
                * (if dy == 1 { f.y } else { 1.0 - f.y })
                * (if dz == 1 { f.z } else { 1.0 - f.z });
            (x + nx * (y + ny * z), w)
        })
    };
    let mut rng = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        (rng >> 40) as f32 / (1u64 << 24) as f32
    };
    let (mut fit, mut resample, mut total) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..ERROR_POINTS {
        let p = min + Vec3::new(next(), next(), next()) * size;
        let z = 2.0 * next() - 1.0;
        let phi = 2.0 * core::f32::consts::PI * next();
        let r = (1.0 - z * z).max(0.0).sqrt();
        let n = Vec3::new(r * phi.cos(), r * phi.sin(), z);
        let truth = luma(volume.irradiance(p, n, args.mode));
        let (mut grid, mut stored) = (0.0f32, 0.0f32);
        for (i, w) in grid_weights(p) {
            grid += w * luma(irradiance_sh[i].irradiance(n));
            stored += w * luma(cubes[i].eval(n));
        }
        fit.push((stored - grid).abs() / mean_irradiance);
        resample.push((grid - truth).abs() / mean_irradiance);
        total.push((stored - truth).abs() / mean_irradiance);
    }
    let sidecar = BevySidecar {
        voxels: args
            .output
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        resolution: res,
        texture_size: [tx as u32, ty as u32, tz as u32],
        format: match format {
            TexelFormat::Rgba16Float => "rgba16f",
            TexelFormat::Rgba32Float => "rgba32f",
        },
        translation: (0.5 * (min + max)).to_array(),
        rotation: [0.0, 0.0, 0.0, 1.0],
        scale: size.to_array(),
        intensity,
        units: "irradiance / pi in the bake's radiance units (cd/m^2 for Bevy), times 1 / intensity",
        mode: args.mode.to_string(),
        mean_irradiance,
        fit_rms_per_voxel: ErrorStats::of(fit_errors),
        fit_error: ErrorStats::of(fit),
        resample_error: ErrorStats::of(resample),
        total_error: ErrorStats::of(total),
        runtime_lights: volume.file().metadata().runtime_lights.clone(),
    };
    write_file(&args.output, &ktx2)?;
    let json_path = args.output.with_extension("json");
    write_file(
        &json_path,
        format!("{}\n", serde_json::to_string_pretty(&sidecar)?).as_bytes(),
    )?;
    println!(
        "wrote {} ({} x {} x {} voxels, {} bytes) and {}",
        args.output.display(),
        nx,
        ny,
        nz,
        ktx2.len(),
        json_path.display()
    );
    println!(
        "Bevy: Transform::from_translation(Vec3::new({}, {}, {})).with_scale(Vec3::new({}, {}, {})), \
         IrradianceVolume {{ voxels, intensity: {} }}",
        sidecar.translation[0],
        sidecar.translation[1],
        sidecar.translation[2],
        sidecar.scale[0],
        sidecar.scale[1],
        sidecar.scale[2],
        intensity
    );
    for light in &sidecar.runtime_lights {
        if let irv_format::RuntimeLight::Directional {
            direction,
            illuminance,
        } = light
        {
            let lux = luma(Vec3::from_array(*illuminance));
            let colour = Vec3::from_array(*illuminance) / lux.max(1e-12);
            println!(
                "Bevy: the volume leaves out a sun: DirectionalLight {{ illuminance: {lux}, \
                 color: Color::linear_rgb({}, {}, {}), shadows_enabled: true }} with a \
                 Transform looking along ({}, {}, {})",
                colour.x, colour.y, colour.z, direction[0], direction[1], direction[2]
            );
        }
    }
    println!(
        "errors (relative to the mean irradiance): ambient-cube fit mean {:.4} p95 {:.4}; \
         resampling mean {:.4} p95 {:.4}; as Bevy reads it mean {:.4} p95 {:.4}",
        sidecar.fit_error.mean,
        sidecar.fit_error.p95,
        sidecar.resample_error.mean,
        sidecar.resample_error.p95,
        sidecar.total_error.mean,
        sidecar.total_error.p95
    );
    Ok(())
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    crate::bake::write_atomically(path, bytes)
}
