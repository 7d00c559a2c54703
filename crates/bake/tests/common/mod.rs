//! Hand-made scenes for the baker's tests.
#![allow(dead_code, unreachable_pub)]

pub mod accuracy;
pub mod gltf;
pub mod near_surface;

use std::path::PathBuf;

use irv_bake::scene::{Aabb, Alpha, ImportReport, Material};
use irv_bake::{Scene, Triangle};
use irv_sh::glam::{Vec2, Vec3, Vec4};

fn scene(triangles: Vec<Triangle>, emissive: Vec3) -> Scene {
    let mut bounds = Aabb::EMPTY;
    for tri in &triangles {
        for p in tri.p {
            bounds.extend(p);
        }
    }
    Scene {
        path: PathBuf::from("test scene"),
        triangles,
        materials: vec![Material {
            name: "surface".into(),
            base_color: Vec4::ONE,
            base_color_texture: None,
            emissive,
            emissive_texture: None,
            double_sided: false,
            alpha: Alpha::Opaque,
        }],
        textures: Vec::new(),
        lights: Vec::new(),
        bake_box: None,
        bounds,
        cameras: Vec::new(),
        report: ImportReport::default(),
    }
}

fn t(p: [Vec3; 3]) -> Triangle {
    Triangle {
        p,
        uv: [Vec2::ZERO; 3],
        material: 0,
    }
}

/// A `w × w` emitter of radiance 1 at height `h`, facing down (−y), single-sided.
pub fn emitter_scene(w: f32, h: f32) -> Scene {
    let (a, b, c, d) = (
        Vec3::new(-w / 2.0, h, -w / 2.0),
        Vec3::new(w / 2.0, h, -w / 2.0),
        Vec3::new(w / 2.0, h, w / 2.0),
        Vec3::new(-w / 2.0, h, w / 2.0),
    );
    // Counter-clockwise seen from below: the front faces −y.
    scene(vec![t([a, b, c]), t([a, c, d])], Vec3::ONE)
}

/// A closed, single-sided, non-emitting box from `min` to `max`, faces pointing out.
pub fn closed_box(min: Vec3, max: Vec3) -> Scene {
    let c = |k: usize| {
        Vec3::new(
            if k & 1 == 0 { min.x } else { max.x },
            if k & 2 == 0 { min.y } else { max.y },
            if k & 4 == 0 { min.z } else { max.z },
        )
    };
    // Each face as four corner indices, counter-clockwise seen from outside.
    let faces = [
        [0, 4, 6, 2],
        [1, 3, 7, 5],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 2, 3, 1],
        [4, 5, 7, 6],
    ];
    let mut tris = Vec::new();
    for f in faces {
        tris.push(t([c(f[0]), c(f[1]), c(f[2])]));
        tris.push(t([c(f[0]), c(f[2]), c(f[3])]));
    }
    scene(tris, Vec3::ZERO)
}

/// The inside of a closed box: faces pointing in, every one of albedo `albedo` emitting
/// `emission` (a white furnace).
pub fn furnace_box(min: Vec3, max: Vec3, albedo: f32, emission: f32) -> Scene {
    let mut s = closed_box(min, max);
    for t in &mut s.triangles {
        t.p.swap(1, 2);
    }
    s.materials[0].base_color = Vec4::new(albedo, albedo, albedo, 1.0);
    s.materials[0].emissive = Vec3::splat(emission);
    s
}

/// A square of side `side` at height 0, facing up, of albedo `albedo`, not emitting.
pub fn ground_plane(side: f32, albedo: f32) -> Scene {
    let h = side / 2.0;
    let (a, b, c, d) = (
        Vec3::new(-h, 0.0, -h),
        Vec3::new(h, 0.0, -h),
        Vec3::new(h, 0.0, h),
        Vec3::new(-h, 0.0, h),
    );
    // Counter-clockwise seen from above: the front faces +y.
    let mut s = scene(vec![t([a, c, b]), t([a, d, c])], Vec3::ZERO);
    s.materials[0].base_color = Vec4::new(albedo, albedo, albedo, 1.0);
    s
}

/// A floor of side 6 m at height 0 (centred on x = z = 1.5) carrying a closed block
/// (`SOLID_BLOCK`) and an open-bottomed box (`OPEN_BOX`: four walls and a lid, standing
/// on the floor), every face wound to point out of its solid, all single-sided; set the
/// material's `double_sided` for the variant Blender's exporter writes by default.
pub fn solids_on_a_floor() -> Scene {
    let floor = ground_plane(6.0, 0.5);
    let shift = Vec3::new(1.5, 0.0, 1.5);
    let mut tris: Vec<Triangle> = floor
        .triangles
        .iter()
        .map(|tri| t(tri.p.map(|p| p + shift)))
        .collect();
    tris.extend(closed_box(SOLID_BLOCK.0, SOLID_BLOCK.1).triangles);
    let open = closed_box(OPEN_BOX.0, OPEN_BOX.1);
    // Triangles 4 and 5 are the y = min face ([0, 1, 5, 4] in `closed_box`).
    tris.extend(
        open.triangles
            .iter()
            .enumerate()
            .filter(|(k, _)| *k != 4 && *k != 5)
            .map(|(_, tri)| *tri),
    );
    let mut s = scene(tris, Vec3::ZERO);
    s.materials[0].base_color = Vec4::new(0.5, 0.5, 0.5, 1.0);
    s
}

