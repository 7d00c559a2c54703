//! The BVH and its ray queries: against brute force on random triangle soups, watertight
//! on closed meshes (rays aimed exactly at shared vertices and edges), and free of
//! self-intersection acne at 1 km from the origin.

use irv_bake::accel::wide::WIDTH;
use irv_bake::accel::{LANES, PADDING, intersect};
use irv_bake::{Bvh, BvhTriangle, Triangle, offset_ray_origin};
use irv_sh::glam::{Vec2, Vec3};

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(1);
        irv_bake::trace::probe::hash64(self.0)
    }
    fn f32(&mut self) -> f32 {
        (self.next() >> 40) as f32 / (1u64 << 24) as f32
    }
    fn vec(&mut self) -> Vec3 {
        Vec3::new(self.f32(), self.f32(), self.f32())
    }
    fn dir(&mut self) -> Vec3 {
        loop {
            let v = self.vec() * 2.0 - 1.0;
            if v.length_squared() > 1e-3 && v.length_squared() <= 1.0 {
                return v.normalize();
            }
        }
    }
}

fn tri(p: [Vec3; 3], material: u32) -> Triangle {
    Triangle {
        p,
        uv: [Vec2::ZERO; 3],
        material,
    }
}

fn as_bvh(t: &Triangle) -> BvhTriangle {
    BvhTriangle {
        v0: t.p[0].to_array(),
        material: t.material,
        v1: t.p[1].to_array(),
        source: 0,
        v2: t.p[2].to_array(),
        pad: 0,
    }
}

#[test]
fn queries_match_brute_force_on_random_soups() {
    let mut rng = Rng(1);
    for soup in 0..5 {
        let n = [1, 7, 100, 1000, 3000][soup];
        let tris: Vec<Triangle> = (0..n)
            .map(|i| {
                let c = rng.vec() * 10.0;
                tri(
                    [
                        c + rng.vec() - 0.5,
                        c + rng.vec() - 0.5,
                        c + rng.vec() - 0.5,
                    ],
                    i,
                )
            })
            .collect();
        let bvh = Bvh::build(&tris);
        let mut sources: Vec<u32> = bvh
            .triangles
            .iter()
            .map(|t| t.source)
            .filter(|&s| s != PADDING)
            .collect();
        sources.sort();
        assert_eq!(
            sources,
            (0..n).collect::<Vec<_>>(),
            "every triangle exactly once"
        );
        // The wide tree's leaves cover every triangle once, each within one block.
        let mut covered: Vec<u32> = Vec::new();
        for node in &bvh.wide {
            for k in 0..WIDTH {
                let (first, count) = (node.first[k], node.count[k]);
                if count == 0 || count == u32::MAX {
                    continue;
                }
                assert!(
                    first as usize % LANES + count as usize <= LANES,
                    "{first} {count}"
                );
                covered.extend(first..first + count);
            }
        }
        let mut covered: Vec<u32> = covered
            .iter()
            .map(|&i| bvh.triangles[i as usize].source)
            .collect();
        covered.sort();
        assert_eq!(
            covered,
            (0..n).collect::<Vec<_>>(),
            "wide leaves: each once"
        );
        let mut hits = 0;
        for r in 0..2000 {
            let o = rng.vec() * 12.0 - 1.0;
            // Half the rays aim at a triangle's centroid, so most soups get hit.
            let d = if r % 2 == 0 {
                let t = &tris[(rng.next() % n as u64) as usize];
                (t.p[0] + t.p[1] + t.p[2]) / 3.0 - o
            } else {
                rng.dir()
            };
            let brute = tris
                .iter()
                .enumerate()
                .filter_map(|(i, t)| {
                    intersect(o, d, &as_bvh(t), f32::INFINITY).map(|h| (h.0, i as u32))
                })
                .min_by(|a, b| a.0.total_cmp(&b.0));
            let got = bvh.closest_hit(o, d, f32::INFINITY);
            match (brute, got) {
                (None, None) => {}
                (Some((t, i)), Some(h)) => {
                    hits += 1;
                    assert!((h.t - t).abs() <= 1e-5 * t.max(1.0), "t {} vs {t}", h.t);
                    let src = bvh.triangles[h.triangle as usize].source;
                    // Equal distances (shared points) may pick either triangle.
                    assert!(src == i || (h.t - t).abs() == 0.0, "triangle {src} vs {i}");
                }
                (b, g) => panic!("soup {n}: brute force {b:?}, BVH {g:?} from {o} along {d}"),
            }
            assert_eq!(bvh.any_hit(o, d, f32::INFINITY), brute.is_some());
            if let Some((t, _)) = brute {
                assert!(
                    !bvh.any_hit(o, d, t * 0.999),
                    "nothing before the closest hit"
                );
            }
        }
        assert!(hits > 500, "rays must hit something: {hits}");
    }
    assert_eq!(Bvh::build(&[]).closest_hit(Vec3::ZERO, Vec3::X, 1.0), None);
}

