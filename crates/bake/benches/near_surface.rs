//! Accuracy where objects go (`cargo xtask bench near`): for every bundled scene and a
//! double-sided variant of the doorway room, a bake with the scene's own settings and
//! (but the town) one with the defaults, read at points 0.05–0.3 m from floors, walls (both sides)
//! and furniture tops and in open space, against `irv reference`'s estimator
//! (`trace_points`) at `IRV_NEAR_RAYS` rays (65,536 by default).
//!
//! Besides the runtime's modes as they are, it reads each volume with candidate
//! visibility schemes applied to the trilinear stencil, to choose one by measurement:
//! - `oracle`: every stencil sample whose segment to the point crosses a surface is
//!   dropped (exact segment tests at query time, the best any scheme can do with these
//!   samples);
//! - `lattice S`: per leaf that contains geometry, a lattice of `(S+1)³` points each
//!   with a bit per corner (its segment to the corner is clear), the bits interpolated
//!   trilinearly at the point, a corner's weight scaled by its visibility (links are
//!   tested exactly, as in `oracle`).
//!
//! Segments end where each sample was traced (a relocated one where it was moved), as
//! the stored lattices' do.
//!
//! Prints one table per scene: mean / max error and energy ratio per group, and the
//! sweep's RMS measure near surfaces and in open space; its last row traces the bake's
//! estimator at each point itself (`IRV_NEAR_POINT_RAYS` rays, the bake's by default),
//! what the volume would read with no interpolation.
//! `IRV_NEAR_SCENES=a,b` limits the scenes, `IRV_NEAR_POINTS` sets the points per group
//! (24), `IRV_NEAR_BAKE_RAYS` the bakes' rays per probe (to tell leaks from noise),
//! `IRV_NEAR_WORST=n` lists each group's `n` points read furthest from the reference,
//! `IRV_NEAR_DEFAULT=FILE` bakes the settings in `FILE` (a bake config) in place of the
//! defaults, under each scene's sky, lights and bake box (to weigh new defaults).
//! Under `cargo test` (no `--bench` argument) it makes a smoke run: one scene, few rays.

#[path = "../tests/common/near_surface.rs"]
mod near_surface;

use std::collections::HashMap;
use std::path::Path;
use std::time::Instant;

use irv_bake::control::BakeControl;
use irv_bake::trace::integrator::Tracer;
use irv_bake::{BakeConfig, Bvh, Scene};
use irv_format::AlignedBytes;
use irv_runtime::{MAX_STENCIL, Mode, Volume};
use irv_sh::ShRgbL2;
use irv_sh::glam::Vec3;
use near_surface::{Group, GroupScore, NearPoint};

/// Error floor: a fraction of the mean irradiance over every point.
const FLOOR: f32 = 0.05;

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// A way of reading a volume at a point.
#[derive(Clone, Copy, PartialEq)]
enum Read {
    Plain(Mode),
    Oracle,
    Lattice(u32),
}

impl Read {
    fn name(self) -> String {
        match self {
            Read::Plain(m) => m.name().to_owned(),
            Read::Oracle => "trilinear + oracle".into(),
            Read::Lattice(s) => format!("trilinear + lattice {s}"),
        }
    }
}

/// Whether the segment from `a` to `b` crosses a surface.
fn blocked(bvh: &Bvh, a: Vec3, b: Vec3) -> bool {
    let d = b - a;
    let len = d.length();
    len > 1e-4 && bvh.any_hit(a, d / len, len - 1e-4)
}

/// Where sample `s` was traced: its relocated point if it was moved, else its position.
fn traced_at(moved: &HashMap<u32, Vec3>, positions: &[[f32; 3]], s: u32) -> Vec3 {
    moved
        .get(&s)
        .copied()
        .unwrap_or_else(|| Vec3::from_array(positions[s as usize]))
}