/// The inside of [`room_on_ground`]: 3 × 2.5 × 3 m from the origin.
pub const GROUND_ROOM: (Vec3, Vec3) = (Vec3::ZERO, Vec3::new(3.0, 2.5, 3.0));

/// A closed room ([`GROUND_ROOM`]) of four walls 0.2 m thick, closed boxes without
/// their bottoms, and a roof slab, standing on a 12 m [`ground_plane`] (albedo 0.5)
/// that runs on under the walls and out of the room, as a town's street does; all
/// single-sided, faces pointing out of their solids.
pub fn room_on_ground() -> Scene {
    let (lo, hi) = GROUND_ROOM;
    let w = 0.2;
    let mut tris = ground_plane(12.0, 0.5).triangles;
    let walls = [
        (
            Vec3::new(lo.x - w, 0.0, lo.z - w),
            Vec3::new(lo.x, hi.y, hi.z + w),
        ),
        (
            Vec3::new(hi.x, 0.0, lo.z - w),
            Vec3::new(hi.x + w, hi.y, hi.z + w),
        ),
        (Vec3::new(lo.x, 0.0, lo.z - w), Vec3::new(hi.x, hi.y, lo.z)),
        (Vec3::new(lo.x, 0.0, hi.z), Vec3::new(hi.x, hi.y, hi.z + w)),
    ];
    for (min, max) in walls {
        // Triangles 4 and 5 are the y = min face ([0, 1, 5, 4] in `closed_box`).
        let wall = closed_box(min, max).triangles;
        tris.extend(
            wall.iter()
                .enumerate()
                .filter(|(k, _)| *k != 4 && *k != 5)
                .map(|(_, tri)| *tri),
        );
    }
    tris.extend(
        closed_box(
            Vec3::new(lo.x - w, hi.y, lo.z - w),
            Vec3::new(hi.x + w, hi.y + w, hi.z + w),
        )
        .triangles,
    );
    let mut s = scene(tris, Vec3::ZERO);
    s.materials[0].base_color = Vec4::new(0.5, 0.5, 0.5, 1.0);
    s
}

/// The closed block of [`solids_on_a_floor`]: min and max corners.
pub const SOLID_BLOCK: (Vec3, Vec3) = (Vec3::new(0.3, 0.0, 0.3), Vec3::new(1.3, 1.0, 1.3));
/// Its open-bottomed box.
pub const OPEN_BOX: (Vec3, Vec3) = (Vec3::new(1.8, 0.0, 0.3), Vec3::new(2.8, 1.0, 1.3));

/// The inside of [`lit_shell`]: a room of 3 × 2.5 × 3 m from the origin.
pub const SHELL_ROOM: (Vec3, Vec3) = (Vec3::ZERO, Vec3::new(3.0, 2.5, 3.0));
/// The thickness of [`lit_shell`]'s walls, floor and ceiling.
pub const SHELL_WALL: f32 = 0.2;

/// A closed room ([`SHELL_ROOM`]) of six slabs [`SHELL_WALL`] thick, each a closed box,
/// lit only by a 1 m emitter facing down under its ceiling: outside it no light arrives.
pub fn lit_shell() -> Scene {
    let (lo, hi) = SHELL_ROOM;
    let w = SHELL_WALL;
    let out_lo = lo - Vec3::splat(w);
    let out_hi = hi + Vec3::splat(w);
    let slabs = [
        (out_lo, Vec3::new(out_hi.x, lo.y, out_hi.z)),
        (Vec3::new(out_lo.x, hi.y, out_lo.z), out_hi),
        (
            Vec3::new(out_lo.x, lo.y, out_lo.z),
            Vec3::new(lo.x, hi.y, out_hi.z),
        ),
        (
            Vec3::new(hi.x, lo.y, out_lo.z),
            Vec3::new(out_hi.x, hi.y, out_hi.z),
        ),
        (Vec3::new(lo.x, lo.y, out_lo.z), Vec3::new(hi.x, hi.y, lo.z)),
        (Vec3::new(lo.x, lo.y, hi.z), Vec3::new(hi.x, hi.y, out_hi.z)),
    ];
    let mut tris: Vec<Triangle> = slabs
        .iter()
        .flat_map(|&(a, b)| closed_box(a, b).triangles)
        .collect();
    let centre = Vec3::new((lo.x + hi.x) / 2.0, 0.0, (lo.z + hi.z) / 2.0);
    let lamp = emitter_scene(1.0, hi.y - 0.05);
    tris.extend(lamp.triangles.iter().map(|tri| Triangle {
        p: tri.p.map(|p| p + centre),
        material: 1,
        ..*tri
    }));
    let mut s = scene(tris, Vec3::ZERO);
    s.materials[0].base_color = Vec4::new(0.6, 0.6, 0.6, 1.0);
    let mut lamp_material = s.materials[0].clone();
    lamp_material.name = "lamp".into();
    lamp_material.emissive = Vec3::splat(10.0);
    s.materials.push(lamp_material);
    s
}
