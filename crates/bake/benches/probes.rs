//! Probe noise against bake time (`cargo xtask bench probes`): on every bundled scene,
//! the town too (each with its own settings), and the real Cornell box from `../shared`
//! (the default settings), single probes traced as a bake traces them, scored against
//! `irv reference`'s estimator (`trace_points`, the unbiased path tracer) at many more
//! rays.
//!
//! Points: random in the bake box, kept where the reference saw no back face (where a
//! bake keeps its probes). Per point, on the luminance of each coefficient's error:
//! - L0 error: |ΔL0| / L0_ref;
//! - first-band error: |ΔL1| / max(|L1_ref|, 0.1 · L0_ref), |·| the length of the three
//!   band-1 coefficients (the floor keeps near-isotropic points from dividing by ~0);
//! - L0 bias: the mean of the signed ΔL0 / L0_ref over the points, which noise averages
//!   away and a biased estimator (the cache) does not.
//!
//! The reference's own noise is estimated from a second trace at 1/16 of its rays with
//! another seed: at the 1/√N rate (or faster) its noise is at most a quarter of that
//! trace's error, which is what the table prints as "reference noise".
//!
//! `IRV_PROBES_SCENES=a,b` limits the scenes, `IRV_PROBES_POINTS` the points (32),
//! `IRV_PROBES_REF_RAYS` the reference's rays (262,144), `IRV_PROBES_RAYS=a,b,..` the
//! rays of the rows (the scene's own and ¼, 4 and 16 times that), `IRV_PROBES_WORST=n` lists
//! each row's `n` points of largest first-band error; `IRV_PROBES_CACHE_TEXEL` and
//! `IRV_PROBES_CACHE_RAYS` override the cache's settings, `IRV_PROBES_BOUNCES` the bounces. References are cached
//! under `target/irv/reference/`. Under `cargo test` it makes a smoke run.

#[path = "../tests/common/near_surface.rs"]
mod near_surface;

use std::path::{Path, PathBuf};
use std::time::Instant;

use irv_bake::control::BakeControl;
use irv_bake::place::points::trace_points;
use irv_bake::trace::cpu::CpuBackend;
use irv_bake::trace::integrator::Tracer;
use irv_bake::trace::probe::{CacheSettings, ProbeSettings};
use irv_bake::trace::{Batch, TraceBackend};
use irv_bake::{BakeConfig, Bvh, Scene};
use irv_sh::glam::Vec3;
use near_surface::luma;

/// Bumped when the reference's meaning changes.
const REFERENCE_VERSION: u32 = 1;

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn fnv1a(h: &mut u64, bytes: &[u8]) {
    for &b in bytes {
        *h ^= b as u64;
        *h = h.wrapping_mul(0x0100_0000_01b3);
    }
}

/// L0 and band 1 of a flattened RGB SH (at least 4 coefficients).
fn bands01(c: &[f32]) -> (Vec3, [Vec3; 3]) {
    let v = |k: usize| Vec3::new(c[3 * k], c[3 * k + 1], c[3 * k + 2]);
    (v(0), [v(1), v(2), v(3)])
}

/// (L0 error, first-band error) of `c` against `r`, as the module docs define them.
fn errors(c: &[f32], r: &[f32]) -> (f32, f32) {
    let (c0, c1) = bands01(c);
    let (r0, r1) = bands01(r);
    let l0 = luma((c0 - r0).abs()) / luma(r0).max(1e-12);
    let norm = |v: [Vec3; 3]| v.iter().map(|x| luma(*x).powi(2)).sum::<f32>().sqrt();
    let d1 = norm([
        (c1[0] - r1[0]).abs(),
        (c1[1] - r1[1]).abs(),
        (c1[2] - r1[2]).abs(),
    ]);
    let b1 = d1 / norm(r1).max(0.1 * luma(r0)).max(1e-12);
    (l0, b1)
}