struct Reader<'v> {
    vol: Volume<'v>,
    bvh: &'v Bvh,
    /// Where each relocated sample was traced (the bake's `traced_at`): segments go
    /// there, as the stored lattices' do, since that is the light its value holds.
    traced_at: &'v HashMap<u32, Vec3>,
    /// Per leaf node and lattice size: the lattice's corner bits.
    lattices: HashMap<(u32, u32), Vec<u8>>,
}

impl Reader<'_> {
    /// Where sample `s`'s light was traced.
    fn traced(&self, s: u32) -> Vec3 {
        traced_at(self.traced_at, self.vol.file().positions(), s)
    }

    fn read(&mut self, p: Vec3, how: Read) -> ShRgbL2 {
        match how {
            Read::Plain(mode) => self.vol.sample::<9>(p, mode),
            Read::Oracle | Read::Lattice(_) => {
                let mut st = self.vol.stencil(p, Mode::Trilinear);
                let leaf = self.vol.locate(p);
                let corner_visibility = match how {
                    Read::Lattice(s) => self.lattice_visibility(leaf, s),
                    _ => None,
                };
                let mut visible = 0.0f32;
                let mut any = false;
                for j in 0..st.len {
                    if st.weights[j] == 0.0 {
                        continue;
                    }
                    let q = self.traced(st.samples[j]);
                    let v = match (&corner_visibility, j < 8) {
                        (Some(c), true) => c[j],
                        (None, true) if matches!(how, Read::Lattice(_)) => 1.0,
                        _ => {
                            if blocked(self.bvh, p, q) {
                                0.0
                            } else {
                                1.0
                            }
                        }
                    };
                    st.weights[j] *= v;
                    visible += st.weights[j];
                    any |= v > 0.0;
                }
                if any && visible.abs() > 1e-6 {
                    for w in &mut st.weights[..st.len] {
                        *w /= visible;
                    }
                    self.vol.apply::<9, MAX_STENCIL>(&st)
                } else {
                    self.vol.sample::<9>(p, Mode::Trilinear)
                }
            }
        }
    }

    /// The eight corners' visibility at the leaf's point from its lattice, or `None`
    /// where the leaf holds no geometry.
    fn lattice_visibility(&mut self, leaf: irv_runtime::Leaf, s: u32) -> Option<[f32; 8]> {
        let node = self.vol.file().nodes()[leaf.node as usize];
        // The exact box test (grid files do not set the node's geometry flag).
        if !self.bvh.overlaps_box(leaf.min, leaf.min + leaf.size) {
            return None;
        }
        let positions = self.vol.file().positions();
        let (bvh, moved) = (self.bvh, self.traced_at);
        let bits = self.lattices.entry((leaf.node, s)).or_insert_with(|| {
            let n = s + 1;
            let mut bits = Vec::with_capacity((n * n * n) as usize);
            for k in 0..n {
                for j in 0..n {
                    for i in 0..n {
                        let at = leaf.min
                            + leaf.size * Vec3::new(i as f32, j as f32, k as f32) / s as f32;
                        let mut b = 0u8;
                        for (c, &sample) in node.corners.iter().enumerate() {
                            if !blocked(bvh, at, traced_at(moved, positions, sample)) {
                                b |= 1 << c;
                            }
                        }
                        bits.push(b);
                    }
                }
            }
            bits
        });
        let n = s + 1;
        let g = leaf.local * s as f32;
        let base = g.floor().min(Vec3::splat((s - 1) as f32));
        let f = g - base;
        let (i0, j0, k0) = (base.x as u32, base.y as u32, base.z as u32);
        let mut v = [0.0f32; 8];
        for dz in 0..2 {
            for dy in 0..2 {
                for dx in 0..2 {
                    let w = (if dx == 1 { f.x } else { 1.0 - f.x })
                        * (if dy == 1 { f.y } else { 1.0 - f.y })
                        * (if dz == 1 { f.z } else { 1.0 - f.z });
                    let b = bits[((k0 + dz) * n * n + (j0 + dy) * n + i0 + dx) as usize];
                    for (c, v) in v.iter_mut().enumerate() {
                        if b >> c & 1 == 1 {
                            *v += w;
                        }
                    }
                }
            }
        }
        Some(v)
    }
}

