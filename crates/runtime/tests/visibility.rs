//! Visibility lattices (issue 27): a corner a surface hides gives no light, the result is
//! unchanged wherever every corner is seen, and it stays continuous in open space and
//! across the face to a leaf without a lattice.

use irv_format::layout::validity;
use irv_format::{AlignedBytes, Coefficients, Encoding, Metadata, Visibility, VolumeData};
use irv_runtime::{Mode, Volume};
use irv_sh::glam::Vec3;

/// Two unit leaves side by side along x (`[0, 2] × [0, 1]²`), L0 only, each sample's
/// value its own number so a result shows which samples it used; `wall` puts a lattice
/// of side 4 on the right leaf (x in [1, 2]) with a wall at its local x = 0.5: lattice
/// points left of it see the leaf's x-min corners, points right of it its x-max corners,
/// points on it none.
fn volume(wall: bool, all_visible: bool) -> AlignedBytes {
    let tree =
        irv_format::build_octree([0.0; 3], [2.0, 1.0, 1.0], [2, 1, 1], 0, |_, _, _| false).unwrap();
    let values: Vec<f32> = tree
        .positions
        .iter()
        .flat_map(|p| {
            let v = 1.0 + p[0] * 10.0 + p[1] * 3.0 + p[2];
            [v, v, v]
        })
        .collect();
    let side = 4usize;
    let lattice: Vec<u8> = (0..(side + 1).pow(3))
        .map(|i| {
            let x = i % (side + 1);
            if all_visible {
                0xff
            } else if x < 2 {
                0b0101_0101
            } else if x > 2 {
                0b1010_1010
            } else {
                0
            }
        })
        .collect();
    file(tree, &values, 0, wall.then_some(lattice))
}

/// The bytes of an L0 volume over `[0, 2] × [0, 1]²` of `tree` with `values`, every
/// sample valid, and `lattice` (side 4) on node 1 if given.
fn file(
    tree: irv_format::BuiltOctree,
    values: &[f32],
    max_level: u8,
    lattice: Option<Vec<u8>>,
) -> AlignedBytes {
    let n = tree.positions.len();
    let data = VolumeData {
        bounds_min: [0.0; 3],
        bounds_max: [2.0, 1.0, 1.0],
        root_dims: [2, 1, 1],
        min_level: 0,
        max_level,
        bands: 1,
        nodes: tree.nodes,
        links: tree.links,
        positions: tree.positions,
        coefficients: Coefficients::encode(values, 1, Encoding::F32).0,
        gradients: None,
        validity: vec![validity::VALID; n],
        metadata: Metadata::default(),
        path: None,
        visibility: lattice.map(|l| Visibility {
            side: 4,
            leaves: vec![(1, l)],
        }),
    };
    AlignedBytes::copy_from(&irv_format::to_bytes(&data).unwrap())
}

fn value(vol: &Volume<'_>, p: Vec3, mode: Mode) -> f32 {
    vol.sample::<1>(p, mode).coeffs[0].x
}

#[test]
fn a_hidden_corner_gives_no_light() {
    let bytes = volume(true, false);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let plain_bytes = volume(false, false);
    let plain = Volume::from_bytes(plain_bytes.as_bytes()).unwrap();
    for mode in [
        Mode::Trilinear,
        Mode::Taylor,
        Mode::Tricubic,
        Mode::InverseDistance,
    ] {
        for (y, z) in [(0.2f32, 0.7f32), (0.5, 0.5), (0.9, 0.1)] {
            // Left of the wall, up to the first lattice interval: only the x = 1 corners,
            // which hold 11 + 3y + z (11 to 15), bilinearly but for inverse distance,
            // which weights them otherwise; right of it only the x = 2 corners (21 to 25).
            for (x, near) in [(1.05f32, 11.0), (1.15, 11.0), (1.25, 11.0)]
                .into_iter()
                .chain([(1.75, 21.0), (1.85, 21.0), (1.95, 21.0)])
            {
                let p = Vec3::new(x, y, z);
                let got = value(&vol, p, mode);
                let plain = value(&plain, p, mode);
                if mode == Mode::InverseDistance {
                    assert!(
                        (near..=near + 4.0).contains(&got),
                        "{mode}: at {p} read {got}, outside the near corners' {near}..{} (plain {plain})",
                        near + 4.0
                    );
                } else {
                    let want = near + 3.0 * y + z;
                    assert!(
                        (got - want).abs() < 1e-4,
                        "{mode}: at {p} read {got}, the near corners give {want} (plain {plain})"
                    );
                }
            }
        }
    }
}

#[test]
fn a_lattice_that_sees_everything_changes_nothing() {
    let a = volume(true, true);
    let b = volume(false, true);
    let (with, without) = (
        Volume::from_bytes(a.as_bytes()).unwrap(),
        Volume::from_bytes(b.as_bytes()).unwrap(),
    );
    for mode in Mode::ALL {
        for k in 0..200 {
            let t = k as f32 / 199.0;
            let p = Vec3::new(2.0 * t, 0.3 + 0.4 * t, 0.9 - 0.8 * t);
            let (x, y) = (value(&with, p, mode), value(&without, p, mode));
            assert!(
                (x - y).abs() <= 1e-5 * y.abs(),
                "{mode} at {p}: {x} against {y}"
            );
        }
    }
}