/// Mean and max of each of the two errors.
fn summary(e: &[(f32, f32)]) -> [f32; 4] {
    let n = e.len().max(1) as f32;
    let (mut s0, mut m0, mut s1, mut m1) = (0.0, 0.0f32, 0.0, 0.0f32);
    for &(a, b) in e {
        s0 += a;
        s1 += b;
        m0 = m0.max(a);
        m1 = m1.max(b);
    }
    [s0 / n, m0, s1 / n, m1]
}

/// Points, their reference and the check trace's coefficients.
type Traced = (Vec<Vec3>, Vec<Vec<f32>>, Vec<Vec<f32>>);

struct BenchScene {
    name: String,
    gltf: PathBuf,
    config: BakeConfig,
    hash: u64,
}

fn scenes(root: &Path) -> Vec<BenchScene> {
    let mut out = Vec::new();
    let assets = root.join("assets/scenes");
    for name in ["cornell-box", "doorway-room", "open-yard", "town"] {
        let gltf = assets.join(format!("{name}.gltf"));
        let toml = assets.join(format!("{name}.toml"));
        let config = BakeConfig::load(&toml).expect("bundled config");
        let mut hash = 0xcbf2_9ce4_8422_2325u64;
        fnv1a(&mut hash, &std::fs::read(&gltf).unwrap());
        fnv1a(&mut hash, &std::fs::read(&toml).unwrap());
        out.push(BenchScene {
            name: name.into(),
            gltf,
            config,
            hash,
        });
    }
    let shared = root.join("../shared/scenes/cornell-vinc3r/cornellBox-2.80-Eevee-gltf.gltf");
    if shared.exists() {
        let mut hash = 0xcbf2_9ce4_8422_2325u64;
        fnv1a(&mut hash, &std::fs::read(&shared).unwrap());
        out.push(BenchScene {
            name: "cornell-vinc3r".into(),
            gltf: shared,
            config: BakeConfig::parse("", root.to_path_buf()).expect("default config"),
            hash,
        });
    }
    out
}

/// Traces `points` with the reference estimator (what `trace_points` runs, L1) at `rays` rays and
/// `seed`, also returning each point's back-face fraction.
fn reference(
    scene: &Scene,
    bvh: &Bvh,
    probe: &ProbeSettings,
    seed: u64,
    points: &[Vec3],
    rays: u32,
) -> (Vec<Vec<f32>>, Vec<f32>) {
    let tracer = Tracer::new(scene, bvh, &probe.sky, probe.path, seed);
    let mut cpu = CpuBackend::new(&tracer).expect("inputs");
    let ids: Vec<u64> = (0..points.len() as u64).collect();
    let batch = Batch {
        positions: points,
        ids: &ids,
        bands: 2,
        rays,
        stage: "reference",
    };
    let traced = cpu
        .trace(batch, BakeControl::default(), &mut Vec::new())
        .expect("reference traces");
    assert!(
        traced
            .iter()
            .all(|t| t.coeffs.iter().all(|c| c.is_finite()))
    );
    let back = traced.iter().map(|t| t.back_face_fraction).collect();
    (traced.into_iter().map(|t| t.coeffs).collect(), back)
}

