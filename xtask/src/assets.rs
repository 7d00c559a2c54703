//! Procedural assets the project makes itself (nothing in `assets/` is copied from
//! elsewhere). `cargo xtask assets` rewrites them; `--check` (run by `cargo xtask test`)
//! fails when a committed file differs from what the generator makes now.

use std::path::Path;

use anyhow::{Context, Result, bail};

use crate::scenes;

/// Width and height of the bundled sky (equirectangular, 2:1).
const SKY_SIZE: (u32, u32) = (256, 128);

/// The bake settings that go with each scene (`assets/scenes/NAME.toml`).
const CORNELL_TOML: &str = "\
# The Cornell box: a closed interior lit by its ceiling light (no sky). An adaptive
# octree, 0.125 m at its finest: fine around the blocks and their shadows, coarse in the
# air above them (`cargo xtask bench sweep`: the finest grid's error within 1.1x at
# under a quarter of its samples). Next to surfaces, where objects stand, a tighter
# tolerance: the lamp's shadow edges on the floor cross its cells.
[grid]
spacing = 0.125

[octree]
max_level = 3
tolerance = 0.6
surface_tolerance = 0.4
# The error tests at an eighth of the rays; the kept samples are traced again at 2048.
test_rays = 256

[probes]
rays = 2048
bounces = 4

[cache]
# Records 0.125 m apart (1 x the spacing), as at the 0.25 m layout's default.
texel = 1.0
";

const DOORWAY_TOML: &str = "\
# The doorway room: sunlight (a KHR directional light in the scene) and a blue sky
# outside; the interior is lit through the doorway only. The sun's direct light is the
# renderer's (the [lights] default), its bounces are baked. An adaptive octree, 0.125 m
# at its finest: fine at the threshold, the walls and the furniture, where objects
# stand, coarse in the open air (`cargo xtask bench sweep`: near surfaces within 1.5x
# the open-space error, and within 1.1x the finest grid's error at 4x fewer samples).
[grid]
spacing = 0.125

[octree]
max_level = 4
tolerance = 0.2

[probes]
rays = 2048
bounces = 3

[sky]
color = [3000.0, 4500.0, 7000.0]

[cache]
# Records 0.125 m apart (1 x the spacing), as at the 0.25 m layout's default: finer
# records cost time for no gain in the sweep.
texel = 1.0
";

const YARD_TOML: &str = "\
# The open yard: sun (in the scene) and the bundled sky map, mostly empty space, which
# the adaptive octree leaves coarse. Root cells of 8 m, 0.0625 m at the finest: the
# finest levels are reached next to the walls and the crates, where objects stand and
# the light changes within a few centimetres (`cargo xtask bench sweep`'s near-surface
# columns; at 0.125 m they read twice the open-space error).
[grid]
spacing = 0.0625

[octree]
max_level = 7
# In the open: 0.4 reads the same error with half as many samples again (the sweep's
# tolerance rows).
tolerance = 0.8
# Beside the walls and crates each cell's own error, not its share of the 40 m of air.
surface_tolerance = 0.05

[probes]
rays = 512
bounces = 2
# The probes in the wall's shadow and beside the crates, whose own noise is largest
# next to their light, traced again at 4x the rays (about one in seven).
noise_target = 0.08

[sky]
map = \"../env/sky.hdr\"
intensity = 300.0

[cache]
# Records 0.125 m apart (2 x the spacing): the sky and the sun vary slowly on the
# floor, and finer records only cost time; coarser ones read worse at the crates' tops
# (the sweep's \"cache texel\" rows, `cargo xtask bench sweep`).
texel = 2.0
";

const TOWN_TOML: &str = "\
# The town: 260 m of streets and 50 buildings with interiors under sun and sky, baked
# in tiles (irv bake assets/scenes/town.gltf --config assets/scenes/town.toml -o
# DIR/town.irvset; --prepare, --shard I/N and --merge split it, docs/bake.md). An
# octree of 8 m root cells, 1 m at its finest: fine indoors and at the walls, coarse in
# the open streets.
[grid]
spacing = 1.0

[octree]
max_level = 3
tolerance = 0.3

[probes]
rays = 256
bounces = 2

[sky]
map = \"../env/sky.hdr\"
intensity = 300.0

[cache]
# Records 2 m apart: the town's floors and facades are large and evenly lit.
texel = 2.0

[tiles]
size = 64.0
";

