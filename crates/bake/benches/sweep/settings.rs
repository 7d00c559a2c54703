//! What the sweep varies: the settings baked for a scene, one thing at a time around its
//! own (the module docs of `sweep.rs` list the families).

use irv_bake::place::grid::GridSettings;
use irv_bake::place::octree::{MAX_SAMPLES, OctreeSettings};
use irv_format::Encoding;

use crate::{GRID_SAMPLES, encoding_name};

/// One bake's settings.
#[derive(Clone)]
pub(crate) struct Setting {
    pub(crate) sweep: &'static str,
    pub(crate) label: String,
    pub(crate) grid: GridSettings,
    pub(crate) octree: Option<OctreeSettings>,
    pub(crate) encoding: Encoding,
    pub(crate) vulkan: bool,
}

/// The settings a scene bakes: its own first, then each family (`smoke`: a few cheap ones).
pub(crate) fn settings_for(
    base_grid: &GridSettings,
    base_octree: &Option<OctreeSettings>,
    bounds: irv_bake::scene::Aabb,
    smoke: bool,
) -> Vec<Setting> {
    let base = Setting {
        sweep: "base",
        label: "scene settings".into(),
        grid: base_grid.clone(),
        octree: base_octree.clone(),
        encoding: Encoding::F32,
        vulkan: false,
    };
    let mut out = vec![base.clone()];
    let with = |sweep: &'static str, label: String, f: &dyn Fn(&mut Setting)| {
        let mut s = base.clone();
        s.sweep = sweep;
        s.label = label;
        f(&mut s);
        s
    };
    let rays: &[u32] = if smoke { &[8] } else { &[64, 256, 1024, 4096] };
    for &r in rays.iter().filter(|&&r| r != base_grid.probe.rays) {
        out.push(with("rays", format!("{r} rays"), &|s| {
            s.grid.probe.rays = r
        }));
    }
    let bounces: &[u32] = if smoke { &[0] } else { &[0, 1, 2, 3, 5] };
    for &b in bounces
        .iter()
        .filter(|&&b| b != base_grid.probe.path.bounces)
    {
        out.push(with("bounces", format!("{b} bounces"), &|s| {
            s.grid.probe.path.bounces = b
        }));
    }
    let bands: &[u8] = if smoke { &[1] } else { &[1, 2, 3, 4, 5, 6, 7] };
    for &b in bands.iter().filter(|&&b| b != base_grid.bands) {
        out.push(with("bands", format!("L{}", b - 1), &|s| s.grid.bands = b));
    }
    let octree_base = base_octree.clone().unwrap_or_default();
    // The scene's own finest spacing and depth (a grid config's rows: one level below
    // roots of twice its spacing); the smoke run: two coarse levels.
    let (finest, levels) = if smoke {
        (2.0, 1)
    } else {
        (
            base_grid.spacing,
            base_octree.as_ref().map_or(1, |o| o.max_level),
        )
    };
    for k in 0..3u8.min(levels + 1) {
        let level = levels - k;
        let spacing = finest * (1 << k) as f32;
        // The same root cells at every spacing: a uniform octree `level` deep, or a grid
        // of that spacing where the octree would hold more samples than it may.
        let root = spacing * (1u32 << level) as f32;
        let samples: f64 = (0..3)
            .map(|a| ((bounds.max[a] - bounds.min[a]) / root).ceil().max(1.0) as f64)
            .map(|cells| cells * (1u32 << level) as f64 + 1.0)
            .product();
        let as_octree = level > 0 && samples <= MAX_SAMPLES as f64;
        let grid_samples: f64 = (0..3)
            .map(|a| ((bounds.max[a] - bounds.min[a]) / spacing).ceil().max(1.0) as f64 + 1.0)
            .product();
        if !as_octree && grid_samples > GRID_SAMPLES as f64 {
            eprintln!(
                "uniform {spacing} m skipped: a grid of {grid_samples:.0} samples, over the {GRID_SAMPLES} a grid row may have"
            );
            continue;
        }
        out.push(with("layout", format!("uniform {spacing} m"), &|s| {
            s.grid.spacing = spacing;
            s.octree = as_octree.then(|| OctreeSettings {
                max_level: level,
                min_level: level,
                ..octree_base.clone()
            });
        }));
    }
    let tolerances: &[f32] = if smoke {
        &[0.2]
    } else {
        &[0.05, 0.1, 0.2, 0.4, 0.6, 0.8]
    };
    for &t in tolerances {
        out.push(with("layout", format!("adaptive tol {t}"), &|s| {
            s.grid.spacing = finest;
            s.octree = Some(OctreeSettings {
                max_level: levels,
                min_level: 0,
                tolerance: t,
                ..octree_base.clone()
            });
        }));
    }
    // One level deeper than the scene's octree, under the same root cells (the cache's
    // records, sized from the spacing, finer with it): what finer samples buy where the
    // tolerances ask for them, mostly near surfaces.
    // And one level coarser, at twice the spacing: the octree to set against the grid
    // of its finest spacing where the scene's own finest grid is too big to bake.
    if !smoke && base_octree.is_some() {
        out.push(with("depth", "one level deeper".into(), &|s| {
            s.grid.spacing = finest * 0.5;
            if let Some(o) = &mut s.octree {
                o.max_level = levels + 1;
            }
        }));
        if levels > 1 {
            out.push(with("depth", "one level coarser".into(), &|s| {
                s.grid.spacing = finest * 2.0;
                if let Some(o) = &mut s.octree {
                    o.max_level = levels - 1;
                }
            }));
        }
    }
    out.push(with("modes", "with gradients".into(), &|s| {
        s.grid.gradient_step = Some(0.25);
        if let Some(o) = &mut s.octree {
            // Keep every gradient, so that the modes are compared on the same samples.
            o.gradient_gain = 0.0;
        }
    }));
    // Do gradients pay for themselves? Wider steps and more rays for the Taylor and
    // tricubic modes (a gradient by central differences carries the noise of both ends
    // over 2h).
    if !smoke {
        for step in [0.5f32, 1.0] {
            out.push(with("gradients", format!("step {step}"), &|s| {
                s.grid.gradient_step = Some(step);
                if let Some(o) = &mut s.octree {
                    o.gradient_gain = 0.0;
                }
            }));
        }
        out.push(with("gradients", "step 0.25, 4x rays".into(), &|s| {
            s.grid.gradient_step = Some(0.25);
            s.grid.probe.rays *= 4;
            if let Some(o) = &mut s.octree {
                o.gradient_gain = 0.0;
            }
        }));
    }
    for e in [Encoding::F16, Encoding::Unorm8] {
        out.push(with("encoding", encoding_name(e).into(), &|s| {
            s.encoding = e
        }));
    }
    // The estimator (issue 28): rays tracing their own paths as before the cache, and
    // the cache's resolution and gather rays around the scene's own.
    if !smoke {
        let cache = base_grid.probe.cache;
        for k in [1u32, 4] {
            out.push(with(
                "estimator",
                format!("paths only, {}x rays", k),
                &|s| {
                    s.grid.probe.cache.enabled = false;
                    s.grid.probe.light_samples_per_ray = 0.0;
                    s.grid.probe.noise_target = None;
                    s.grid.probe.rays *= k;
                    if let Some(o) = &mut s.octree {
                        // As before issue 28: the error tests at the probes' rays.
                        o.test_rays = Some(s.grid.probe.rays);
                    }
                },
            ));
        }
        for texel in [cache.texel * 0.5, cache.texel * 2.0] {
            out.push(with("estimator", format!("cache texel {texel}"), &|s| {
                s.grid.probe.cache.texel = texel
            }));
        }
        for rays in [cache.rays / 4, cache.rays * 4] {
            out.push(with("estimator", format!("cache {rays} rays"), &|s| {
                s.grid.probe.cache.rays = rays
            }));
        }
    }
    // Probes traced again where their own noise is over a target (`[probes]
    // noise_target`): none, the scene's own, and tighter and looser ones.
    if !smoke {
        let own = base_grid.probe.noise_target;
        if own.is_some() {
            out.push(with("noise", "no noise target".into(), &|s| {
                s.grid.probe.noise_target = None
            }));
        }
        for target in [0.02f32, 0.04, 0.08, 0.16] {
            if own != Some(target) {
                out.push(with("noise", format!("noise target {target}"), &|s| {
                    s.grid.probe.noise_target = Some(target)
                }));
            }
        }
    }
    // Cheap combinations (issue 28's ¼-time goal): fewer rays with a coarser cache, more
    // bands for the same rays, and a layout of twice the spacing, with gradients and
    // without (trilinear does not read them).
    if !smoke {
        let cache = base_grid.probe.cache;
        // `rays` rays a probe, the cache's records twice as far apart with half the gathers.
        let coarse_cache = |s: &mut Setting, rays: u32| {
            s.grid.probe.rays = rays;
            s.grid.probe.cache.texel = cache.texel * 2.0;
            s.grid.probe.cache.rays = cache.rays / 2;
        };
        for rays in [64u32, 128] {
            out.push(with("budget", format!("{rays} rays, coarse cache"), &|s| {
                coarse_cache(s, rays)
            }));
            out.push(with(
                "budget",
                format!("{rays} rays, coarse cache, L4"),
                &|s| {
                    coarse_cache(s, rays);
                    s.grid.bands = 5;
                },
            ));
        }
        // Twice the spacing: the same root cells, one level less deep.
        let coarser = |s: &mut Setting| {
            s.grid.spacing *= 2.0;
            if let Some(o) = &mut s.octree {
                o.max_level = o.max_level.saturating_sub(1).max(1);
                o.min_level = o.min_level.min(o.max_level);
            }
        };
        out.push(with(
            "budget",
            "64 rays, coarse cache, 2x spacing".into(),
            &|s| {
                coarse_cache(s, 64);
                coarser(s);
            },
        ));
        out.push(with(
            "budget",
            "64 rays, coarse cache, gradients, 2x spacing".into(),
            &|s| {
                coarse_cache(s, 64);
                coarser(s);
                s.grid.gradient_step = Some(0.25);
                if let Some(o) = &mut s.octree {
                    o.gradient_gain = 0.0;
                }
            },
        ));
    }
    // The smoke run leaves Vulkan to tests/vulkan.rs (device start-up is most of it).
    if !smoke {
        out.push(with("backend", "vulkan".into(), &|s| s.vulkan = true));
    }
    if let Ok(only) = std::env::var("IRV_SWEEP_ONLY") {
        // The base stays: the encodings re-encode it.
        out.retain(|s| s.sweep == "base" || only.split(',').any(|o| o == s.sweep));
    }
    // A scene's noise target traces its noisy probes again at the same multiple of
    // each row's rays as of its own.
    let base_rays = base_grid.probe.rays.max(1);
    let multiple = base_grid.probe.noisy_probe_rays() / base_rays;
    for s in &mut out {
        if s.grid.probe.noise_target.is_some() {
            s.grid.probe.noisy_probe_rays = Some(s.grid.probe.rays.saturating_mul(multiple.max(2)));
        }
    }
    out
}