/// A closed cube of side 2 at `center`, each face split into `k × k` quads.
fn cube(center: Vec3, k: usize) -> Vec<Triangle> {
    let mut out = Vec::new();
    for axis in 0..3 {
        for side in [-1.0f32, 1.0] {
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            let at = |i: usize, j: usize| {
                let mut p = Vec3::ZERO;
                p[axis] = side;
                p[u] = -1.0 + 2.0 * i as f32 / k as f32;
                p[v] = -1.0 + 2.0 * j as f32 / k as f32;
                center + p
            };
            for i in 0..k {
                for j in 0..k {
                    let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
                    out.push(tri([a, b, c], 0));
                    out.push(tri([a, c, d], 0));
                }
            }
        }
    }
    out
}

#[test]
fn closed_meshes_do_not_leak_through_edges_or_vertices() {
    // Rays from inside aimed exactly at every vertex and edge midpoint of the mesh (where
    // a non-watertight test lets rays slip between neighbours), and random ones.
    let mut rng = Rng(2);
    for center in [Vec3::ZERO, Vec3::new(1000.0, -730.0, 512.0)] {
        let tris = cube(center, 6);
        let bvh = Bvh::build(&tris);
        let mut targets: Vec<Vec3> = Vec::new();
        for t in &tris {
            targets.extend(t.p);
            targets.extend([
                0.5 * (t.p[0] + t.p[1]),
                0.5 * (t.p[1] + t.p[2]),
                0.5 * (t.p[0] + t.p[2]),
            ]);
        }
        let mut rays = 0;
        for _ in 0..20 {
            let o = center + (rng.vec() - 0.5) * 0.8;
            for &p in &targets {
                rays += 1;
                assert!(
                    bvh.closest_hit(o, p - o, 2.0).is_some(),
                    "leak from {o} towards {p}"
                );
            }
            for _ in 0..200 {
                assert!(bvh.any_hit(o, rng.dir(), f32::INFINITY));
            }
        }
        assert!(rays > 10_000);
    }
}

