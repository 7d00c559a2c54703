//! `build_octree` and `link_octree`: links and junctions on hand-checked trees, and
//! against a brute-force search on random ones.

mod common;

use irv_format::layout::{LINK_ONE, NO_CHILD};
use irv_format::{BuiltOctree, build_octree};

/// Two unit root cells along x; `refine` picks cells by (level, min).
fn two_roots(max_level: u8, refine: impl Fn(u8, [f32; 3]) -> bool) -> BuiltOctree {
    build_octree(
        [0.0; 3],
        [2.0, 1.0, 1.0],
        [2, 1, 1],
        max_level,
        |l, min, _| refine(l, min),
    )
    .unwrap()
}

#[test]
fn coarse_neighbour_links_the_fine_face() {
    let t = two_roots(1, |l, min| l == 0 && min[0] == 0.0);
    // Root 1 (x in [1, 2]) borders the refined root 0 on its x = 0 face.
    let coarse = &t.nodes[1];
    assert_eq!(coarse.link_count, 5);
    let links = &t.links[coarse.first_link as usize..][..5];
    let mut locals: Vec<[u32; 3]> = links.iter().map(|l| l.local).collect();
    locals.sort();
    let h = LINK_ONE / 2;
    assert_eq!(
        locals,
        vec![
            [0, 0, h],
            [0, h, 0],
            [0, h, h],
            [0, h, LINK_ONE],
            [0, LINK_ONE, h]
        ]
    );
    for l in links {
        assert_eq!(l.depth(), 1);
        let p = t.positions[l.sample as usize];
        let expect = [0, 1, 2].map(|a| [1.0, 0.0, 0.0][a] + l.local[a] as f32 / LINK_ONE as f32);
        assert_eq!(p, expect);
    }
    // The nine points of the shared face are junctions: the coarse cell's x = 0 corners,
    // the +x corners of the children touching it, nothing else.
    assert_eq!(t.summary.junctions, 9);
    assert_eq!(coarse.junctions, 0b0101_0101);
    assert_eq!(t.nodes[0].first_child, 2);
    for k in 0..8 {
        let child = &t.nodes[2 + k];
        let expect = if k & 1 == 1 { 0b1010_1010 } else { 0 };
        assert_eq!(child.junctions, expect, "child {k}");
        assert_eq!(child.link_count, 0);
    }
    assert_eq!(t.summary.links, 5);
    assert_eq!(t.summary.linked_leaves, 1);
}

#[test]
fn two_levels_finer_links_are_sorted_by_depth() {
    // Refine root 0, then its child touching root 1 at the low y, z corner.
    let t = two_roots(2, |l, min| {
        (l == 0 && min[0] == 0.0) || (l == 1 && min == [0.5, 0.0, 0.0])
    });
    let coarse = &t.nodes[1];
    assert_eq!(coarse.link_count, 10);
    let depths: Vec<u32> = t.links[coarse.first_link as usize..][..10]
        .iter()
        .map(|l| l.depth())
        .collect();
    assert_eq!(depths, [1, 1, 1, 1, 1, 2, 2, 2, 2, 2]);
    // Its sibling above it in y shares the face y = 0.5: centre and edge midpoints.
    let sibling = &t.nodes[2 + 0b011];
    assert_eq!(sibling.link_count, 5);
    // The one above it in y and z only shares an edge: its midpoint.
    let diagonal = &t.nodes[2 + 0b111];
    assert_eq!(diagonal.link_count, 1);
}

#[test]
fn unshared_corners_are_an_error() {
    let t = two_roots(1, |l, min| l == 0 && min[0] == 0.0);
    let mut v = common::volume(7, irv_format::Encoding::F32);
    v.root_dims = [2, 1, 1];
    v.max_level = 1;
    v.nodes = t.nodes;
    v.positions = t.positions;
    irv_format::link_octree(&mut v).unwrap();
    // A child names another sample at the corner it shares with the coarse root.
    v.nodes[3].corners[1] = v.nodes[3].corners[0];
    let e = irv_format::link_octree(&mut v).unwrap_err();
    assert_eq!(e.code(), 22, "{e}");
}

#[test]
fn random_trees_match_brute_force() {
    let mut rng = common::Rng(11);
    for _ in 0..40 {
        let max_level = 1 + rng.below(3) as u8;
        let dims = [1 + rng.below(3) as u32, 1 + rng.below(2) as u32, 1];
        let seed = rng.next();
        let t = build_octree(
            [0.0; 3],
            dims.map(|d| d as f32 * 4.0),
            dims,
            max_level,
            |l, min, _| {
                let h = seed
                    ^ ((min[0] * 64.0) as u64) << 8
                    ^ ((min[1] * 64.0) as u64) << 20
                    ^ ((min[2] * 64.0) as u64) << 32
                    ^ (l as u64) << 50;
                common::Rng(h).below(5) < 2
            },
        )
        .unwrap();
        // Leaf boxes in world space (sizes are powers of two: exact in f32).
        let mut boxes = vec![([0.0f32; 3], 0.0f32); t.nodes.len()];
        let roots = (dims[0] * dims[1] * dims[2]) as usize;
        for r in 0..roots {
            let (x, y, z) = (
                r as u32 % dims[0],
                r as u32 / dims[0] % dims[1],
                r as u32 / (dims[0] * dims[1]),
            );
            boxes[r] = ([x as f32 * 4.0, y as f32 * 4.0, z as f32 * 4.0], 4.0);
        }
        for i in 0..t.nodes.len() {
            let n = t.nodes[i];
            if n.first_child != NO_CHILD {
                let (min, s) = boxes[i];
                for k in 0..8 {
                    boxes[n.first_child as usize + k] = (
                        [0, 1, 2].map(|a| min[a] + ((k >> a) & 1) as f32 * s / 2.0),
                        s / 2.0,
                    );
                }
            }
        }
        let leaves: Vec<usize> = (0..t.nodes.len())
            .filter(|&i| t.nodes[i].first_child == NO_CHILD)
            .collect();
        let closed = |i: usize, p: [f32; 3]| {
            let (min, s) = boxes[i];
            (0..3).all(|a| p[a] >= min[a] && p[a] <= min[a] + s)
        };
        for &i in &leaves {
            let n = &t.nodes[i];
            let (min, s) = boxes[i];
            let corner_pos: Vec<[f32; 3]> = (0..8)
                .map(|k| [0, 1, 2].map(|a| min[a] + ((k >> a) & 1) as f32 * s))
                .collect();
            // Links: exactly the samples on the closed box that are not its corners.
            let mut expect: Vec<u32> = (0..t.positions.len() as u32)
                .filter(|&s| {
                    let p = t.positions[s as usize];
                    closed(i, p) && !corner_pos.contains(&p)
                })
                .collect();
            let mut got: Vec<u32> = t.links[n.first_link as usize..][..n.link_count as usize]
                .iter()
                .map(|l| l.sample)
                .collect();
            expect.sort();
            got.sort();
            assert_eq!(got, expect, "leaf {i}");
            // Junctions: corners where closed leaves of more than one level meet.
            for (k, p) in corner_pos.iter().enumerate() {
                let mut levels: Vec<u8> = leaves
                    .iter()
                    .filter(|&&j| closed(j, *p))
                    .map(|&j| t.nodes[j].level)
                    .collect();
                levels.dedup();
                levels.sort();
                levels.dedup();
                let junction = levels.len() > 1;
                assert_eq!(n.junctions >> k & 1 == 1, junction, "leaf {i} corner {k}");
            }
        }
    }
}
