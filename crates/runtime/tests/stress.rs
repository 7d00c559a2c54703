//! Numerical stress cases for the runtime (issue 9): octrees at the format's deepest
//! level (20: a 1 km root cell down to 1 mm leaves), volumes 10^5 m from the origin,
//! NaN and infinite query points, and the f16 / 8-bit encodings at their extremes. Each
//! case states what it checks and the bound it holds.

use irv_format::layout::{MAX_LEVEL, NO_CHILD, validity};
use irv_format::{AlignedBytes, Coefficients, EncodeReport, Encoding, Metadata, VolumeData};
use irv_runtime::{Mode, Volume};
use irv_sh::glam::Vec3;

const BANDS: u32 = 2;

/// Value of coefficient-channel `k` of a field linear in position: `1 + k/10 + g·(p − o)`
/// with `|g| ≈ 1e-3` per metre (irradiance changing by 0.1 % per metre).
fn linear(p: Vec3, origin: Vec3, k: usize) -> f32 {
    let g = Vec3::new(1e-3, -5e-4 * (k as f32 + 1.0) / 12.0, 2e-4);
    1.0 + k as f32 * 0.1 + g.dot(p - origin)
}

/// An octree over one root cell `[min, min + size]`, refined at every level down to
/// `levels` in the cells containing `target`, filled with [`linear`].
fn refined_towards(
    min: Vec3,
    size: f32,
    levels: u8,
    target: Vec3,
    encoding: Encoding,
) -> (VolumeData, EncodeReport) {
    let max = min + Vec3::splat(size);
    let tree = irv_format::build_octree(
        min.to_array(),
        max.to_array(),
        [1, 1, 1],
        levels,
        |_, lo, size| (0..3).all(|a| lo[a] <= target[a] && target[a] <= lo[a] + size[a]),
    )
    .unwrap();
    let per = (BANDS * BANDS * 3) as usize;
    let values: Vec<f32> = tree
        .positions
        .iter()
        .flat_map(|p| (0..per).map(move |k| linear(Vec3::from_array(*p), min, k)))
        .collect();
    let (coefficients, report) = Coefficients::encode(&values, BANDS, encoding);
    let n = tree.positions.len();
    let data = VolumeData {
        bounds_min: min.to_array(),
        bounds_max: max.to_array(),
        root_dims: [1, 1, 1],
        min_level: 0,
        max_level: levels,
        bands: BANDS as u8,
        nodes: tree.nodes,
        links: tree.links,
        positions: tree.positions,
        coefficients,
        gradients: None,
        validity: vec![validity::VALID; n],
        metadata: Metadata {
            generator: "irv-runtime stress tests".into(),
            scene_hash: "0".into(),
            ..Default::default()
        },
        path: None,
        visibility: None,
    };
    (data, report)
}

fn load(v: &VolumeData) -> AlignedBytes {
    AlignedBytes::copy_from(&irv_format::to_bytes(v).unwrap())
}

/// Walks points around `target` at scales from the leaf size up; for each, checks the
/// leaf contains it and that trilinear reproduces the linear field within `bound`.
fn check_deep(vol: &Volume<'_>, min: Vec3, target: Vec3, leaf_size: f32, bound: f32) -> u8 {
    let mut deepest = 0;
    let mut worst = 0.0f32;
    let mut s = 7u64;
    let mut r = move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 40) as f32 / (1u64 << 24) as f32 - 0.5
    };
    for scale in [1.0f32, 4.0, 64.0, 1024.0, 1e5, 1e6] {
        for _ in 0..200 {
            let p = target + Vec3::new(r(), r(), r()) * (leaf_size * scale);
            let leaf = vol.locate(p);
            let node = vol.file().nodes()[leaf.node as usize];
            assert_eq!(node.first_child, NO_CHILD);
            let q = p.clamp(vol.bounds().0, vol.bounds().1);
            // The leaf's corners are f32 positions: allow their rounding (2 ULPs of the
            // coordinate) on either side.
            let slack = Vec3::splat(q.abs().max_element() * 2.0 * f32::EPSILON);
            assert!(
                q.cmpge(leaf.min - slack).all() && q.cmple(leaf.min + leaf.size + slack).all(),
                "{q} outside its leaf {leaf:?}"
            );
            deepest = deepest.max(node.level);
            let sh = vol.sample::<4>(p, Mode::Trilinear);
            for i in 0..4 {
                for c in 0..3 {
                    let want = linear(q, min, 3 * i + c);
                    worst = worst.max((sh[i][c] - want).abs());
                }
            }
        }
    }
    println!("deepest leaf level {deepest}, worst trilinear error {worst:e} (bound {bound:e})");
    assert!(worst <= bound, "trilinear error {worst} > {bound}");
    deepest
}