/// What lattices of each size would take in the file: every leaf that contains
/// geometry, a byte per lattice point, and how many of those bytes say "every corner
/// visible".
fn lattice_sizes(vol: &Volume<'_>, bvh: &Bvh, moved: &HashMap<u32, Vec3>) {
    let file = vol.file();
    let samples = file.positions().len();
    let r = file.record();
    let root_min = Vec3::from_array(r.bounds_min);
    let root = (Vec3::from_array(r.bounds_max) - root_min)
        / Vec3::new(
            r.root_dims[0] as f32,
            r.root_dims[1] as f32,
            r.root_dims[2] as f32,
        );
    // Leaf boxes by descending from the roots.
    let nodes = file.nodes();
    let mut leaves = Vec::new();
    let mut stack: Vec<(u32, Vec3, Vec3)> = Vec::new();
    for z in 0..r.root_dims[2] {
        for y in 0..r.root_dims[1] {
            for x in 0..r.root_dims[0] {
                let i = x + r.root_dims[0] * (y + r.root_dims[1] * z);
                let min = root_min + root * Vec3::new(x as f32, y as f32, z as f32);
                stack.push((i, min, root));
            }
        }
    }
    while let Some((i, min, size)) = stack.pop() {
        let n = &nodes[i as usize];
        if n.first_child == irv_format::layout::NO_CHILD {
            leaves.push((i, min, size));
            continue;
        }
        let half = size * 0.5;
        for o in 0..8u32 {
            let off = Vec3::new((o & 1) as f32, (o >> 1 & 1) as f32, (o >> 2 & 1) as f32);
            stack.push((n.first_child + o, min + off * half, half));
        }
    }
    let with_geometry: Vec<_> = leaves
        .iter()
        .filter(|(_, min, size)| bvh.overlaps_box(*min, *min + *size))
        .collect();
    let positions = file.positions();
    let mut line = format!(
        "{} leaves, {} with geometry ({:.0} %), {samples} samples;",
        leaves.len(),
        with_geometry.len(),
        100.0 * with_geometry.len() as f64 / leaves.len().max(1) as f64
    );
    for s in [2u32, 3, 4, 8] {
        let n = s + 1;
        let (mut all, mut full, mut packed) = (0usize, 0usize, 0usize);
        for (i, min, size) in &with_geometry {
            let corners = nodes[*i as usize].corners;
            let mut bytes = Vec::new();
            for k in 0..n {
                for j in 0..n {
                    for i in 0..n {
                        let at = *min + *size * Vec3::new(i as f32, j as f32, k as f32) / s as f32;
                        let mut b = 0u8;
                        for (c, &sample) in corners.iter().enumerate() {
                            if !blocked(bvh, at, traced_at(moved, positions, sample)) {
                                b |= 1 << c;
                            }
                        }
                        bytes.push(b);
                    }
                }
            }
            all += bytes.len();
            full += bytes.iter().filter(|&&b| b == 0xff).count();
            // A palette of the leaf's distinct bytes and an index per lattice point of
            // 0, 1, 2, 4 or 8 bits, plus a 4-byte offset and a length byte.
            let mut palette = bytes.clone();
            palette.sort_unstable();
            palette.dedup();
            let bits = match palette.len() {
                1 => 0,
                2 => 1,
                3..=4 => 2,
                5..=16 => 4,
                _ => 8,
            };
            packed += 5 + palette.len() + (bytes.len() * bits).div_ceil(8);
        }
        line += &format!(
            " lattice {s}: {:.1} B/sample raw, {:.1} paletted ({:.0} % all-visible);",
            all as f64 / samples as f64,
            packed as f64 / samples as f64,
            100.0 * full as f64 / all.max(1) as f64
        );
    }
    println!("{line}\n");
}