fn main() {
    let smoke = !std::env::args().any(|a| a == "--bench");
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let only: Option<Vec<String>> = std::env::var("IRV_PROBES_SCENES")
        .ok()
        .map(|s| s.split(',').map(str::to_owned).collect());
    let points_wanted: usize = if smoke {
        4
    } else {
        env_or("IRV_PROBES_POINTS", 32)
    };
    let ref_rays: u32 = if smoke {
        256
    } else {
        env_or("IRV_PROBES_REF_RAYS", 262_144)
    };
    let rows_rays: Option<Vec<u32>> = std::env::var("IRV_PROBES_RAYS")
        .ok()
        .map(|s| s.split(',').filter_map(|r| r.trim().parse().ok()).collect());
    let worst: usize = env_or("IRV_PROBES_WORST", 0);
    for sc in scenes(&root) {
        if smoke && sc.name != "cornell-box" {
            continue;
        }
        if only.as_ref().is_some_and(|o| !o.contains(&sc.name)) {
            continue;
        }
        let scene = Scene::load(&sc.gltf).expect("scene");
        let bvh = Bvh::build(&scene.triangles);
        let sky = sc.config.sky().expect("sky");
        let mut grid = sc.config.grid_settings(sky);
        grid.probe.path.bounces = env_or("IRV_PROBES_BOUNCES", grid.probe.path.bounces);
        grid.probe.cache.texel = env_or("IRV_PROBES_CACHE_TEXEL", grid.probe.cache.texel);
        grid.probe.cache.rays = env_or("IRV_PROBES_CACHE_RAYS", grid.probe.cache.rays);
        // Probes hold the sun here, to compare with the whole reference: the delta a
        // probe leaves to the renderer is exact either way (`tests/lights.rs`).
        grid.probe.lights.directional = irv_bake::trace::integrator::DirectLight::Baked;
        let probe = &grid.probe;
        let (bounds, _) = sc.config.bake_box(&scene);
        // Candidates, twice as many as wanted; the reference keeps the open ones.
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            state = irv_bake::trace::probe::hash64(state);
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        let candidates: Vec<Vec3> = (0..points_wanted * 2)
            .map(|_| bounds.min + (bounds.max - bounds.min) * Vec3::new(next(), next(), next()))
            .collect();
        let mut h = sc.hash;
        fnv1a(
            &mut h,
            format!(
                "{REFERENCE_VERSION} {points_wanted} {ref_rays} {}",
                grid.probe.path.bounces
            )
            .as_bytes(),
        );
        let cache = (!smoke).then(|| {
            root.join(format!(
                "target/irv/reference/{}-probes-{h:016x}.csv",
                sc.name
            ))
        });
        let cached: Option<Traced> = cache.as_ref().and_then(|c| {
            let text = std::fs::read_to_string(c).ok()?;
            let (mut pts, mut refs, mut checks) = (Vec::new(), Vec::new(), Vec::new());
            for line in text.lines().filter(|l| !l.starts_with('#')) {
                let v: Vec<f32> = line.split(',').map(|x| x.parse().unwrap()).collect();
                pts.push(Vec3::new(v[0], v[1], v[2]));
                refs.push(v[3..15].to_vec());
                checks.push(v[15..27].to_vec());
            }
            Some((pts, refs, checks))
        });
        let t = Instant::now();
        let (points, refs, checks) = cached.unwrap_or_else(|| {
            let (all, back) = reference(&scene, &bvh, probe, 0x0e57, &candidates, ref_rays);
            let keep: Vec<usize> = (0..candidates.len())
                .filter(|&i| back[i] == 0.0)
                .take(points_wanted)
                .collect();
            let points: Vec<Vec3> = keep.iter().map(|&i| candidates[i]).collect();
            let refs: Vec<Vec<f32>> = keep.iter().map(|&i| all[i].clone()).collect();
            let (checks, _) = reference(
                &scene,
                &bvh,
                probe,
                0x5eed,
                &points,
                (ref_rays / 16).max(1),
            );
            if let Some(c) = &cache {
                let mut text = format!(
                    "# irv probes reference v{REFERENCE_VERSION}: {ref_rays} rays, then {} rays (seed 0x5eed)\n# px,py,pz,reference L1 (12),check L1 (12)\n",
                    ref_rays / 16
                );
                for ((p, r), k) in points.iter().zip(&refs).zip(&checks) {
                    let nums: Vec<String> = [p.x, p.y, p.z]
                        .iter()
                        .chain(r)
                        .chain(k)
                        .map(|x| format!("{x:e}"))
                        .collect();
                    text.push_str(&nums.join(","));
                    text.push('\n');
                }
                std::fs::create_dir_all(c.parent().unwrap()).unwrap();
                std::fs::write(c, text).unwrap();
            }
            (points, refs, checks)
        });
        let check_err: Vec<(f32, f32)> = checks
            .iter()
            .zip(&refs)
            .map(|(c, r)| errors(c, r))
            .collect();
        let noise = summary(&check_err).map(|x| x / 4.0);
        println!(
            "\n{} ({} points, reference {ref_rays} rays, {:.1} s): reference noise at most L0 {:.2} % mean / {:.2} % max, band 1 {:.2} % / {:.2} %",
            sc.name,
            points.len(),
            t.elapsed().as_secs_f64(),
            noise[0] * 100.0,
            noise[1] * 100.0,
            noise[2] * 100.0,
            noise[3] * 100.0
        );
        println!(
            "| estimator | rays | ms / probe | L0 mean % | L0 max % | L0 bias % | band 1 mean % | band 1 max % |"
        );
        println!("|---|---:|---:|---:|---:|---:|---:|---:|");
        let own = probe.rays;
        let rays_list = rows_rays.clone().unwrap_or(if smoke {
            vec![16]
        } else {
            vec![own / 4, own, own * 4, own * 16]
        });
        let lights_only = ProbeSettings {
            cache: CacheSettings {
                enabled: false,
                ..probe.cache
            },
            ..probe.clone()
        };
        let t = Instant::now();
        let cached = probe
            .bake_tracer(&scene, &bvh, grid.spacing, BakeControl::default())
            .expect("cache solves");
        if let Some(c) = cached.cache() {
            let s = c.stats();
            println!(
                "cache: {} records ({} unusable), texel {:.3} m, {} rays each, {} bounces, {:.2} M rays, {:.2} s",
                s.records,
                s.unusable,
                s.texel,
                s.rays_per_record,
                s.passes,
                s.rays as f64 * 1e-6,
                t.elapsed().as_secs_f64()
            );
        }
        let estimators = [
            ("paths", probe.tracer(&scene, &bvh)),
            (
                "paths + lights",
                lights_only
                    .bake_tracer(&scene, &bvh, grid.spacing, BakeControl::default())
                    .expect("no cache"),
            ),
            ("cache + lights", cached),
        ];
        for (name, tracer) in &estimators {
            let mut cpu = CpuBackend::new(tracer).expect("inputs");
            for &rays in &rays_list {
                let t = Instant::now();
                let got = trace_points(&mut cpu, &points, 2, rays, BakeControl::default())
                    .expect("finite");
                let ms = t.elapsed().as_secs_f64() * 1e3 / points.len().max(1) as f64;
                let e: Vec<(f32, f32)> = got.iter().zip(&refs).map(|(c, r)| errors(c, r)).collect();
                let s = summary(&e);
                let bias = got
                    .iter()
                    .zip(&refs)
                    .map(|(c, r)| {
                        let (c0, r0) = (luma(bands01(c).0), luma(bands01(r).0));
                        (c0 - r0) / r0.max(1e-12)
                    })
                    .sum::<f32>()
                    / e.len().max(1) as f32;
                if worst > 0 {
                    let mut order: Vec<usize> = (0..e.len()).collect();
                    order.sort_by(|&a, &b| e[b].1.total_cmp(&e[a].1));
                    for &i in order.iter().take(worst) {
                        eprintln!(
                            "  {name} {rays}: point {i} {} L0 {:.2} % band 1 {:.2} % (ref L0 {:.4}, got {:.4})",
                            points[i],
                            e[i].0 * 100.0,
                            e[i].1 * 100.0,
                            luma(bands01(&refs[i]).0),
                            luma(bands01(&got[i]).0)
                        );
                    }
                }
                println!(
                    "| {name} | {rays} | {ms:.2} | {:.2} | {:.2} | {:+.2} | {:.2} | {:.2} |",
                    s[0] * 100.0,
                    s[1] * 100.0,
                    bias * 100.0,
                    s[2] * 100.0,
                    s[3] * 100.0
                );
            }
        }
    }
}