/// Every generated file: path relative to the root, contents.
fn files() -> Result<Vec<(&'static str, Vec<u8>)>> {
    Ok(vec![
        ("assets/env/sky.hdr", sky_hdr()?),
        (
            "assets/scenes/cornell-box.gltf",
            scenes::cornell_box().into_bytes(),
        ),
        (
            "assets/scenes/cornell-box.toml",
            CORNELL_TOML.as_bytes().to_vec(),
        ),
        (
            "assets/scenes/doorway-room.gltf",
            scenes::doorway_room().into_bytes(),
        ),
        (
            "assets/scenes/doorway-room.toml",
            DOORWAY_TOML.as_bytes().to_vec(),
        ),
        (
            "assets/scenes/open-yard.gltf",
            scenes::open_yard().into_bytes(),
        ),
        (
            "assets/scenes/open-yard.toml",
            YARD_TOML.as_bytes().to_vec(),
        ),
        ("assets/scenes/town.gltf", scenes::town().into_bytes()),
        ("assets/scenes/town.toml", TOWN_TOML.as_bytes().to_vec()),
        ("assets/objects/bowl.gltf", scenes::bowl().into_bytes()),
    ])
}

pub(crate) fn run(root: &Path, check: bool) -> Result<()> {
    for (rel, bytes) in files()? {
        let path = root.join(rel);
        if check {
            let current =
                std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
            if current != bytes {
                bail!(
                    "{} is stale: run `cargo xtask assets` and commit the result",
                    path.display()
                );
            }
            continue;
        }
        std::fs::create_dir_all(path.parent().expect("has a parent"))?;
        std::fs::write(&path, &bytes).with_context(|| format!("writing {}", path.display()))?;
        eprintln!("xtask: wrote {}", path.display());
    }
    if check {
        eprintln!("xtask: assets are current");
    }
    Ok(())
}

/// A clear-sky environment in linear radiance units (W·sr⁻¹·m⁻² up to an overall scale):
/// a zenith-to-horizon blue gradient, a warm ground, and a sun disc of 0.53° diameter at
/// 35° elevation whose radiance is 20 000× the zenith's, so the sun dominates irradiance
/// as it does outdoors and the projection must cope with a tiny, very bright source.
/// The equirectangular layout is irv's (image centre looks along -Z, +Y up).
fn sky_hdr() -> Result<Vec<u8>> {
    let (w, h) = SKY_SIZE;
    let sun_el = 35f64.to_radians();
    let sun_az = 40f64.to_radians();
    let sun = [
        sun_el.cos() * sun_az.sin(),
        sun_el.sin(),
        -sun_el.cos() * sun_az.cos(),
    ];
    // At 256x128 a texel spans ~1.4°, wider than the sun: spread the sun's power over the
    // texels within 1° so it stays visible; power, not size, is what irradiance sees.
    let sun_radius = 1.0f64.to_radians();
    let mut pixels = Vec::with_capacity((w * h) as usize);
    for j in 0..h {
        for i in 0..w {
            let theta = std::f64::consts::PI * (j as f64 + 0.5) / h as f64;
            let phi = 2.0 * std::f64::consts::PI * ((i as f64 + 0.5) / w as f64 - 0.5);
            let d = [
                theta.sin() * phi.sin(),
                theta.cos(),
                -theta.sin() * phi.cos(),
            ];
            let up = d[1];
            let mut c = if up >= 0.0 {
                let t = up.powf(0.5);
                [0.9 - 0.6 * t, 1.0 - 0.45 * t, 1.2 - 0.1 * t]
            } else {
                [0.25, 0.2, 0.15]
            };
            let cos_sun = d[0] * sun[0] + d[1] * sun[1] + d[2] * sun[2];
            if cos_sun.acos() < sun_radius {
                // 0.53° sun at 20 000× zenith radiance, spread over the 1° disc.
                let spread = (0.265f64.to_radians() / sun_radius).powi(2);
                let s = 20_000.0 * spread;
                c = [c[0] + s, c[1] + 0.95 * s, c[2] + 0.85 * s];
            }
            pixels.push(image::Rgb([c[0] as f32, c[1] as f32, c[2] as f32]));
        }
    }
    let mut out = Vec::new();
    image::codecs::hdr::HdrEncoder::new(&mut out)
        .encode(&pixels, w as usize, h as usize)
        .context("encoding the sky")?;
    Ok(out)
}
