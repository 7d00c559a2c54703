//! Point location and sampling on octrees built from analytic fields.

use irv_format::layout::{NO_CHILD, validity};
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

/// Its gradient, one block per axis (the file's layout).
fn linear_gradient() -> Vec<f32> {
    let k = 0..(BANDS * BANDS * 3) as usize;
    let x = k.clone().map(|_| 0.3);
    let y = k.clone().map(|k| -0.2 + 0.01 * k as f32);
    let z = k.map(|k| 0.05 * k as f32);
    x.chain(y).chain(z).collect()
}

/// Builds an octree over the root grid, refining cells for which `refine(level, min)` is
/// true, with shared corners, links and junctions from `irv_format::build_octree`.
fn build(
    refine: impl Fn(u8, Vec3) -> bool,
    field: impl Fn(Vec3) -> Vec<f32>,
    encoding: Encoding,
) -> VolumeData {
    let max = MIN + Vec3::new(DIMS[0] as f32, DIMS[1] as f32, DIMS[2] as f32) * ROOT_CELL;
    let tree = irv_format::build_octree(
        MIN.to_array(),
        max.to_array(),
        DIMS,
        MAX_LEVEL,
        |l, min, _| refine(l, Vec3::from_array(min)),
    )
    .unwrap();
    let (nodes, links, positions) = (tree.nodes, tree.links, tree.positions);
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
        links,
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
        visibility: None,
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
fn taylor_extrapolates_each_sample_by_its_own_gradient() {
    // With per-sample gradients that vary, Taylor mode is the linear scheme plus
    // Σ_j w_j ∇c_j · (p - x_j) over the samples it uses; recompute that sum here.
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
    let mut linked = 0;
    for p in points(300, 6) {
        let st = vol.stencil(p, Mode::Trilinear);
        linked += (st.len > 8) as usize;
        let mut want = vol.sample::<4>(p, Mode::Trilinear);
        for j in 0..st.len {
            let s = st.samples[j] as usize;
            let d = p - Vec3::from_array(vol.file().positions()[s]);
            for i in 0..4 {
                for c in 0..3 {
                    let g = |a: usize| grad(s, (a * (BANDS * BANDS) as usize + i) * 3 + c);
                    want[i][c] += st.weights[j] * (g(0) * d.x + g(1) * d.y + g(2) * d.z);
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
    assert!(
        linked > 10,
        "the walk must reach leaves with links: {linked}"
    );
}

#[test]
fn nearest_and_inverse_distance_return_sample_values_and_convex_blends() {
    let data = build(mixed, linear, Encoding::F32);
    let bytes = load(&data);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    for p in points(500, 3) {
        let st = vol.stencil(p, Mode::Trilinear);
        let values: Vec<ShRgbL1> = st.samples[..st.len]
            .iter()
            .map(|&s| field_at(Vec3::from_array(vol.file().positions()[s as usize])))
            .collect();
        let near = vol.sample::<4>(p, Mode::Nearest);
        assert!(
            values
                .iter()
                .any(|c| (c[0] - near[0]).abs().max_element() < 1e-5),
            "nearest is a sample value"
        );
        // Inverse distance is a convex combination: within the samples' range per channel.
        let idw = vol.stencil(p, Mode::InverseDistance);
        assert!(idw.weights.iter().all(|w| *w >= 0.0));
        let idw = vol.sample::<4>(p, Mode::InverseDistance);
        for ch in 0..3 {
            let lo = values
                .iter()
                .map(|c| c[0][ch])
                .fold(f32::INFINITY, f32::min);
            let hi = values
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
            Mode::Tricubic,
        ] {
            let got = vol.sample::<4>(p, mode);
            assert!(
                got.coeffs.iter().all(|c| c.max_element() < 1.0 + 1e-3),
                "{mode:?} at {p} used the invalid sample: {got:?}"
            );
        }
    }
}

/// Dilated samples (inside geometry, filled in from neighbours on both sides of a wall)
/// count only where no traced sample of the stencil carries weight; a cell whose corners
/// are all dilated uses them.
#[test]
fn dilated_samples_count_only_where_no_traced_sample_does() {
    // One dilated sample with an absurd value in a constant field.
    let mut data = build(|_, _| false, |_| vec![1.0; 12], Encoding::F32);
    data.gradients = None;
    data.validity[0] = validity::VALID | validity::DILATED;
    let Coefficients::F32(ref mut v) = data.coefficients else {
        unreachable!()
    };
    v[..12].iter_mut().for_each(|x| *x = 1e6);
    let bytes = load(&data);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    for p in points(200, 5) {
        for mode in Mode::ALL {
            let got = vol.sample::<4>(p, mode);
            assert!(
                got.coeffs.iter().all(|c| c.max_element() < 1.0 + 1e-3),
                "{mode:?} at {p} used the dilated sample: {got:?}"
            );
        }
    }
    // A cell of dilated corners (value 2) inside a traced field (value 1): inside it
    // the dilated values are all there is.
    let mut data = build(|_, _| false, |_| vec![1.0; 12], Encoding::F32);
    data.gradients = None;
    let corners = data.nodes[0].corners;
    let Coefficients::F32(ref mut v) = data.coefficients else {
        unreachable!()
    };
    for &c in &corners {
        data.validity[c as usize] = validity::VALID | validity::DILATED;
        v[12 * c as usize..12 * c as usize + 12]
            .iter_mut()
            .for_each(|x| *x = 2.0);
    }
    let bytes = load(&data);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let lo = Vec3::from_array(data.positions[corners[0] as usize]);
    let hi = Vec3::from_array(data.positions[corners[7] as usize]);
    let inside = lo.lerp(hi, 0.37);
    for mode in Mode::ALL {
        let got = vol.sample::<4>(inside, mode).coeffs[0];
        assert!(
            (got - Vec3::splat(2.0)).abs().max_element() < 1e-5,
            "{mode:?}: {got}"
        );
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

/// An f16 file samples as the f32 file of the same (decoded) values does, in every mode
/// and through both kernels (the dense one for `N` up to the file's coefficients, the
/// general one past them); only the rounding of the blend may differ.
#[test]
fn half_float_files_blend_as_their_decoded_values_do() {
    let half = build(mixed, linear, Encoding::F16);
    let Coefficients::F16(bits) = &half.coefficients else {
        panic!("built as f16");
    };
    let decoded: Vec<f32> = bits.iter().map(|h| irv_sh::half::f16_to_f32(*h)).collect();
    let mut full = half.clone();
    full.coefficients = Coefficients::F32(decoded);
    let (a, b) = (load(&half), load(&full));
    let (vh, vf) = (
        Volume::from_bytes(a.as_bytes()).unwrap(),
        Volume::from_bytes(b.as_bytes()).unwrap(),
    );
    for p in points(200, 11) {
        for mode in Mode::ALL {
            let (h4, f4) = (vh.sample::<4>(p, mode), vf.sample::<4>(p, mode));
            let (h9, f9) = (vh.sample::<9>(p, mode), vf.sample::<9>(p, mode));
            for i in 0..4 {
                let tol = 1e-5 * (1.0 + f4[i].abs().max_element());
                assert!(
                    (h4[i] - f4[i]).abs().max_element() <= tol,
                    "{mode:?} {p}: {} vs {}",
                    h4[i],
                    f4[i]
                );
                assert!(
                    (h9[i] - f9[i]).abs().max_element() <= tol,
                    "{mode:?} {p} (N = 9)"
                );
            }
        }
    }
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
            for mode in Mode::ALL {
                let st = vol.stencil(p, mode);
                let sum: f32 = st.weights[..st.len].iter().sum();
                proptest::prop_assert!(st.weights.iter().all(|w| w.is_finite()));
                proptest::prop_assert!((sum - 1.0).abs() < 1e-5, "{:?}: weights sum to {}", mode, sum);
                proptest::prop_assert!(vol.sample::<4>(p, mode).is_finite());
            }
        }
    }
}

/// Random refinement from a seed: the roots always split, then 40% of the cells per level.
fn random_refine(seed: u64) -> impl Fn(u8, Vec3) -> bool {
    move |level: u8, min: Vec3| {
        let mut h = ((min.x * 64.0) as i64 as u64) << 8
            ^ ((min.y * 64.0) as i64 as u64) << 24
            ^ ((min.z * 64.0) as i64 as u64) << 40
            ^ seed.wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ level as u64;
        // SplitMix64 finaliser.
        h = (h ^ (h >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        h = (h ^ (h >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        level == 0 || (h ^ (h >> 31)) % 5 < 2
    }
}

/// Values with no structure at all: a hash of the position per coefficient and channel.
fn rough(p: Vec3) -> Vec<f32> {
    let key =
        (p.x.to_bits() as u64) << 1 ^ (p.y.to_bits() as u64) << 21 ^ (p.z.to_bits() as u64) << 41;
    (0..(BANDS * BANDS * 3) as u64)
        .map(|k| {
            let h =
                (key ^ k.wrapping_mul(0xD6E8_FEB8_6659_FD93)).wrapping_mul(0x2545_F491_4F6C_DD1D);
            0.5 + (h >> 40) as f32 / (1u64 << 24) as f32
        })
        .collect()
}

/// Rough values, with rough gradients on two samples in three.
fn rough_volume(seed: u64) -> VolumeData {
    let mut data = build(random_refine(seed), rough, Encoding::F32);
    let per = (BANDS * BANDS * 9) as usize;
    let chosen: Vec<u32> = (0..data.positions.len() as u32)
        .filter(|s| s % 3 != 0)
        .collect();
    data.gradients = Some(Gradients {
        values: chosen
            .iter()
            .flat_map(|&s| {
                (0..per).map(move |j| ((s as usize * 37 + j * 11) % 17) as f32 * 0.1 - 0.8)
            })
            .collect(),
        samples: chosen,
    });
    data
}

/// The largest change between consecutive points along `lines`, `steps` per line.
fn largest_jump(vol: &Volume<'_>, mode: Mode, lines: &[(Vec3, Vec3)], steps: usize) -> f32 {
    let mut worst = 0.0f32;
    for &(a, b) in lines {
        let mut prev = vol.sample::<4>(a, mode);
        for k in 1..=steps {
            let cur = vol.sample::<4>(a.lerp(b, k as f32 / steps as f32), mode);
            for i in 0..4 {
                worst = worst.max((cur[i] - prev[i]).abs().max_element());
            }
            prev = cur;
        }
    }
    worst
}

fn random_lines(seed: u64, n: usize) -> Vec<(Vec3, Vec3)> {
    let p = points(2 * n, seed);
    (0..n).map(|i| (p[2 * i], p[2 * i + 1])).collect()
}

#[test]
fn no_popping_across_levels_in_every_continuous_mode() {
    // Steps 8x smaller must give jumps about 8x smaller: the signature of a continuous
    // function. A discontinuity keeps the largest jump near its height.
    for seed in [1u64, 2, 3] {
        let data = rough_volume(seed);
        let levels: std::collections::BTreeSet<u8> = data.nodes.iter().map(|n| n.level).collect();
        assert!(levels.len() >= 3, "mixed levels needed: {levels:?}");
        assert!(!data.links.is_empty());
        let bytes = load(&data);
        let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
        let lines = random_lines(seed + 100, 12);
        for mode in [
            Mode::Trilinear,
            Mode::InverseDistance,
            Mode::Taylor,
            Mode::Tricubic,
        ] {
            let coarse = largest_jump(&vol, mode, &lines, 500);
            let fine = largest_jump(&vol, mode, &lines, 4000);
            println!(
                "seed {seed} {mode:?}: largest jump {coarse:.2e} at 1/500, {fine:.2e} at 1/4000"
            );
            assert!(
                coarse > 0.0 && fine < 0.3 * coarse,
                "{mode:?} pops: {coarse} then {fine}"
            );
        }
    }
}

#[test]
fn without_links_or_junctions_the_same_walk_pops() {
    // The check above can fail: strip the links and trilinear jumps at level changes
    // (nearest always does).
    let mut data = rough_volume(1);
    data.links.clear();
    for n in &mut data.nodes {
        n.link_count = 0;
        n.first_link = 0;
    }
    let bytes = load(&data);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let lines = random_lines(101, 12);
    for mode in [Mode::Trilinear, Mode::Nearest] {
        let coarse = largest_jump(&vol, mode, &lines, 500);
        let fine = largest_jump(&vol, mode, &lines, 4000);
        assert!(fine > 0.5 * coarse, "{mode:?}: {coarse} then {fine}");
    }
    // With links but without junction bits, tricubic's Hermite part pops where levels meet.
    let mut data = rough_volume(1);
    data.nodes.iter_mut().for_each(|n| n.junctions = 0);
    let bytes = load(&data);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let coarse = largest_jump(&vol, Mode::Tricubic, &lines, 500);
    let fine = largest_jump(&vol, Mode::Tricubic, &lines, 4000);
    assert!(
        fine > 0.5 * coarse,
        "tricubic without junctions: {coarse} then {fine}"
    );
}

/// Cubic along each axis plus trilinear cross terms, per coefficient and channel, with
/// its exact gradient.
fn axis_cubic(p: Vec3) -> Vec<f32> {
    (0..(BANDS * BANDS * 3) as usize)
        .map(|k| {
            let c = 0.1 * (k as f32 + 1.0);
            let q = p - MIN;
            1.0 + c * q.x * q.x * q.x - 0.3 * q.y * q.y * q.y + 0.2 * c * q.z * q.z * q.z
                - 0.5 * q.x * q.x
                + c * q.x * q.y * q.z
                - 0.2 * q.y * q.z
        })
        .collect()
}

fn axis_cubic_gradient(p: Vec3) -> Vec<f32> {
    let q = p - MIN;
    let per_axis = |a: usize| {
        (0..(BANDS * BANDS * 3) as usize).map(move |k| {
            let c = 0.1 * (k as f32 + 1.0);
            [
                3.0 * c * q.x * q.x - q.x + c * q.y * q.z,
                -0.9 * q.y * q.y + c * q.x * q.z - 0.2 * q.z,
                0.6 * c * q.z * q.z + c * q.x * q.y - 0.2 * q.y,
            ][a]
        })
    };
    per_axis(0).chain(per_axis(1)).chain(per_axis(2)).collect()
}

fn with_exact_gradients(mut data: VolumeData, g: impl Fn(Vec3) -> Vec<f32>) -> VolumeData {
    let n = data.positions.len();
    data.gradients = Some(Gradients {
        samples: (0..n as u32).collect(),
        values: data
            .positions
            .iter()
            .flat_map(|p| g(Vec3::from_array(*p)))
            .collect(),
    });
    data
}

fn values_at(p: Vec3, f: &impl Fn(Vec3) -> Vec<f32>) -> ShRgbL1 {
    let v = f(p);
    ShRgbL1::new(std::array::from_fn(|i| {
        Vec3::new(v[3 * i], v[3 * i + 1], v[3 * i + 2])
    }))
}

#[test]
fn tricubic_is_exact_for_cubics_along_axes() {
    // A uniform level-2 grid: no junctions anywhere.
    let data = with_exact_gradients(
        build(|l, _| l < 2, axis_cubic, Encoding::F32),
        axis_cubic_gradient,
    );
    let bytes = load(&data);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let mut trilinear_err = 0.0f32;
    for p in points(1000, 7) {
        let want = values_at(p, &axis_cubic);
        let got = vol.sample::<4>(p, Mode::Tricubic);
        let lin = vol.sample::<4>(p, Mode::Trilinear);
        for i in 0..4 {
            let scale = 1.0 + want[i].abs().max_element();
            assert!(
                (got[i] - want[i]).abs().max_element() < 2e-5 * scale,
                "at {p}: {} vs {}",
                got[i],
                want[i]
            );
            trilinear_err = trilinear_err.max((lin[i] - want[i]).abs().max_element() / scale);
        }
    }
    assert!(
        trilinear_err > 1e-3,
        "the field must not be trilinear: {trilinear_err}"
    );

    // On a mixed tree: exact in leaves that touch no level change, linear-exact everywhere.
    let data = with_exact_gradients(build(mixed, axis_cubic, Encoding::F32), axis_cubic_gradient);
    let bytes = load(&data);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let mut checked = 0;
    for p in points(2000, 8) {
        let node = vol.file().nodes()[vol.locate(p).node as usize];
        if node.junctions != 0 || node.link_count != 0 {
            continue;
        }
        checked += 1;
        let want = values_at(p, &axis_cubic);
        let got = vol.sample::<4>(p, Mode::Tricubic);
        for i in 0..4 {
            assert!(
                (got[i] - want[i]).abs().max_element() < 2e-5 * (1.0 + want[i].abs().max_element())
            );
        }
    }
    assert!(checked > 200, "{checked}");
    let data = build(mixed, linear, Encoding::F32);
    let bytes = load(&data);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    for p in points(1000, 9) {
        let want = field_at(p);
        let got = vol.sample::<4>(p, Mode::Tricubic);
        for i in 0..4 {
            assert!((got[i] - want[i]).abs().max_element() < 1e-4, "{p}");
        }
    }
}

#[test]
fn tricubic_without_gradients_is_trilinear() {
    // Secants for missing gradients and twists from the corner values reproduce the
    // trilinear interpolant exactly, whatever the values.
    let mut data = build(|l, _| l < 1, rough, Encoding::F32);
    data.gradients = None;
    let bytes = load(&data);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    for p in points(500, 10) {
        let a = vol.sample::<4>(p, Mode::Tricubic);
        let b = vol.sample::<4>(p, Mode::Trilinear);
        for i in 0..4 {
            assert!(
                (a[i] - b[i]).abs().max_element() < 1e-5,
                "{p}: {} vs {}",
                a[i],
                b[i]
            );
        }
    }
}

#[test]
fn fused_and_portable_kernels_agree() {
    let data = rough_volume(6);
    let bytes = load(&data);
    let fused = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let portable = fused.clone().with_portable_kernel();
    assert!(!portable.uses_fused_kernel());
    // Where the CPU has no AVX2 both run the portable kernel and agree exactly.
    for mode in Mode::ALL {
        for p in points(500, 21) {
            let (a, b) = (fused.sample::<4>(p, mode), portable.sample::<4>(p, mode));
            for i in 0..4 {
                let scale = 1.0 + b[i].abs().max_element();
                assert!(
                    (a[i] - b[i]).abs().max_element() <= 1e-5 * scale,
                    "{mode:?} at {p}: {} vs {}",
                    a[i],
                    b[i]
                );
            }
        }
    }
}

#[test]
fn batch_matches_scalar_queries() {
    let data = rough_volume(4);
    let bytes = load(&data);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    // Random points, a walk (leaf reuse), and points outside the bounds.
    let mut pts = points(300, 11);
    pts.extend(
        (0..300).map(|i| {
            MIN + Vec3::new(0.01, 0.3, 0.7) + Vec3::new(1.0, 0.3, 0.2) * (i as f32 * 0.013)
        }),
    );
    pts.extend([
        Vec3::splat(-50.0),
        Vec3::splat(50.0),
        Vec3::new(f32::NAN, 0.0, 1.0),
    ]);
    let (x, y, z): (Vec<f32>, Vec<f32>, Vec<f32>) = (
        pts.iter().map(|p| p.x).collect(),
        pts.iter().map(|p| p.y).collect(),
        pts.iter().map(|p| p.z).collect(),
    );
    for mode in Mode::ALL {
        let mut out = vec![ShRgbL1::ZERO; pts.len()];
        vol.sample_batch(&x, &y, &z, mode, &mut out).unwrap();
        for (p, got) in pts.iter().zip(&out) {
            let want = vol.sample::<4>(*p, mode);
            assert!(got.is_finite(), "{mode:?} {p}");
            for i in 0..4 {
                assert!(
                    (got[i] - want[i]).abs().max_element()
                        < 1e-4 * (1.0 + want[i].abs().max_element()),
                    "{mode:?} at {p}: {} vs {}",
                    got[i],
                    want[i]
                );
            }
        }
    }
    let mut out = vec![ShRgbL1::ZERO; 3];
    let e = vol
        .sample_batch(&x[..3], &y[..2], &z[..3], Mode::Trilinear, &mut out)
        .unwrap_err();
    assert!(e.to_string().contains("2 y"), "{e}");
}

#[test]
fn object_lighting_extrapolates_linear_fields_exactly() {
    let data = build(mixed, linear, Encoding::F32);
    let bytes = load(&data);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let g = linear_gradient();
    let per_axis = (BANDS * BANDS * 3) as usize;
    for (k, c) in points(50, 12).into_iter().enumerate() {
        let mode = [Mode::Trilinear, Mode::Taylor, Mode::Tricubic][k % 3];
        let obj = vol.object_lighting::<4>(c, mode);
        let want = field_at(c);
        for i in 0..4 {
            assert!((obj.sh[i] - want[i]).abs().max_element() < 1e-4);
            for a in 0..3 {
                let exact = Vec3::from_slice(&g[a * per_axis + 3 * i..a * per_axis + 3 * i + 3]);
                assert!(
                    (obj.gradient[a][i] - exact).abs().max_element() < 2e-3,
                    "{mode:?} at {c}: d/d{a} of {i}: {} vs {exact}",
                    obj.gradient[a][i]
                );
            }
        }
        // A vertex half a metre away: the extrapolation is the field there.
        let v = c + Vec3::new(0.3, -0.2, 0.4);
        let ext = obj.extrapolate(v);
        let want = field_at(v);
        for i in 0..4 {
            assert!((ext[i] - want[i]).abs().max_element() < 2e-3);
        }
    }
}

#[test]
fn object_constants_evaluate_like_the_sh() {
    // L2 volume with a linear field: the packed constants, extrapolated to a vertex and
    // evaluated as the shader does, give the SH irradiance of the field at that vertex.
    let mut data = build(mixed, linear, Encoding::F32);
    let l2: Vec<f32> = data
        .positions
        .iter()
        .flat_map(|p| {
            let p = Vec3::from_array(*p);
            (0..27).map(move |k| {
                1.0 + 0.02 * k as f32 + 0.1 * p.x - 0.05 * (k % 5) as f32 * p.y + 0.03 * p.z
            })
        })
        .collect();
    data.bands = 3;
    data.coefficients = Coefficients::encode(&l2, 3, Encoding::F32).0;
    data.gradients = None;
    let bytes = load(&data);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    for c in points(20, 13) {
        let obj = vol.object_lighting::<9>(c, Mode::Trilinear);
        let k = obj.constants();
        let floats = k.to_floats();
        assert_eq!(floats.len(), 116);
        assert_eq!(
            &floats[..3],
            &c.clamp(MIN, MIN + Vec3::new(4.0, 2.0, 2.0)).to_array()
        );
        for (v, nrm) in [
            (c + Vec3::new(0.2, 0.1, -0.3), Vec3::Y),
            (c, Vec3::new(0.6, 0.0, -0.8)),
        ] {
            let want = obj.extrapolate(v).irradiance(nrm);
            let got = k.irradiance(v, nrm);
            assert!(
                (got - want).abs().max_element() < 1e-4 * (1.0 + want.abs().max_element()),
                "{got} vs {want}"
            );
        }
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig { cases: 64, failure_persistence: None, ..Default::default() })]

    /// Files can be valid yet inconsistent: links that no finer neighbour put there,
    /// wrong junction bits, links naming far-away samples. Every mode must still return
    /// finite values without panicking.
    #[test]
    fn inconsistent_links_and_junctions_never_panic(seed in proptest::prelude::any::<u64>()) {
        let mut data = rough_volume(seed % 7);
        let mut s = seed;
        let mut next = move || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            s >> 16
        };
        let n = data.positions.len() as u64;
        let one = irv_format::layout::LINK_ONE;
        let mut links = Vec::new();
        for node in data.nodes.iter_mut() {
            node.junctions = next() as u8;
            if node.first_child != NO_CHILD || node.level >= MAX_LEVEL || next() % 3 != 0 {
                node.link_count = 0;
                node.first_link = 0;
                continue;
            }
            let first = links.len();
            // Up to MAX_LINKS + 8 links, so the cap is exercised too.
            let count = next() % (irv_runtime::MAX_LINKS as u64 + 8);
            for _ in 0..count {
                let depth = 1 + (next() % (MAX_LEVEL - node.level) as u64) as u32;
                let cells = 1u64 << depth;
                let face = (next() % 3) as usize;
                let mut local = [0u32; 3];
                for (a, c) in local.iter_mut().enumerate() {
                    let k = if a == face { if next() % 2 == 0 { 0 } else { cells } } else { 1 + next() % (cells - 1).max(1) };
                    *c = (k.min(cells) * (one as u64 / cells)) as u32;
                }
                links.push(irv_format::layout::Link { sample: (next() % n) as u32, local });
            }
            links[first..].sort_by_key(|l| l.depth());
            node.first_link = first as u32;
            node.link_count = (links.len() - first) as u16;
        }
        data.links = links;
        proptest::prop_assert!(data.links.len() > 8, "the case must have links: {}", data.links.len());
        // Every link obeys the format's rules (on a face, never a corner, within the
        // maximum level, sorted), so the file is valid, just inconsistent.
        let bytes = AlignedBytes::copy_from(&irv_format::to_bytes(&data).unwrap());
        let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
        for p in points(48, seed) {
            for mode in Mode::ALL {
                let sh = vol.sample::<4>(p, mode);
                proptest::prop_assert!(sh.is_finite(), "{:?} at {}", mode, p);
            }
        }
    }
}

#[test]
fn a_cursor_outlives_its_volume_in_reused_memory() {
    // Two files of the same size and tree, the second with other values and invalid
    // samples, read from the same memory one after the other: the node arrays share an
    // address, so only the volume's identity tells the cursor's leaf (and what it knows
    // about it) apart.
    let a = rough_volume(31);
    let mut b = a.clone();
    let (coefficients, _) = Coefficients::encode(
        &(0..a.positions.len() * (BANDS * BANDS * 3) as usize)
            .map(|k| 2.0 + (k % 5) as f32)
            .collect::<Vec<_>>(),
        BANDS,
        Encoding::F32,
    );
    b.coefficients = coefficients;
    for (s, v) in b.validity.iter_mut().enumerate() {
        if s % 4 == 1 {
            *v = 0;
        }
    }
    let (bytes_a, bytes_b) = (to_bytes(&a).unwrap(), to_bytes(&b).unwrap());
    assert_eq!(bytes_a.len(), bytes_b.len());
    // 16-byte aligned storage the test rewrites in place.
    let mut storage = vec![0u128; bytes_a.len().div_ceil(16)];
    let view = |storage: &mut Vec<u128>, bytes: &[u8]| {
        // SAFETY: `storage` holds at least `bytes.len()` bytes; u128 has no invalid bit
        // patterns and u8 no alignment.
        let raw = unsafe {
            std::slice::from_raw_parts_mut(storage.as_mut_ptr().cast::<u8>(), bytes.len())
        };
        raw.copy_from_slice(bytes);
    };
    for mode in Mode::ALL {
        for (start, end) in random_lines(3, 32) {
            let mut cursor = irv_runtime::Cursor::default();
            let p = start.lerp(end, 0.3);
            view(&mut storage, &bytes_a);
            let first = {
                // SAFETY: as above, read-only while the volume lives.
                let raw = unsafe {
                    std::slice::from_raw_parts(storage.as_ptr().cast::<u8>(), bytes_a.len())
                };
                let vol = Volume::from_bytes(raw).unwrap();
                let got = vol.sample_at_cursor::<4>(&mut cursor, p, mode);
                (vol.file().nodes().as_ptr() as usize, got)
            };
            view(&mut storage, &bytes_b);
            // SAFETY: as above.
            let raw =
                unsafe { std::slice::from_raw_parts(storage.as_ptr().cast::<u8>(), bytes_b.len()) };
            let vol = Volume::from_bytes(raw).unwrap();
            assert_eq!(vol.file().nodes().as_ptr() as usize, first.0);
            let q = start.lerp(end, 0.3001);
            let got = vol.sample_at_cursor::<4>(&mut cursor, q, mode);
            assert_eq!(got, vol.sample::<4>(q, mode), "{mode:?} at {q}");
            assert_ne!(got, first.1, "{mode:?} at {q}: the first file's value");
        }
    }
}

#[test]
fn a_cursor_walk_equals_fresh_queries() {
    // Rough values and gradients on a random octree: walks in small steps stay in a leaf
    // for several queries, cross faces and levels, and leave the bounds.
    let data = rough_volume(21);
    let bytes = load(&data);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let other_data = rough_volume(22);
    let other_bytes = load(&other_data);
    let other = Volume::from_bytes(other_bytes.as_bytes()).unwrap();
    let mut reused = 0usize;
    for mode in [
        Mode::Nearest,
        Mode::Trilinear,
        Mode::InverseDistance,
        Mode::Taylor,
        Mode::Tricubic,
    ] {
        for (a, b) in random_lines(5, 20) {
            let (a, b) = (a * 1.2 - 0.1, b * 1.2 - 0.1);
            let mut cursor = irv_runtime::Cursor::default();
            for k in 0..=200 {
                let p = a.lerp(b, k as f32 / 200.0);
                let before = cursor;
                let got = vol.sample_at_cursor::<4>(&mut cursor, p, mode);
                reused += (before == cursor && k > 0) as usize;
                let want = vol.sample::<4>(p, mode);
                for i in 0..4 {
                    let d = (got[i] - want[i]).abs().max_element();
                    assert!(d <= 1e-5, "{mode:?} at {p}: coefficient {i} differs by {d}");
                }
            }
            // A cursor from another volume is recognised and replaced, not trusted.
            let p = a.lerp(b, 0.5);
            let got = other.sample_at_cursor::<4>(&mut cursor, p, mode);
            assert_eq!(got, other.sample::<4>(p, mode));
        }
    }
    assert!(reused > 5000, "the cursor was reused {reused} times");
}