/// Median nanoseconds per trilinear L2 query at 65,536 random points of the box, over
/// five rounds.
fn query_ns(vol: &Volume<'_>, min: Vec3, max: Vec3) -> f64 {
    let mut state = 0x51ce_u64;
    let mut next = move || {
        state = irv_bake::trace::integrator::hash64(state);
        (state >> 40) as f32 / (1u64 << 24) as f32
    };
    let points: Vec<Vec3> = (0..65_536)
        .map(|_| min + Vec3::new(next(), next(), next()) * (max - min))
        .collect();
    let mut rounds: Vec<f64> = (0..5)
        .map(|_| {
            let t = Instant::now();
            let mut acc = 0.0f32;
            for p in &points {
                acc += vol.sample::<9>(*p, Mode::Trilinear).coeffs[0].x;
            }
            std::hint::black_box(acc);
            t.elapsed().as_secs_f64() * 1e9 / points.len() as f64
        })
        .collect();
    rounds.sort_by(f64::total_cmp);
    rounds[2]
}

/// The `n` points of each group whose mean luminance read is furthest above or below
/// the reference's (`IRV_NEAR_WORST=n`): where a group's error comes from.
fn print_worst(points: &[NearPoint], reference: &[[Vec3; 6]], read: &[[Vec3; 6]], n: usize) {
    let luma = |e: &[Vec3; 6]| e.iter().copied().map(near_surface::luma).sum::<f32>() / 6.0;
    for g in Group::ALL {
        let mut at: Vec<(f32, usize)> = (0..points.len())
            .filter(|&k| points[k].group == g)
            .map(|k| (luma(&read[k]) / luma(&reference[k]).max(1e-6), k))
            .collect();
        at.sort_by(|a, b| (b.0.ln().abs()).total_cmp(&a.0.ln().abs()));
        for &(ratio, k) in at.iter().take(n) {
            println!(
                "  worst {}: {:.3} m from its surface at {:.3}: reads {ratio:.2} x the reference ({:.4})",
                g.name(),
                points[k].distance,
                points[k].p,
                luma(&reference[k])
            );
        }
    }
}

fn print_scores(label: &str, scores: &[(Group, GroupScore)]) {
    let cells: Vec<String> = scores
        .iter()
        .map(|(g, s)| {
            format!(
                "{} {:.0}/{:.0} % ×{:.2}",
                g.name(),
                100.0 * s.mean_error,
                100.0 * s.max_error,
                s.energy_ratio
            )
        })
        .collect();
    // The sweep's measure: RMS over (point, axis normal) pairs, near surfaces and in
    // open space.
    let (mut near, mut n) = (0.0f64, 0usize);
    let mut open = 0.0f32;
    for (g, s) in scores {
        if *g == Group::Open {
            open = s.pair_rms;
        } else {
            near += s.points as f64 * (s.pair_rms as f64).powi(2);
            n += s.points;
        }
    }
    let near = (near / n.max(1) as f64).sqrt();
    println!(
        "| {label} | {} | rms near {near:.4} / open {open:.4} |",
        cells.join(" | ")
    );
}