#[test]
fn an_octree_twenty_levels_deep_from_a_kilometre_to_a_millimetre() {
    // Checks: a 1 km root cell refined 20 times towards one point (leaves of 0.95 mm
    // there, 1 km far from it) validates, every point near that point and far from it
    // resolves to the leaf that contains it, and level 20 is reached.
    // Bound: trilinear reproduces a linear field exactly in exact arithmetic; in f32 the
    // corners and the query carry 2 ULPs of position at 1 km (1.2e-4 m), worth
    // 3 · 1.1e-3 /m · 1.2e-4 m ≈ 4e-7 of the field, and the values (≈ 1.6) their own
    // rounding, 2e-7: 4e-6 leaves 6x headroom. (A wrong descent is caught by the
    // containment check, not by this bound.)
    let min = Vec3::new(-500.0, 0.0, -500.0);
    let target = Vec3::new(123.456, 789.012, -345.678);
    let (data, _) = refined_towards(min, 1000.0, MAX_LEVEL, target, Encoding::F32);
    let bytes = load(&data);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let leaf = 1000.0 / (1u32 << MAX_LEVEL) as f32;
    let deepest = check_deep(&vol, min, target, leaf, 4e-6);
    assert_eq!(deepest, MAX_LEVEL);
}

#[test]
fn a_volume_1e5_m_from_the_origin_locates_and_interpolates() {
    // Checks: the same kind of octree (10 levels, 100 m root cell, 10 cm leaves at the
    // target) 10^5 m from the origin along a diagonal: points resolve to their leaves
    // and trilinear reproduces the linear field.
    // Bound: positions there are f32 with 7.8e-3 m ULPs, so a query point and the corners
    // carry ±3.9e-3 m: with |g| ≤ 1.1e-3 per metre per axis, ≤ 3·1.1e-3·7.8e-3 ≈ 2.6e-5
    // from positions, plus the values' f32 rounding: 3e-5 in all.
    let min = Vec3::new(1e5, -1e5, 1e5);
    let target = min + Vec3::new(37.3, 61.9, 12.4);
    let (data, _) = refined_towards(min, 100.0, 10, target, Encoding::F32);
    let bytes = load(&data);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let deepest = check_deep(&vol, min, target, 100.0 / 1024.0, 3e-5);
    assert_eq!(deepest, 10);
}

#[test]
fn non_finite_query_points_give_finite_boundary_values() {
    // Checks: NaN and infinite coordinates (a game's uninitialised transform) never panic
    // and never return NaN, in every mode and through the batch and cursor paths: they
    // clamp to the bounds (NaN to the minimum, ±∞ to the faces), so the result is a
    // boundary value of the volume.
    // Bound: each result equals the sample at the clamped point bit for bit.
    let min = Vec3::new(-2.0, 0.0, 1.0);
    let (data, _) = refined_towards(min, 4.0, 3, min + Vec3::splat(1.0), Encoding::F32);
    let bytes = load(&data);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let (lo, hi) = vol.bounds();
    let (nan, inf) = (f32::NAN, f32::INFINITY);
    let points = [
        (Vec3::new(nan, 1.0, 2.0), Vec3::new(lo.x, 1.0, 2.0)),
        (Vec3::new(nan, nan, nan), lo),
        (Vec3::new(inf, 1.0, -inf), Vec3::new(hi.x, 1.0, lo.z)),
        (Vec3::new(-inf, inf, nan), Vec3::new(lo.x, hi.y, lo.z)),
        (Vec3::new(-1.0, f32::MAX, 2.0), Vec3::new(-1.0, hi.y, 2.0)),
    ];
    for mode in Mode::ALL {
        let mut cursor = irv_runtime::Cursor::default();
        for (p, clamped) in points {
            let got = vol.sample::<4>(p, mode);
            assert!(
                got.coeffs.iter().all(|c| c.is_finite()),
                "{mode:?} at {p}: {got:?}"
            );
            assert_eq!(got, vol.sample::<4>(clamped, mode), "{mode:?} at {p}");
            let at_cursor = vol.sample_at_cursor::<4>(&mut cursor, p, mode);
            assert_eq!(at_cursor, got, "{mode:?} at {p} through a cursor");
            assert!(vol.irradiance(p, Vec3::Y, mode).is_finite());
        }
        let (x, y, z): (Vec<f32>, Vec<f32>, Vec<f32>) =
            points.iter().map(|(p, _)| (p.x, p.y, p.z)).fold(
                (vec![], vec![], vec![]),
                |(mut x, mut y, mut z), (a, b, c)| {
                    x.push(a);
                    y.push(b);
                    z.push(c);
                    (x, y, z)
                },
            );
        let mut out = vec![irv_sh::ShRgb::<4>::ZERO; points.len()];
        vol.sample_batch(&x, &y, &z, mode, &mut out).unwrap();
        for (k, (p, _)) in points.iter().enumerate() {
            assert_eq!(out[k], vol.sample::<4>(*p, mode), "{mode:?} batch at {p}");
        }
    }
    // A non-finite normal is the caller's: irradiance stays finite for finite SH only
    // if the normal is; what the runtime promises is finite SH, checked above.
}