#[test]
fn visibility_is_continuous_away_from_the_wall_and_across_the_face() {
    let bytes = volume(true, false);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    for mode in [Mode::Trilinear, Mode::Taylor, Mode::Tricubic] {
        // From the plain leaf into the lattice's, up to just before the wall's band.
        let steps = 2000;
        let mut last = value(&vol, Vec3::new(0.5, 0.4, 0.6), mode);
        for k in 1..=steps {
            let x = 0.5 + 0.95 * k as f32 / steps as f32;
            let v = value(&vol, Vec3::new(x, 0.4, 0.6), mode);
            // The field's slope is 10 per metre: a step of 0.95/2000 m moves it < 0.01.
            assert!(
                (v - last).abs() < 0.02,
                "{mode}: jump {last} -> {v} at x {x}"
            );
            last = v;
        }
    }
}

/// A leaf with a lattice takes the direct path when its corners allow it; it computes
/// what the stencil does.
#[test]
fn the_direct_path_with_a_lattice_is_the_stencil() {
    let bytes = volume(true, false);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    for mode in Mode::ALL {
        for k in 0..500 {
            let t = k as f32 / 499.0;
            let p = Vec3::new(1.0 + t, 0.1 + 0.8 * (7.0 * t).fract(), 0.9 - 0.8 * t);
            let direct = vol.sample::<1>(p, mode).coeffs[0];
            let stencil = vol
                .apply::<1, { irv_runtime::MAX_STENCIL }>(&vol.stencil(p, mode))
                .coeffs[0];
            assert!(
                (direct - stencil).abs().max_element()
                    <= 1e-5 * stencil.abs().max_element().max(1.0),
                "{mode} at {p}: {direct} against the stencil's {stencil}"
            );
        }
    }
}

/// The left unit leaf of [`volume`]'s box split once, so the right one (coarse, node 1)
/// has links on its x-min face; the finer face-centre sample holds a bump of 5 over the
/// linear values. `wall`: a lattice on the right leaf with a wall at its local x = 0.25
/// (lattice points at x index 0 see the x-min corners, at 1 none, beyond the x-max ones).
fn linked_volume(wall: bool) -> AlignedBytes {
    let tree =
        irv_format::build_octree([0.0; 3], [2.0, 1.0, 1.0], [2, 1, 1], 1, |level, min, _| {
            level == 0 && min[0] < 0.5
        })
        .unwrap();
    assert!(tree.nodes[1].link_count > 0, "the coarse leaf has links");
    let values: Vec<f32> = tree
        .positions
        .iter()
        .flat_map(|p| {
            let bump = if *p == [1.0, 0.5, 0.5] { 5.0 } else { 0.0 };
            let v = 1.0 + p[0] * 10.0 + p[1] * 3.0 + p[2] + bump;
            [v, v, v]
        })
        .collect();
    let lattice: Vec<u8> = (0..125)
        .map(|i| match i % 5 {
            0 => 0b0101_0101,
            1 => 0,
            _ => 0b1010_1010,
        })
        .collect();
    file(tree, &values, 1, wall.then_some(lattice))
}

#[test]
fn a_link_behind_a_surface_gives_no_light_and_is_whole_on_its_face() {
    let bytes = linked_volume(true);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let plain_bytes = linked_volume(false);
    let plain = Volume::from_bytes(plain_bytes.as_bytes()).unwrap();
    for mode in [Mode::Trilinear, Mode::Taylor, Mode::Tricubic] {
        for (y, z) in [(0.5f32, 0.5f32), (0.4, 0.6), (0.6, 0.45)] {
            // Beyond the wall but within the face-centre link's tent: only the x = 2
            // corners, 21 + 3y + z; without the lattice the bump comes through.
            for x in [1.3f32, 1.35, 1.45] {
                let p = Vec3::new(x, y, z);
                let got = value(&vol, p, mode);
                let want = 21.0 + 3.0 * y + z;
                assert!(
                    (got - want).abs() < 1e-4,
                    "{mode}: at {p} read {got}, want {want}"
                );
                let st = vol.stencil(p, mode);
                assert!(
                    st.weights[8..st.len].iter().all(|&w| w == 0.0),
                    "{mode}: at {p} a link behind the wall has weight"
                );
                let through = value(&plain, p, mode) - (1.0 + 10.0 * x + 3.0 * y + z);
                assert!(
                    through > 0.1,
                    "{mode}: at {p} the plain volume reads no bump"
                );
            }
            // On the face the links lie on, the coarse leaf meets its finer neighbour as
            // it does without the lattice: continuous, bump included.
            let (left, right) = (Vec3::new(0.9999, y, z), Vec3::new(1.0001, y, z));
            let (l, r) = (value(&vol, left, mode), value(&vol, right, mode));
            assert!(
                (l - r).abs() < 2e-2,
                "{mode}: {l} left of the face, {r} right"
            );
            assert!(
                (r - value(&plain, right, mode)).abs() < 2e-2,
                "{mode}: at the face {r}, without the lattice {}",
                value(&plain, right, mode)
            );
        }
    }
}
