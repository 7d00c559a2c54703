//! glTF import: the real Cornell box in `../shared/scenes/`, checked against its own JSON,
//! and small hand-made files for transforms, lights, the bake box and every kind of bad
//! input.

use std::path::{Path, PathBuf};

mod common;

use common::gltf::{QUAD, gltf, load};
use irv_bake::{BakeError, Light, Scene};
use irv_sh::glam::Vec3;

fn shared_dir() -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared");
    assert!(
        p.join("scenes").is_dir(),
        "the shared test data is missing: expected {} (CI checks it out beside the repository)",
        p.display()
    );
    p
}

#[test]
fn real_cornell_box_imports_as_its_json_describes() {
    let path = shared_dir().join("scenes/cornell-vinc3r/cornellBox-2.80-Eevee-gltf.gltf");
    let scene = Scene::load(&path).unwrap();
    // Independent reference: the JSON itself (triangle counts from the index accessors of
    // every mesh instance, the lamp's bounds from its accessor min/max and translation).
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    let acc = &json["accessors"];
    let mut triangles = 0u64;
    let mut instances = 0;
    let mut stack: Vec<u64> = json["scenes"][json["scene"].as_u64().unwrap_or(0) as usize]["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_u64().unwrap())
        .collect();
    while let Some(n) = stack.pop() {
        let node = &json["nodes"][n as usize];
        if let Some(m) = node["mesh"].as_u64() {
            instances += 1;
            for p in json["meshes"][m as usize]["primitives"].as_array().unwrap() {
                triangles += acc[p["indices"].as_u64().unwrap() as usize]["count"]
                    .as_u64()
                    .unwrap()
                    / 3;
            }
        }
        if let Some(c) = node["children"].as_array() {
            stack.extend(c.iter().map(|c| c.as_u64().unwrap()));
        }
    }
    let r = scene.report;
    assert_eq!(r.mesh_instances, instances);
    assert_eq!(
        (r.triangles + r.degenerate_triangles) as u64,
        triangles,
        "{r:?}"
    );
    assert!(r.degenerate_triangles * 100 < r.triangles, "{r:?}");
    assert_eq!(
        scene.materials.len(),
        json["materials"].as_array().unwrap().len() + 1
    );
    assert_eq!(scene.textures.len(), 2);
    for (t, img) in scene
        .textures
        .iter()
        .zip(json["images"].as_array().unwrap())
    {
        // PNG header: width and height, big-endian, at bytes 16..24.
        let png = std::fs::read(path.with_file_name(img["uri"].as_str().unwrap())).unwrap();
        let w = u32::from_be_bytes(png[16..20].try_into().unwrap());
        let h = u32::from_be_bytes(png[20..24].try_into().unwrap());
        assert_eq!((t.width, t.height), (w, h));
        assert!(
            t.texels
                .iter()
                .all(|c| c.is_finite() && c.max_element() <= 1.0)
        );
    }
    // The lamp: emissive (1, 1, 1), translated to y = 3 with no rotation or scale.
    let lamp = scene
        .materials
        .iter()
        .position(|m| m.name == "light.000")
        .unwrap() as u32;
    assert_eq!(scene.materials[lamp as usize].emissive, Vec3::ONE);
    let lamp_node = json["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|n| n["name"] == "lamp.000")
        .unwrap();
    let t = Vec3::new(
        lamp_node["translation"][0].as_f64().unwrap() as f32,
        lamp_node["translation"][1].as_f64().unwrap() as f32,
        lamp_node["translation"][2].as_f64().unwrap() as f32,
    );
    let pos = &acc
        [json["meshes"][lamp_node["mesh"].as_u64().unwrap() as usize]["primitives"][0]["attributes"]
            ["POSITION"]
            .as_u64()
            .unwrap() as usize];
    let v = |k: &str, a: usize| pos[k][a].as_f64().unwrap() as f32;
    let (lo, hi) = (
        Vec3::new(v("min", 0), v("min", 1), v("min", 2)) + t,
        Vec3::new(v("max", 0), v("max", 1), v("max", 2)) + t,
    );
    let lamp_tris: Vec<_> = scene
        .triangles
        .iter()
        .filter(|tr| tr.material == lamp)
        .collect();
    assert!(!lamp_tris.is_empty());
    for tr in lamp_tris {
        for p in tr.p {
            assert!(
                p.cmpge(lo - 1e-4).all() && p.cmple(hi + 1e-4).all(),
                "{p} outside {lo}..{hi}"
            );
        }
    }
    assert!(scene.bounds.min.is_finite() && scene.bounds.max.cmpgt(scene.bounds.min).all());
}

#[test]
fn transforms_mirroring_and_degenerate_triangles() {
    // Two faces of the quad (+z facing, counter-clockwise) and a degenerate triangle, on a
    // node mirrored in x and moved.
    let s = load(&gltf(
        &QUAD,
        &[0, 1, 2, 0, 2, 3, 0, 1, 1],
        r#", "scale": [-1, 1, 1], "translation": [5, 0, 0]"#,
        "",
        None,
    ))
    .unwrap();
    assert_eq!(s.report.triangles, 2);
    assert_eq!(s.report.degenerate_triangles, 1);
    assert_eq!(s.report.mirrored_triangles, 2);
    for t in &s.triangles {
        let n = (t.p[1] - t.p[0]).cross(t.p[2] - t.p[0]);
        assert!(
            n.z > 0.0,
            "front face must still face +z after mirroring: {n}"
        );
        assert!(t.p.iter().all(|p| p.x <= 5.0 && p.x >= 4.0));
    }
    assert_eq!(s.materials.len(), 1, "only the default material");
    assert_eq!(s.bounds.min, Vec3::new(4.0, 0.0, 0.0));
}

#[test]
fn lights_and_bake_box() {
    let extra = r#", "extensionsUsed": ["KHR_lights_punctual"],
  "extensions": {"KHR_lights_punctual": {"lights": [
    {"type": "spot", "color": [1, 0.5, 0.25], "intensity": 100, "spot": {"innerConeAngle": 0.2, "outerConeAngle": 0.5}},
    {"type": "directional", "intensity": 3}
  ]}}"#;
    // Rotated 90° about x: the node's -Z (where lights point) becomes +Y... times -1: -Z
    // rotated by +90° about x is (0, 1, 0).
    let text = gltf(&QUAD, &[0, 1, 2], r#", "children": [1, 2, 3]"#, extra, None).replace(
        r#""nodes": [{"mesh": 0, "name": "n0", "children": [1, 2, 3]}]"#,
        r#""nodes": [{"mesh": 0, "name": "n0", "children": [1, 2, 3]},
    {"name": "spot", "translation": [0, 2, 0], "rotation": [0.7071068, 0, 0, 0.7071068], "extensions": {"KHR_lights_punctual": {"light": 0}}},
    {"name": "sun", "extensions": {"KHR_lights_punctual": {"light": 1}}},
    {"name": "box", "translation": [1, 1, 1], "scale": [2, 1, 3], "extras": {"irv_bake_box": true}}]"#,
    );
    let s = load(&text).unwrap();
    assert_eq!(s.lights.len(), 2);
    let spot = s
        .lights
        .iter()
        .find(|l| matches!(l, Light::Spot { .. }))
        .unwrap();
    let Light::Spot {
        position,
        direction,
        intensity,
        inner_cone,
        outer_cone,
        ..
    } = *spot
    else {
        unreachable!()
    };
    assert!((position - Vec3::new(0.0, 2.0, 0.0)).length() < 1e-6);
    assert!((direction - Vec3::Y).length() < 1e-5, "{direction}");
    assert_eq!(intensity, Vec3::new(100.0, 50.0, 25.0));
    assert_eq!((inner_cone, outer_cone), (0.2, 0.5));
    let sun = s
        .lights
        .iter()
        .find(|l| matches!(l, Light::Directional { .. }))
        .unwrap();
    assert_eq!(
        *sun,
        Light::Directional {
            direction: -Vec3::Z,
            illuminance: Vec3::splat(3.0)
        }
    );
    let b = s.bake_box.unwrap();
    assert_eq!(
        (b.min, b.max),
        (Vec3::new(-1.0, 0.0, -2.0), Vec3::new(3.0, 2.0, 4.0))
    );
}

#[test]
fn perspective_cameras_import_in_node_order_in_world_space() {
    let extra = r#", "cameras": [
    {"type": "perspective", "perspective": {"yfov": 0.7853982, "znear": 0.1}},
    {"type": "orthographic", "orthographic": {"xmag": 1, "ymag": 1, "znear": 0.1, "zfar": 10}}
  ]"#;
    // Node 4 ("first", under a parent translated by +2 z) turns 90° about +y: its -z
    // view becomes -x. Node 2 holds the orthographic camera, which is left out.
    let text = gltf(&QUAD, &[0, 1, 2], r#", "children": [3]"#, extra, None).replace(
        r#""nodes": [{"mesh": 0, "name": "n0", "children": [3]}]"#,
        r#""nodes": [{"mesh": 0, "name": "n0", "children": [3]},
    {"name": "second", "camera": 0, "translation": [5, 0, 0]},
    {"name": "ortho", "camera": 1},
    {"name": "parent", "translation": [0, 0, 2], "children": [4]},
    {"name": "first", "camera": 0, "translation": [1, 2, 0], "rotation": [0, 0.7071068, 0, 0.7071068]}]"#,
    );
    let text = text.replace(r#""nodes": [0]"#, r#""nodes": [0, 1, 2]"#);
    let s = load(&text).unwrap();
    let names: Vec<&str> = s.cameras.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["second", "first"], "node order, perspective only");
    let c = &s.cameras[1];
    assert!((c.eye - Vec3::new(1.0, 2.0, 2.0)).length() < 1e-5, "{c:?}");
    assert!((c.forward - Vec3::NEG_X).length() < 1e-5, "{c:?}");
    assert!((c.up - Vec3::Y).length() < 1e-5, "{c:?}");
    assert!((c.fov_y_degrees - 45.0).abs() < 1e-4, "{c:?}");
    assert_eq!(s.cameras[0].eye, Vec3::new(5.0, 0.0, 0.0));
}