fn main() {
    let smoke = !std::env::args().any(|a| a == "--bench");
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let rays: u32 = env_or("IRV_NEAR_RAYS", if smoke { 256 } else { 65_536 });
    let per_group: usize = env_or("IRV_NEAR_POINTS", if smoke { 4 } else { 24 });
    let worst: usize = env_or("IRV_NEAR_WORST", 0);
    let wanted: Option<Vec<String>> = std::env::var("IRV_NEAR_SCENES")
        .ok()
        .map(|s| s.split(',').map(str::to_owned).collect());
    // (scene, double-sided, baked with the defaults too): the town's 260 m at the
    // defaults' 0.25 m would be tens of millions of samples.
    let scenes: &[(&str, bool, bool)] = if smoke {
        &[("doorway-room", true, true)]
    } else {
        &[
            ("cornell-box", false, true),
            ("doorway-room", false, true),
            ("doorway-room", true, true),
            ("open-yard", false, true),
            ("town", false, false),
        ]
    };
    for &(name, double_sided, with_defaults) in scenes {
        if wanted
            .as_ref()
            .is_some_and(|w| !w.iter().any(|x| x == name))
        {
            continue;
        }
        let label = if double_sided {
            format!("{name} (double-sided)")
        } else {
            name.to_owned()
        };
        let dir = root.join("assets/scenes");
        let mut scene = Scene::load(&dir.join(format!("{name}.gltf"))).expect("bundled scene");
        if double_sided {
            for m in &mut scene.materials {
                m.double_sided = true;
            }
        }
        let own = BakeConfig::load(&dir.join(format!("{name}.toml"))).expect("scene config");
        let bvh = Bvh::build(&scene.triangles);
        let sky = own.sky().expect("sky");
        let probe = own.grid_settings(sky).probe;
        let tracer = Tracer::new(&scene, &bvh, &probe.sky, probe.path, 0x0e57);
        let (bounds, _) = own.bake_box(&scene);
        let t = Instant::now();
        let mut points = near_surface::near_surface_points(
            &scene, &bvh, &tracer, bounds.min, bounds.max, per_group, 7,
        );
        points.extend(near_surface::open_space_points(
            &bvh, &tracer, bounds.min, bounds.max, per_group, 11,
        ));
        let reference = near_surface::reference(&tracer, &points, rays);
        near_surface::assign_sides(&mut points, &reference);
        println!(
            "\n### {label}: {} points, reference {rays} rays ({:.0} s)\n",
            points.len(),
            t.elapsed().as_secs_f64()
        );
        // The defaults, or the candidate settings `IRV_NEAR_DEFAULT` names, under the
        // scene's sky, lights and bake box.
        let (label, base) = match std::env::var("IRV_NEAR_DEFAULT") {
            Ok(path) => (
                "IRV_NEAR_DEFAULT",
                BakeConfig::load(Path::new(&path)).expect("config"),
            ),
            Err(_) => ("defaults", BakeConfig::default()),
        };
        let mut default = BakeConfig {
            sky: own.sky.clone(),
            lights: own.lights,
            base_dir: own.base_dir.clone(),
            bake_box: own.bake_box,
            ..base
        };
        if smoke {
            default.probes.rays = 64;
        }
        let mut configs = vec![("scene settings", own.clone())];
        if with_defaults {
            configs.push((label, default));
        }
        for (what, mut config) in configs {
            if smoke {
                // Code paths, not accuracy: one level of 0.25 m cells at the finest.
                config.probes.rays = 64;
                config.grid.spacing = config.grid.spacing.max(0.25);
                config.octree.max_level = config.octree.max_level.min(1);
            }
            // The candidates are read from the bake without its own lattices; a tiled
            // config (the town) is baked as one volume, as the sweep bakes it.
            config.validity.visibility = false;
            config.tiles = None;
            // Separating leaks from Monte Carlo noise: the same bakes with more rays.
            if let Some(rays) = std::env::var("IRV_NEAR_BAKE_RAYS")
                .ok()
                .and_then(|r| r.parse().ok())
            {
                config.probes.rays = rays;
            }
            let t = Instant::now();
            let bake = irv_bake::bake(&config, &scene, BakeControl::default()).expect("bakes");
            let g = bake.grid();
            println!(
                "{what}: {} samples, {} relocated, {} dilated, {} invalid, {:.0} s\n",
                g.volume.positions.len(),
                g.relocated,
                g.dilated,
                g.invalid,
                t.elapsed().as_secs_f64()
            );
            // What the renderer adds: the direct light of the lights the probes leave to it,
            // with exact shadows (a shadow ray per point).
            let direct_tracer = Tracer::new(&scene, &bvh, &probe.sky, probe.path, 0x0e57)
                .with_lights(config.lights);
            let direct = near_surface::runtime_direct(&direct_tracer, &points);
            let with_direct =
                |i: usize, sh: ShRgbL2| near_surface::axis_irradiance(&(sh + direct[i]));
            let bytes = AlignedBytes::copy_from(&irv_format::to_bytes(bake.volume()).unwrap());
            let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
            let mut reader = Reader {
                vol,
                bvh: &bvh,
                traced_at: &g.traced_at,
                lattices: HashMap::new(),
            };
            println!("| read | groups: mean/max error, energy ratio |\n|---|---|");
            for how in [
                Read::Plain(Mode::Nearest),
                Read::Plain(Mode::Trilinear),
                Read::Oracle,
                Read::Lattice(2),
                Read::Lattice(3),
                Read::Lattice(4),
                Read::Lattice(8),
            ] {
                let read: Vec<[Vec3; 6]> = points
                    .iter()
                    .enumerate()
                    .map(|(i, p)| with_direct(i, reader.read(p.p, how)))
                    .collect();
                let scores = near_surface::score(&points, &reference, &read, FLOOR);
                print_scores(&how.name(), &scores);
            }
            // The same bake storing its lattices (`validity.visibility`), read as a game
            // reads it.
            let mut stored = config.clone();
            stored.validity.visibility = true;
            let bake = irv_bake::bake(&stored, &scene, BakeControl::default()).expect("bakes");
            let bytes_with = AlignedBytes::copy_from(&irv_format::to_bytes(bake.volume()).unwrap());
            let vol = Volume::from_bytes(bytes_with.as_bytes()).unwrap();
            for mode in [Mode::Trilinear, Mode::Taylor, Mode::Tricubic] {
                let read: Vec<[Vec3; 6]> = points
                    .iter()
                    .enumerate()
                    .map(|(i, p)| with_direct(i, vol.sample::<9>(p.p, mode)))
                    .collect();
                let scores = near_surface::score(&points, &reference, &read, FLOOR);
                print_scores(&format!("{}, stored lattice", mode.name()), &scores);
                if worst > 0 && mode == Mode::Trilinear {
                    print_worst(&points, &reference, &read, worst);
                }
            }
            // The bake's estimator traced at each point itself: what the volume would
            // read with no interpolation (its probes' noise and the cache's bias).
            let settings = config.grid_settings(config.sky().expect("sky"));
            let estimator = settings
                .probe
                .bake_tracer(&scene, &bvh, settings.spacing, BakeControl::default())
                .expect("the bake's tracer");
            let point_rays = env_or("IRV_NEAR_POINT_RAYS", settings.probe.rays);
            let read: Vec<[Vec3; 6]> = points
                .iter()
                .enumerate()
                .map(|(i, p)| {
                    let sh = estimator.trace_probe::<9>(p.p, i as u64, point_rays).sh;
                    with_direct(i, ShRgbL2 { coeffs: sh.coeffs })
                })
                .collect();
            let scores = near_surface::score(&points, &reference, &read, FLOOR);
            print_scores(&format!("probe at the point, {point_rays} rays"), &scores);
            let (plain_ns, stored_ns) = (
                query_ns(&reader.vol, bounds.min, bounds.max),
                query_ns(&vol, bounds.min, bounds.max),
            );
            println!(
                "\ntrilinear query at random points of the box: {plain_ns:.1} ns without the lattices, {stored_ns:.1} ns with ({:.2}x)",
                stored_ns / plain_ns
            );
            println!(
                "stored lattice: {} bytes against {} without ({:+.1} bytes a sample)\n",
                bytes_with.as_bytes().len(),
                bytes.as_bytes().len(),
                (bytes_with.as_bytes().len() as f64 - bytes.as_bytes().len() as f64)
                    / bake.volume().positions.len() as f64
            );
            lattice_sizes(&reader.vol, &bvh, &g.traced_at);
        }
        let _: &[NearPoint] = &points;
    }
}
