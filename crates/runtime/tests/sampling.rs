//! Point location and sampling on octrees built from analytic fields.

use std::collections::HashMap;

use irv_format::layout::{NO_CHILD, Node, validity};
use irv_format::{AlignedBytes, Coefficients, Encoding, Gradients, Metadata, VolumeData, to_bytes};
use irv_runtime::{Fallback, Mode, Volume};
use irv_sh::ShRgbL1;
use irv_sh::glam::Vec3;

const BANDS: u32 = 2;
const MIN: Vec3 = Vec3::new(-1.0, 0.0, 2.0);
const ROOT_CELL: f32 = 2.0;
const DIMS: [u32; 3] = [2, 1, 1];
const MAX_LEVEL: u8 = 3;

/// A linear field per coefficient and channel: value = a + b·p.
fn linear(p: Vec3) -> Vec<f32> {
    (0..(BANDS * BANDS * 3) as usize)
        .map(|k| {
            0.5 + k as f32 * 0.1 + Vec3::new(0.3, -0.2 + 0.01 * k as f32, 0.05 * k as f32).dot(p)
        })
        .collect()
}

fn linear_gradient() -> Vec<f32> {
    (0..(BANDS * BANDS * 3) as usize)
        .flat_map(|k| [0.3, -0.2 + 0.01 * k as f32, 0.05 * k as f32])
        .collect()
}

/// Builds an octree over the root grid, refining cells for which `refine(level, min)` is
/// true, with corner samples shared through a lattice at the finest level.
fn build(
    refine: impl Fn(u8, Vec3) -> bool,
    field: impl Fn(Vec3) -> Vec<f32>,
    encoding: Encoding,
) -> VolumeData {
    let finest = ROOT_CELL / (1 << MAX_LEVEL) as f32;
    let mut lattice: HashMap<[i32; 3], u32> = HashMap::new();
    let mut positions: Vec<[f32; 3]> = Vec::new();
    let mut sample_at = |p: Vec3| -> u32 {
        let q = ((p - MIN) / finest).round();
        let key = [q.x as i32, q.y as i32, q.z as i32];
        *lattice.entry(key).or_insert_with(|| {
            positions.push(p.to_array());
            positions.len() as u32 - 1
        })
    };
    let mut nodes: Vec<Node> = Vec::new();
    let mut cells: Vec<(Vec3, f32)> = Vec::new();
    for z in 0..DIMS[2] {
        for y in 0..DIMS[1] {
            for x in 0..DIMS[0] {
                cells.push((
                    MIN + Vec3::new(x as f32, y as f32, z as f32) * ROOT_CELL,
                    ROOT_CELL,
                ));
            }
        }
    }
    let corner = |min: Vec3, size: f32, k: usize| {
        min + Vec3::new((k & 1) as f32, ((k >> 1) & 1) as f32, ((k >> 2) & 1) as f32) * size
    };
    for &(min, size) in &cells {
        nodes.push(Node {
            first_child: NO_CHILD,
            corners: std::array::from_fn(|k| sample_at(corner(min, size, k))),
            first_link: 0,
            link_count: 0,
            level: 0,
            flags: 0,
            junctions: 0,
            reserved: [0; 3],
        });
    }
    let mut i = 0;
    while i < nodes.len() {
        let (min, size) = cells[i];
        let level = nodes[i].level;
        if level < MAX_LEVEL && refine(level, min) {
            nodes[i].first_child = nodes.len() as u32;
            for k in 0..8 {
                let cmin = corner(min, size / 2.0, k);
                cells.push((cmin, size / 2.0));
                nodes.push(Node {
                    first_child: NO_CHILD,
                    corners: std::array::from_fn(|c| sample_at(corner(cmin, size / 2.0, c))),
                    first_link: 0,
                    link_count: 0,
                    level: level + 1,
                    flags: 0,
                    junctions: 0,
                    reserved: [0; 3],
                });
            }
        }
        i += 1;
    }
    let values: Vec<f32> = positions
        .iter()
        .flat_map(|p| field(Vec3::from_array(*p)))
        .collect();
    let (coefficients, _) = Coefficients::encode(&values, BANDS, encoding);
    let n = positions.len();
    VolumeData {
        bounds_min: MIN.to_array(),
        bounds_max: (MIN + Vec3::new(DIMS[0] as f32, DIMS[1] as f32, DIMS[2] as f32) * ROOT_CELL)
            .to_array(),
        root_dims: DIMS,
        min_level: 0,
        max_level: MAX_LEVEL,
        bands: BANDS as u8,
        nodes,
        links: Vec::new(),
        positions,
        coefficients,
        gradients: Some(Gradients {
            samples: (0..n as u32).collect(),
            values: (0..n).flat_map(|_| linear_gradient()).collect(),
        }),
        validity: vec![validity::VALID; n],
        metadata: Metadata {
            generator: "irv-runtime tests".into(),
            scene_hash: "0".into(),
            ..Default::default()
        },
        path: None,
    }
}