#[test]
fn bad_input_is_an_error_naming_the_item() {
    let msg = |r: Result<Scene, BakeError>| r.unwrap_err().to_string();
    let m = msg(load(&gltf(&QUAD, &[0, 1, 7], "", "", None)));
    assert!(
        m.contains("mesh quad, primitive 0") && m.contains("vertex index 7"),
        "{m}"
    );
    let mut nan = QUAD;
    nan[4] = f32::NAN;
    let m = msg(load(&gltf(&nan, &[0, 1, 2], "", "", None)));
    assert!(m.contains("NaN") && m.contains("vertex 1"), "{m}");
    let m = msg(load(&gltf(&QUAD, &[0, 1, 2], "", "", Some(200))));
    assert!(m.contains("buffer 0") && m.contains("declares 200"), "{m}");
    // An accessor claiming more elements than its view holds.
    let text = gltf(&QUAD, &[0, 1, 2], "", "", None).replace(r#""count": 4"#, r#""count": 40"#);
    let m = msg(load(&text));
    assert!(m.contains("ends past buffer view"), "{m}");
    let m = msg(load(&gltf(
        &QUAD,
        &[0, 1, 2],
        r#", "scale": [1e20, 1e20, 1e20]"#,
        "",
        None,
    )));
    assert!(
        m.contains("NaN or infinite") && m.contains("triangle 0"),
        "{m}"
    );
    // Geometry swallowed by an absurd translation degenerates: counted, then nothing is
    // left to bake.
    let r = load(&gltf(
        &QUAD,
        &[0, 1, 2],
        r#", "translation": [3e38, 0, 0]"#,
        "",
        None,
    ));
    assert!(
        matches!(
            r,
            Err(BakeError::Import(irv_bake::ImportError::EmptyScene { .. }))
        ),
        "{r:?}"
    );
    let m = msg(load("{ not json"));
    assert!(
        m.contains("test.gltf") && m.contains("not a valid glTF"),
        "{m}"
    );
    let empty = r#"{"asset": {"version": "2.0"}, "scenes": [{"nodes": []}], "scene": 0}"#;
    assert!(matches!(
        load(empty),
        Err(BakeError::Import(irv_bake::ImportError::EmptyScene { .. }))
    ));
    let m = msg(Scene::load(Path::new("/nonexistent/x.gltf")));
    assert!(m.contains("/nonexistent/x.gltf"), "{m}");
}
