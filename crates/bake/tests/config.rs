//! The TOML bake configuration: documented defaults, clear errors, paths.

use std::path::{Path, PathBuf};

use irv_bake::place::grid::GridSettings;
use irv_bake::{BakeConfig, Sky};

#[test]
fn the_documented_defaults_are_the_defaults() {
    let text = include_str!("../default-bake.toml");
    let parsed = BakeConfig::parse(text, PathBuf::new()).unwrap();
    assert_eq!(parsed, BakeConfig::default());
    let empty = BakeConfig::parse("", PathBuf::new()).unwrap();
    assert_eq!(empty, BakeConfig::default());
    // And they are the library's.
    let settings = empty.grid_settings(Sky::default());
    assert_eq!(settings, GridSettings::default());
}

#[test]
fn keys_override_and_mistakes_are_named() {
    let c = BakeConfig::parse(
        "[grid]\nspacing = 0.25\ngradient_step = 0.2\n[probes]\nbounces = 0\nfirefly_clamp = 50.0\n\
         [validity]\ninvalid = \"dilate\"\n[bake_box]\nmin = [0, 0, 0]\nmax = [1, 2, 3]\n",
        PathBuf::new(),
    )
    .unwrap();
    assert_eq!(c.grid.spacing, 0.25);
    assert_eq!(c.grid.gradient_step, Some(0.2));
    assert_eq!(c.probes.path.bounces, 0);
    assert_eq!(c.probes.path.firefly_clamp, Some(50.0));
    assert_eq!(c.validity.invalid, irv_bake::InvalidProbes::Dilate);
    let s = c.grid_settings(Sky::default());
    assert_eq!(s.probe.path.firefly_clamp, Some(50.0));
    assert_eq!(s.validity.invalid, irv_bake::fixup::InvalidProbes::Dilate);

    // `[octree]` is `OctreeSettings` itself, an octree unless `max_level = 0`; a spacing
    // alone is the finest of the default octree.
    let c = BakeConfig::parse("[octree]\ntolerance = 0.2\n", PathBuf::new()).unwrap();
    assert_eq!(
        c.octree_settings(),
        Some(irv_bake::OctreeSettings {
            tolerance: 0.2,
            ..Default::default()
        })
    );
    let c = BakeConfig::parse("[grid]\nspacing = 0.5\n", PathBuf::new()).unwrap();
    assert_eq!(c.octree_settings(), Some(Default::default()));
    let c = BakeConfig::parse("[octree]\nmax_level = 0\n", PathBuf::new()).unwrap();
    assert_eq!(c.octree_settings(), None);
    assert_eq!(c.grid.spacing, GridSettings::default().spacing);
    let c = BakeConfig::parse("[octree]\nmax_level = 3\n", PathBuf::new()).unwrap();
    assert_eq!(
        c.octree_settings(),
        Some(irv_bake::OctreeSettings {
            max_level: 3,
            ..Default::default()
        })
    );
    let err = |text: &str| chain(&BakeConfig::parse(text, PathBuf::new()).unwrap_err());
    let e = err("[grid]\nspaceing = 0.25\n");
    assert!(e.contains("spaceing"), "{e}");
    let e = err("[probes]\nrays = -4\n");
    assert!(e.contains("rays"), "{e}");
    // Each section takes its own keys only, the flattened path keys of `[probes]` too.
    for (text, key) in [
        ("[probes]\nbounce = 2\n", "bounce"),
        ("[grid]\nrays = 64\n", "rays"),
        ("[grid]\ninvalid = \"keep\"\n", "invalid"),
        ("[validity]\nmax_relocations = 1.0\n", "max_relocations"),
        ("[validity]\nbounces = 1\n", "bounces"),
    ] {
        let e = err(text);
        assert!(e.contains(key) && e.contains("unknown"), "{text}: {e}");
    }
    let e = err("[sky]\ncolor = [1.0, nan, 0.0]\n");
    assert!(e.contains("sky.color"), "{e}");
    let e = err("[validity]\ninvalid = \"hide\"\n");
    assert!(e.contains("hide"), "{e}");
    let e = err("[bake_box]\nmin = [0, 0, 0]\nmax = [1, 0, 1]\n");
    assert!(e.contains("bake_box"), "{e}");
    let e = err("[probes]\nfirefly_clamp = 0.0\n");
    assert!(e.contains("firefly_clamp"), "{e}");
    let e = err("[grid]\nencoding = \"bf16\"\n");
    assert!(e.contains("bf16"), "{e}");
    for (name, want) in [
        ("f32", irv_format::Encoding::F32),
        ("f16", irv_format::Encoding::F16),
        ("unorm8", irv_format::Encoding::Unorm8),
    ] {
        let c =
            BakeConfig::parse(&format!("[grid]\nencoding = \"{name}\"\n"), PathBuf::new()).unwrap();
        assert_eq!(c.grid_settings(Sky::default()).encoding, want);
    }
}