/// Refines the corner region near the minimum, leaving the rest coarse.
fn mixed(level: u8, min: Vec3) -> bool {
    min.x < 0.0 + 0.5 * level as f32 && min.y < 1.0
}

fn points(n: usize, seed: u64) -> Vec<Vec3> {
    let mut s = seed;
    let mut r = move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 40) as f32 / (1u64 << 24) as f32
    };
    (0..n)
        .map(|_| MIN + Vec3::new(4.0 * r(), 2.0 * r(), 2.0 * r()))
        .collect()
}

fn field_at(p: Vec3) -> ShRgbL1 {
    let v = linear(p);
    ShRgbL1::new(std::array::from_fn(|i| {
        Vec3::new(v[3 * i], v[3 * i + 1], v[3 * i + 2])
    }))
}

fn load(v: &VolumeData) -> AlignedBytes {
    AlignedBytes::copy_from(&to_bytes(v).unwrap())
}

#[test]
fn every_point_resolves_to_the_leaf_that_contains_it() {
    let data = build(mixed, linear, Encoding::F32);
    let bytes = load(&data);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let mut levels = [0usize; 4];
    for p in points(5000, 1) {
        let leaf = vol.locate(p);
        let node = vol.file().nodes()[leaf.node as usize];
        assert_eq!(node.first_child, NO_CHILD, "{p}: not a leaf");
        assert!(
            p.cmpge(leaf.min - 1e-5).all() && p.cmple(leaf.min + leaf.size + 1e-5).all(),
            "{p} outside {leaf:?}"
        );
        let c0 = Vec3::from_array(vol.file().positions()[node.corners[0] as usize]);
        assert!(
            c0.distance(leaf.min) < 1e-5,
            "corner 0 {c0} is not the leaf's minimum {}",
            leaf.min
        );
        levels[node.level as usize] += 1;
    }
    assert!(
        levels.iter().filter(|n| **n > 0).count() >= 3,
        "the test octree must mix levels: {levels:?}"
    );
}

#[test]
fn trilinear_and_taylor_reproduce_linear_fields_exactly() {
    let data = build(mixed, linear, Encoding::F32);
    let bytes = load(&data);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    for p in points(2000, 2) {
        let want = field_at(p);
        for mode in [Mode::Trilinear, Mode::Taylor] {
            let got = vol.sample::<4>(p, mode);
            for i in 0..4 {
                assert!(
                    (got[i] - want[i]).abs().max_element() < 1e-4,
                    "{mode:?} at {p}: {} vs {}",
                    got[i],
                    want[i]
                );
            }
        }
    }
}