#[test]
fn f16_saturates_and_8_bit_normalises_at_the_extremes() {
    // Checks the encodings at their limits, as `irv_format::encoding` documents them:
    // f16 clamps beyond ±65504 (never ∞) and counts each; below 2^-24 it rounds to zero
    // (or a subnormal). 8-bit stores L0 as f16 and each higher coefficient as a byte of
    // coefficient / (√(2l+1)·L0): zero L0 with a non-zero lobe, and ratios beyond ±1,
    // saturate and are counted; L0 beyond f16 saturates first.
    // Bounds: f16 relative error ≤ 2^-11 in the normal range, absolute ≤ 2^-25 below it;
    // 8-bit error of an in-range coefficient ≤ √(2l+1)·L0/254 (half a step).
    let per = (BANDS * BANDS * 3) as usize;
    let sample = |l0: f32, lobe: f32| -> Vec<f32> {
        (0..per)
            .map(|k| {
                if k < 3 {
                    l0
                } else {
                    lobe * (k as f32 - 6.0) / 6.0
                }
            })
            .collect()
    };
    let cases: [(f32, f32); 7] = [
        (1.0, 0.5),
        (1e6, 1e5), // beyond f16: L0 and the lobe saturate
        (65504.0, 65504.0 * 1.732),
        (1e-9, 1e-9), // below f16's smallest subnormal
        (3e-6, 1e-6), // f16 subnormals
        (0.0, 0.25),  // no L0 under a lobe: 8-bit cannot hold it
        (1.0, 3.0),   // lobe beyond √3·L0: ringing, saturates in 8-bit
    ];
    for (l0, lobe) in cases {
        let values = sample(l0, lobe);
        let (f16, report) = Coefficients::encode(&values, BANDS, Encoding::F16);
        let mut back = vec![0.0f32; per];
        f16.decode_sample(BANDS, 0, &mut back);
        let mut saturated = 0;
        for (v, b) in values.iter().zip(&back) {
            assert!(b.is_finite(), "f16 of {v} decoded to {b}");
            if v.abs() > 65504.0 {
                saturated += 1;
                assert_eq!(b.abs(), 65504.0, "{v} must clamp to the largest half");
            } else if v.abs() >= 6.103_515_6e-5 {
                assert!((b - v).abs() <= v.abs() / 2048.0, "f16 of {v}: {b}");
            } else {
                assert!((b - v).abs() <= 2.0f32.powi(-25), "f16 of {v}: {b}");
            }
        }
        assert_eq!(
            report.saturated, saturated as u64,
            "f16 saturations for L0 {l0}, lobe {lobe}"
        );

        // 8-bit's L0 is the same half float.
        let base = [back[0], back[1], back[2]];
        let (u8s, report) = Coefficients::encode(&values, BANDS, Encoding::Unorm8);
        u8s.decode_sample(BANDS, 0, &mut back);
        assert_eq!(&back[..3], &base, "8-bit L0 is f16");
        let mut saturated = values[..3].iter().filter(|v| v.abs() > 65504.0).count() as u64;
        for (k, (v, b)) in values.iter().zip(&back).enumerate().skip(3) {
            assert!(b.is_finite(), "8-bit of {v} decoded to {b}");
            let scale = 3f32.sqrt() * base[k % 3];
            if scale == 0.0 {
                if *v != 0.0 {
                    saturated += 1;
                }
                assert_eq!(*b, 0.0, "no L0: the lobe reads as zero");
            } else if v.abs() > scale {
                saturated += 1;
                assert_eq!(b.abs(), scale, "{v} clamps to ±√3·L0 = {scale}");
            } else {
                assert!(
                    (b - v).abs() <= scale / 254.0 * (1.0 + 1e-5) + scale * 1e-7,
                    "8-bit of {v} (scale {scale}): {b}"
                );
            }
        }
        assert_eq!(
            report.saturated, saturated,
            "8-bit saturations for L0 {l0}, lobe {lobe}"
        );
    }
}