#[test]
fn sky_maps_resolve_against_the_config_file() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let config = root.join("assets/scenes/open-yard.toml");
    let c = BakeConfig::load(&config).unwrap();
    let Sky::Map(map) = c.sky().unwrap() else {
        panic!("open-yard uses the bundled sky map");
    };
    assert!(map.texel_count() > 0);
    // Intensity scales the map: the yard's config says 300.
    let plain = irv_sh::env::load(
        &root.join("assets/env/sky.hdr"),
        irv_sh::env::EnvLayout::Auto,
    )
    .unwrap();
    let d = irv_sh::glam::Vec3::Y;
    let scaled = Sky::Map(map).radiance(d);
    let unscaled = Sky::Map(std::sync::Arc::new(plain)).radiance(d);
    assert!((scaled - unscaled * 300.0).abs().max_element() < 1e-3 * scaled.max_element());

    let missing = BakeConfig::parse("[sky]\nmap = \"nope.hdr\"\n", root.clone()).unwrap();
    let e = chain(&missing.sky().unwrap_err());
    assert!(e.contains("nope.hdr"), "{e}");
    let e = chain(&BakeConfig::load(&root.join("no-such.toml")).unwrap_err());
    assert!(e.contains("no-such.toml"), "{e}");
    // Causes are sources, not repeated text: the OS error, the TOML parser's error.
    use std::error::Error;
    let io = BakeConfig::load(&root.join("no-such.toml")).unwrap_err();
    assert!(
        io.source()
            .is_some_and(|s| s.downcast_ref::<std::io::Error>().is_some()),
        "{io:?}"
    );
    assert!(!io.to_string().contains(&io.source().unwrap().to_string()));
    let parse = BakeConfig::parse("[grid]\nspaceing = 1\n", PathBuf::new()).unwrap_err();
    assert!(
        parse
            .source()
            .is_some_and(|s| s.to_string().contains("spaceing")),
        "{parse:?}"
    );
}

#[test]
fn the_documented_tiles_section_parses() {
    let text = include_str!("../default-bake.toml");
    let block: String = text
        .lines()
        .skip_while(|l| !l.starts_with("# [tiles]"))
        .take_while(|l| l.starts_with("# "))
        .map(|l| l.trim_start_matches("# ").to_owned() + "\n")
        .collect();
    let c = BakeConfig::parse(&block, PathBuf::new()).unwrap();
    assert_eq!(c.tiles, Some(irv_bake::config::TilesConfig { size: 32.0 }));
    for bad in [
        "[tiles]\nsize = 0.0\n",
        "[tiles]\n",
        "[tiles]\nsize = 1.0\nborder = 2\n",
    ] {
        assert!(BakeConfig::parse(bad, PathBuf::new()).is_err(), "{bad}");
    }
}

#[test]
fn path_sections_parse_and_their_documented_defaults_hold() {
    // The commented [path] block of default-bake.toml, uncommented (a polyline instead
    // of the example node), is the default PathConfig.
    let text = include_str!("../default-bake.toml");
    let block: String = text
        .lines()
        .skip_while(|l| !l.starts_with("# [path]"))
        .take_while(|l| !l.starts_with("[run]"))
        .filter(|l| l.starts_with("# ") && !l.starts_with("# node"))
        .map(|l| l.trim_start_matches("# ").to_owned() + "\n")
        .collect();
    assert!(block.contains("samples"), "{block}");
    let c = BakeConfig::parse(&block, PathBuf::new()).unwrap();
    let p = c.path.clone().expect("a [path] section");
    assert_eq!(
        p,
        irv_bake::config::PathConfig {
            points: p.points.clone(),
            ..Default::default()
        }
    );
    let (walk, settings) = c.path(Path::new("unused.gltf")).unwrap().unwrap();
    assert_eq!(walk.span(), (0.0, p.duration));
    assert_eq!(settings.samples, p.samples);
    assert_eq!(settings.gradient_step, Some(p.gradient_step));

    for bad in [
        "[path]\nsamples = 4\n",
        "[path]\nnode = \"a\"\npoints = [[0, 0, 0], [1, 0, 0]]\n",
        "[path]\npoints = [[0, 0, 0], [1, 0, 0]]\ngradient_step = -1\n",
    ] {
        let e = chain(&BakeConfig::parse(bad, PathBuf::new()).unwrap_err());
        assert!(e.contains("path"), "{bad}: {e}");
    }
}

/// An error and its sources, as `{:#}` (anyhow) prints them: what a user reads.
fn chain(e: &dyn std::error::Error) -> String {
    let mut out = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        out.push_str(": ");
        out.push_str(&s.to_string());
        source = s.source();
    }
    out
}

#[test]
fn the_lights_section_reaches_the_probes_and_names_its_mistakes() {
    use irv_bake::trace::integrator::DirectLight;
    let c = BakeConfig::parse("[lights]\ndirectional = \"baked\"\n", PathBuf::new()).unwrap();
    assert_eq!(c.lights.directional, DirectLight::Baked);
    let s = c.grid_settings(Sky::default());
    assert_eq!(s.probe.lights.directional, DirectLight::Baked);
    assert_eq!(
        BakeConfig::default().lights.directional,
        DirectLight::Runtime
    );
    for bad in [
        "[lights]\ndirectional = \"shadowed\"\n",
        "[lights]\npoint = \"runtime\"\n",
    ] {
        let e = BakeConfig::parse(bad, PathBuf::new()).unwrap_err();
        // The message and its sources, as `irv bake` prints them.
        let mut text = e.to_string();
        let mut source = std::error::Error::source(&e);
        while let Some(s) = source {
            text += &format!(": {s}");
            source = s.source();
        }
        assert!(
            text.contains("shadowed") || text.contains("point"),
            "{bad}: {text}"
        );
    }
}