#[test]
fn taylor_extrapolates_each_corner_by_its_own_gradient() {
    // With per-sample gradients that vary, Taylor mode is trilinear plus
    // Σ_k w_k ∇c_k · (p - x_k); recompute that sum here from the leaf's corners.
    let mut data = build(mixed, linear, Encoding::F32);
    let per = (BANDS * BANDS * 9) as usize;
    let n = data.positions.len();
    let grad = |s: usize, j: usize| ((s * 31 + j * 7) % 13) as f32 * 0.05 - 0.3;
    data.gradients = Some(Gradients {
        samples: (0..n as u32).collect(),
        values: (0..n)
            .flat_map(|s| (0..per).map(move |j| grad(s, j)))
            .collect(),
    });
    let bytes = load(&data);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    for p in points(300, 6) {
        let leaf = vol.locate(p);
        let node = vol.file().nodes()[leaf.node as usize];
        let t = leaf.local;
        let mut want = vol.sample::<4>(p, Mode::Trilinear);
        for k in 0..8 {
            let w = (if k & 1 != 0 { t.x } else { 1.0 - t.x })
                * (if k & 2 != 0 { t.y } else { 1.0 - t.y })
                * (if k & 4 != 0 { t.z } else { 1.0 - t.z });
            let s = node.corners[k] as usize;
            let d = p - Vec3::from_array(vol.file().positions()[s]);
            for i in 0..4 {
                for c in 0..3 {
                    let g = |a: usize| grad(s, (i * 3 + c) * 3 + a);
                    want[i][c] += w * (g(0) * d.x + g(1) * d.y + g(2) * d.z);
                }
            }
        }
        let got = vol.sample::<4>(p, Mode::Taylor);
        for i in 0..4 {
            assert!(
                (got[i] - want[i]).abs().max_element() < 1e-4,
                "at {p}: {} vs {}",
                got[i],
                want[i]
            );
        }
    }
}

#[test]
fn nearest_and_inverse_distance_return_sample_values_and_convex_blends() {
    let data = build(mixed, linear, Encoding::F32);
    let bytes = load(&data);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    for p in points(500, 3) {
        let leaf = vol.locate(p);
        let node = vol.file().nodes()[leaf.node as usize];
        let corner_values: Vec<ShRgbL1> = node
            .corners
            .iter()
            .map(|&s| field_at(Vec3::from_array(vol.file().positions()[s as usize])))
            .collect();
        let near = vol.sample::<4>(p, Mode::Nearest);
        assert!(
            corner_values
                .iter()
                .any(|c| (c[0] - near[0]).abs().max_element() < 1e-5),
            "nearest is a corner value"
        );
        // Inverse distance is a convex combination: within the corners' range per channel.
        let idw = vol.sample::<4>(p, Mode::InverseDistance);
        for ch in 0..3 {
            let lo = corner_values
                .iter()
                .map(|c| c[0][ch])
                .fold(f32::INFINITY, f32::min);
            let hi = corner_values
                .iter()
                .map(|c| c[0][ch])
                .fold(f32::NEG_INFINITY, f32::max);
            assert!(
                idw[0][ch] >= lo - 1e-5 && idw[0][ch] <= hi + 1e-5,
                "{p}: {} not in [{lo}, {hi}]",
                idw[0][ch]
            );
        }
    }
}

#[test]
fn invalid_samples_never_contribute() {
    let mut data = build(|_, _| false, |_| vec![1.0; 12], Encoding::F32);
    // Make sample 0 invalid and give it an absurd value (no gradients: the constant field
    // has none, so every mode must return exactly 1 wherever sample 0 is excluded).
    data.gradients = None;
    data.validity[0] = 0;
    let Coefficients::F32(ref mut v) = data.coefficients else {
        unreachable!()
    };
    v[..12].iter_mut().for_each(|x| *x = 1e6);
    let bytes = load(&data);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    for p in points(200, 4) {
        for mode in [
            Mode::Nearest,
            Mode::Trilinear,
            Mode::InverseDistance,
            Mode::Taylor,
        ] {
            let got = vol.sample::<4>(p, mode);
            assert!(
                got.coeffs.iter().all(|c| c.max_element() < 1.0 + 1e-3),
                "{mode:?} at {p} used the invalid sample: {got:?}"
            );
        }
    }
}

