//! Blended volumes: a higher-priority volume fades in over its blend distance inside its
//! box and wins beyond it, a lower one fills the rest, and a walk across the fade has no
//! jump.

use irv_format::layout::validity;
use irv_format::{AlignedBytes, Coefficients, Metadata, VolumeData, build_octree, to_bytes};
use irv_runtime::{Mode, Volume, VolumeBlend};
use irv_sh::glam::Vec3;

/// A grid volume over `[min, max]` whose every coefficient is `value`.
fn constant(min: Vec3, max: Vec3, value: f32) -> AlignedBytes {
    let dims = ((max - min) / 0.5).round().to_array().map(|c| c as u32);
    let tree = build_octree(min.to_array(), max.to_array(), dims, 0, |_, _, _| false).unwrap();
    let n = tree.positions.len();
    let (coefficients, _) =
        Coefficients::encode(&vec![value; n * 27], 3, irv_format::Encoding::F32);
    let data = VolumeData {
        bounds_min: min.to_array(),
        bounds_max: max.to_array(),
        root_dims: dims,
        min_level: 0,
        max_level: 0,
        bands: 3,
        nodes: tree.nodes,
        links: tree.links,
        positions: tree.positions,
        coefficients,
        gradients: None,
        validity: vec![validity::VALID; n],
        metadata: Metadata {
            generator: "blend test".into(),
            scene_hash: "0".into(),
            ..Default::default()
        },
        path: None,
        visibility: None,
    };
    AlignedBytes::copy_from(&to_bytes(&data).unwrap())
}

fn l0(b: &VolumeBlend<'_>, p: Vec3) -> Option<f32> {
    b.sample::<9>(p, Mode::Trilinear).map(|s| s.coeffs[0].x)
}

#[test]
fn a_higher_priority_volume_fades_in_over_its_blend_distance() {
    let town = constant(Vec3::ZERO, Vec3::new(10.0, 4.0, 10.0), 1.0);
    let room = constant(Vec3::new(4.0, 0.0, 4.0), Vec3::new(6.0, 4.0, 6.0), 3.0);
    let (town, room) = (
        Volume::from_bytes(town.as_bytes()).unwrap(),
        Volume::from_bytes(room.as_bytes()).unwrap(),
    );
    let mut b = VolumeBlend::new();
    b.push(&town, 0, 1.0);
    b.push(&room, 10, 0.5);
    assert_eq!(b.len(), 2);
    let at = |x: f32| Vec3::new(x, 2.0, 5.0);
    let near = |a: f32, e: f32| (a - e).abs() < 1e-5;
    // Outside the room: the town. On the room's face: still the town. Half the blend
    // distance in: halfway (smoothstep(0.5) = 0.5). Beyond the blend distance: the room.
    assert!(near(l0(&b, at(2.0)).unwrap(), 1.0));
    assert!(near(l0(&b, at(4.0)).unwrap(), 1.0));
    assert!(near(l0(&b, at(4.25)).unwrap(), 2.0));
    assert!(near(l0(&b, at(5.0)).unwrap(), 3.0));
    // Near the town's own face nothing else is there: no fading to black.
    assert!(near(l0(&b, Vec3::new(0.01, 2.0, 5.0)).unwrap(), 1.0));
    // Outside every box: nothing.
    assert!(l0(&b, Vec3::new(-1.0, 2.0, 5.0)).is_none());
    // A walk across the room's fade changes smoothly.
    let mut last = l0(&b, at(3.0)).unwrap();
    for k in 1..=300 {
        let v = l0(&b, at(3.0 + k as f32 * 0.01)).unwrap();
        assert!(
            (v - last).abs() < 0.07,
            "x = {}: {last} -> {v}",
            3.0 + k as f32 * 0.01
        );
        last = v;
    }

    // The town above the room: it covers the room's box fully there.
    let mut b = VolumeBlend::new();
    b.push(&room, 0, 0.5);
    b.push(&town, 10, 1.0);
    assert!(near(l0(&b, at(5.0)).unwrap(), 1.0));
    // A hard edge (blend 0): the room wins the moment a point is inside it.
    let mut b = VolumeBlend::new();
    b.push(&town, 0, 0.0);
    b.push(&room, 1, -3.0);
    assert!(near(l0(&b, at(4.001)).unwrap(), 3.0));
    assert!(near(l0(&b, at(3.999)).unwrap(), 1.0));
    assert!(VolumeBlend::new().is_empty());
}