#[test]
fn offset_origins_have_no_acne_at_a_kilometre() {
    // A 20 m floor 1 km from the origin. Rays from above hit it; the bounce ray starts at
    // the offset hit point and must never find the floor again.
    let c = Vec3::new(1000.0, 37.0, -1000.0);
    let (a, b, d, e) = (
        c + Vec3::new(-10.0, 0.0, -10.0),
        c + Vec3::new(10.0, 0.0, -10.0),
        c + Vec3::new(10.0, 0.0, 10.0),
        c + Vec3::new(-10.0, 0.0, 10.0),
    );
    let floor = vec![tri([a, e, d], 0), tri([a, d, b], 0)];
    let bvh = Bvh::build(&floor);
    let mut rng = Rng(3);
    let (mut acne_offset, mut acne_naive) = (0, 0);
    for _ in 0..20_000 {
        let o = c + Vec3::new(
            rng.f32() * 16.0 - 8.0,
            2.0 + rng.f32() * 5.0,
            rng.f32() * 16.0 - 8.0,
        );
        let d = (c + Vec3::new(rng.f32() * 16.0 - 8.0, 0.0, rng.f32() * 16.0 - 8.0)) - o;
        let h = bvh
            .closest_hit(o, d, f32::INFINITY)
            .expect("aimed at the floor");
        let p = o + d * h.t;
        let mut out = rng.dir();
        out.y = out.y.abs().max(1e-3);
        let t = &bvh.triangles[h.triangle as usize];
        let v = [t.v0, t.v1, t.v2].map(Vec3::from_array);
        let extent = irv_bake::accel::triangle_extent(&v, p);
        if bvh.any_hit(offset_ray_origin(p, Vec3::Y, extent), out, f32::INFINITY) {
            acne_offset += 1;
        }
        if bvh.any_hit(p, out, f32::INFINITY) {
            acne_naive += 1;
        }
    }
    assert_eq!(acne_offset, 0);
    // The check can fail: without the offset, rounding puts half the hit points below the
    // floor.
    assert!(acne_naive > 1000, "{acne_naive}");
    println!(
        "self-intersections at 1 km: {acne_offset} with offsets, {acne_naive} without (of 20000)"
    );
}

/// A hit's fields as bits, so that equality is exact.
fn hit_bits(h: Option<irv_bake::Hit>) -> Option<(u32, [u32; 3])> {
    h.map(|h| (h.triangle, [h.t, h.b1, h.b2].map(f32::to_bits)))
}

#[test]
fn packets_give_each_ray_its_own_hit() {
    let mut rng = Rng(5);
    let assets = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/scenes");
    let mut scenes: Vec<Vec<Triangle>> = ["cornell-box", "doorway-room", "open-yard"]
        .iter()
        .map(|name| {
            irv_bake::Scene::load(&assets.join(format!("{name}.gltf")))
                .expect("bundled scene")
                .triangles
        })
        .collect();
    // A closed mesh with rays through its vertices and edges (ties between neighbours),
    // and a soup.
    scenes.push(cube(Vec3::ZERO, 4));
    scenes.push(
        (0..3000)
            .map(|i| {
                let c = rng.vec() * 10.0;
                tri([c + rng.vec() - 0.5, c + rng.vec() - 0.5, c], i)
            })
            .collect(),
    );
    let (mut rays, mut hits) = (0, 0);
    for tris in &scenes {
        let bvh = Bvh::build(tris);
        let (lo, hi) = tris.iter().flat_map(|t| t.p).fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(p), hi.max(p)),
        );
        for probe in 0..40 {
            let o = lo + (hi - lo) * (rng.vec() * 0.8 + 0.1);
            let mut dirs: Vec<Vec3> = (0..61).map(|_| rng.dir()).collect();
            dirs.extend(tris.iter().take(40).map(|t| t.p[probe % 3] - o));
            let order = irv_bake::accel::coherent_order(&dirs);
            let sorted: Vec<Vec3> = order.iter().map(|&i| dirs[i as usize]).collect();
            let t_max = if probe % 4 == 0 {
                (hi - lo).length() * 0.2
            } else {
                f32::INFINITY
            };
            let mut out = vec![None; sorted.len()];
            bvh.closest_hits_from(o, &sorted, t_max, &mut out);
            for (d, got) in sorted.iter().zip(&out) {
                let one = bvh.closest_hit(o, *d, t_max);
                assert_eq!(
                    hit_bits(*got),
                    hit_bits(one),
                    "from {o} along {d}, t_max {t_max}"
                );
                rays += 1;
                hits += one.is_some() as u32;
            }
        }
    }
    assert!(hits > rays / 3 && hits < rays, "{hits} of {rays}");
}