#[test]
fn outside_the_bounds_clamps_then_blends_into_the_fallback() {
    let data = build(|_, _| false, linear, Encoding::F32);
    let bytes = load(&data);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let edge = MIN + Vec3::new(4.0, 1.0, 1.0);
    let inside = vol.sample::<4>(edge, Mode::Trilinear);
    assert_eq!(
        vol.sample::<4>(edge + Vec3::X * 3.0, Mode::Trilinear),
        inside,
        "clamped to the boundary"
    );
    let sky = Fallback {
        sh: ShRgbL1::constant(Vec3::splat(9.0)),
        blend_distance: 2.0,
    };
    let half = vol.sample_with_fallback(edge + Vec3::X, Mode::Trilinear, &sky);
    let want = inside.lerp(&sky.sh, 0.5);
    for i in 0..4 {
        assert!((half[i] - want[i]).abs().max_element() < 1e-5);
    }
    assert_eq!(
        vol.sample_with_fallback(edge + Vec3::X * 5.0, Mode::Trilinear, &sky),
        sky.sh
    );
    assert_eq!(
        vol.sample_with_fallback(edge, Mode::Trilinear, &sky),
        inside
    );
}

#[test]
fn half_float_volumes_sample_within_their_precision() {
    let data = build(mixed, linear, Encoding::F16);
    let bytes = load(&data);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    for p in points(300, 5) {
        let want = field_at(p);
        let got = vol.sample::<4>(p, Mode::Trilinear);
        for i in 0..4 {
            assert!(
                (got[i] - want[i]).abs().max_element() < 4e-3 * (1.0 + want[i].abs().max_element())
            );
        }
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig { cases: 48, failure_persistence: None, ..Default::default() })]

    /// On random octrees: every point inside lies in exactly one leaf (the one `locate`
    /// returns), corner weights are non-negative and sum to one in every mode, and samples
    /// are finite.
    #[test]
    fn random_octrees_locate_and_weigh_consistently(seed in proptest::prelude::any::<u64>()) {
        let refine = move |level: u8, min: Vec3| {
            let h = (min.x * 73.0 + min.y * 151.0 + min.z * 313.0) as i64 as u64 ^ seed ^ (level as u64 * 0x9E37);
            h.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 62 == 0
        };
        let data = build(refine, linear, Encoding::F16);
        let bytes = load(&data);
        let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
        // Leaf boxes, recomputed independently by walking the tree.
        let mut boxes = Vec::new();
        let mut stack: Vec<(u32, Vec3, f32)> = (0..2).map(|i| (i, MIN + Vec3::X * ROOT_CELL * i as f32, ROOT_CELL)).collect();
        while let Some((i, min, size)) = stack.pop() {
            let n = vol.file().nodes()[i as usize];
            if n.first_child == NO_CHILD {
                boxes.push((i, min, size));
            } else {
                for k in 0..8u32 {
                    let o = Vec3::new((k & 1) as f32, ((k >> 1) & 1) as f32, ((k >> 2) & 1) as f32) * size / 2.0;
                    stack.push((n.first_child + k, min + o, size / 2.0));
                }
            }
        }
        for p in points(64, seed) {
            let containing: Vec<u32> = boxes
                .iter()
                .filter(|(_, min, size)| p.cmpgt(*min).all() && p.cmplt(*min + *size).all())
                .map(|b| b.0)
                .collect();
            let leaf = vol.locate(p);
            proptest::prop_assert!(containing.len() <= 1);
            if containing.len() == 1 {
                proptest::prop_assert_eq!(containing[0], leaf.node);
            }
            for mode in [Mode::Nearest, Mode::Trilinear, Mode::InverseDistance, Mode::Taylor] {
                let cw = vol.corner_weights(p, mode);
                let sum: f32 = cw.weights.iter().sum();
                proptest::prop_assert!(cw.weights.iter().all(|w| *w >= 0.0 && w.is_finite()));
                proptest::prop_assert!((sum - 1.0).abs() < 1e-5, "{:?}: weights sum to {}", mode, sum);
                proptest::prop_assert!(vol.sample::<4>(p, mode).is_finite());
            }
        }
    }
}
