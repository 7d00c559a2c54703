//! The bundled test scenes, generated as glTF 2.0 (JSON with an embedded buffer):
//!
//! - `cornell-box`: the classic Cornell box (Goral et al. 1984; the Cornell program's
//!   published geometry, its millimetres read as centimetres, so 5.56 m across), a
//!   ceiling light and two blocks. Tests colour bleeding and a closed interior.
//! - `doorway-room`: a closed room of thick walls with one doorway, sunlight and sky
//!   outside. Irradiance changes sharply at the threshold (the talk's example).
//! - `open-yard`: a 40 m yard with a few boxes under sun and sky: mostly empty space,
//!   what an adaptive bake should leave coarse.
//! - `town`: 260 m of streets and 50 buildings with interiors, doorways and windows,
//!   about 100 000 triangles, for tiled bakes (`[tiles]`).
//! - `bowl` (an object, not a scene): a thick, closed bowl for PRT transfer (`irv
//!   transfer`): its inside shadows and lights itself.
//!
//! Units follow `irv_bake::scene`: emission in cd/m², directional lights in lux.

use serde_json::{Value, json};

/// A triangle soup per material, written as one glTF mesh per material.
pub(crate) struct SceneBuilder {
    materials: Vec<Value>,
    /// Per material: positions (x, y, z) of its triangles, counter-clockwise from the front.
    tris: Vec<Vec<[f32; 3]>>,
    extra_nodes: Vec<Value>,
    lights: Vec<Value>,
}

type P = [f32; 3];

fn sub(a: P, b: P) -> P {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: P, b: P) -> P {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn dot(a: P, b: P) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl SceneBuilder {
    pub(crate) fn new() -> Self {
        Self {
            materials: Vec::new(),
            tris: Vec::new(),
            extra_nodes: Vec::new(),
            lights: Vec::new(),
        }
    }

    /// A Lambertian material; returns its index.
    pub(crate) fn material(&mut self, name: &str, base: P, emissive: Option<(P, f32)>) -> usize {
        let mut m = json!({
            "name": name,
            "pbrMetallicRoughness": {
                "baseColorFactor": [base[0], base[1], base[2], 1.0],
                "metallicFactor": 0.0,
                "roughnessFactor": 1.0
            }
        });
        if let Some((color, strength)) = emissive {
            m["emissiveFactor"] = json!(color);
            m["extensions"] = json!({
                "KHR_materials_emissive_strength": { "emissiveStrength": strength }
            });
        }
        self.materials.push(m);
        self.tris.push(Vec::new());
        self.materials.len() - 1
    }

    /// A planar quad (corners in order around it), its front turned towards `towards`.
    pub(crate) fn quad_facing(&mut self, material: usize, q: [P; 4], towards: P) {
        let n = cross(sub(q[1], q[0]), sub(q[2], q[0]));
        let centre = [
            (q[0][0] + q[1][0] + q[2][0] + q[3][0]) / 4.0,
            (q[0][1] + q[1][1] + q[2][1] + q[3][1]) / 4.0,
            (q[0][2] + q[1][2] + q[2][2] + q[3][2]) / 4.0,
        ];
        let flip = dot(n, sub(towards, centre)) < 0.0;
        let t = &mut self.tris[material];
        if flip {
            t.extend([q[0], q[2], q[1], q[0], q[3], q[2]]);
        } else {
            t.extend([q[0], q[1], q[2], q[0], q[2], q[3]]);
        }
    }

    /// A quad whose front faces along `normal`.
    pub(crate) fn quad_normal(&mut self, material: usize, q: [P; 4], normal: P) {
        let c = q[0];
        self.quad_facing(
            material,
            q,
            [c[0] + normal[0], c[1] + normal[1], c[2] + normal[2]],
        );
    }

    /// A solid axis-aligned box, faces pointing out; `skip_bottom` leaves the face on the
    /// ground out (never seen).
    pub(crate) fn solid_box(&mut self, material: usize, min: P, max: P, skip_bottom: bool) {
        let c = |k: usize| {
            [
                if k & 1 == 0 { min[0] } else { max[0] },
                if k & 2 == 0 { min[1] } else { max[1] },
                if k & 4 == 0 { min[2] } else { max[2] },
            ]
        };
        let faces: [([usize; 4], P); 6] = [
            ([0, 4, 6, 2], [-1.0, 0.0, 0.0]),
            ([1, 3, 7, 5], [1.0, 0.0, 0.0]),
            ([0, 1, 5, 4], [0.0, -1.0, 0.0]),
            ([2, 6, 7, 3], [0.0, 1.0, 0.0]),
            ([0, 2, 3, 1], [0.0, 0.0, -1.0]),
            ([4, 5, 7, 6], [0.0, 0.0, 1.0]),
        ];
        for (k, (f, n)) in faces.iter().enumerate() {
            if skip_bottom && k == 2 {
                continue;
            }
            self.quad_normal(material, [c(f[0]), c(f[1]), c(f[2]), c(f[3])], *n);
        }
    }

    /// A quad of an arbitrary solid (a block's face), pointing away from `inside`.
    pub(crate) fn quad_away(&mut self, material: usize, q: [P; 4], inside: P) {
        let centre = [
            (q[0][0] + q[2][0]) / 2.0,
            (q[0][1] + q[2][1]) / 2.0,
            (q[0][2] + q[2][2]) / 2.0,
        ];
        let away = [
            2.0 * centre[0] - inside[0],
            2.0 * centre[1] - inside[1],
            2.0 * centre[2] - inside[2],
        ];
        self.quad_facing(material, q, away);
    }

    /// A `KHR_lights_punctual` directional light travelling along `direction` (unit).
    pub(crate) fn sun(&mut self, direction: P, color: P, lux: f32) {
        let index = self.lights.len();
        self.lights.push(json!({
            "type": "directional", "color": color, "intensity": lux, "name": "sun"
        }));
        // glTF lights shine along the node's -Z: rotate -Z onto `direction`.
        let q = rotation_between([0.0, 0.0, -1.0], direction);
        self.extra_nodes.push(json!({
            "name": "sun",
            "rotation": q,
            "extensions": { "KHR_lights_punctual": { "light": index } }
        }));
    }

    /// The bake box: a node whose [-1, 1]³ cube, scaled and moved, is the box.
    pub(crate) fn bake_box(&mut self, min: P, max: P) {
        self.extra_nodes.push(json!({
            "name": "irv bake box",
            "translation": [(min[0] + max[0]) / 2.0, (min[1] + max[1]) / 2.0, (min[2] + max[2]) / 2.0],
            "scale": [(max[0] - min[0]) / 2.0, (max[1] - min[1]) / 2.0, (max[2] - min[2]) / 2.0],
            "extras": { "irv_bake_box": true }
        }));
    }

    /// The glTF JSON.
    pub(crate) fn finish(self, generator: &str) -> String {
        let mut bin: Vec<u8> = Vec::new();
        let mut accessors = Vec::new();
        let mut views = Vec::new();
        let mut meshes = Vec::new();
        let mut nodes = Vec::new();
        for (m, tris) in self.tris.iter().enumerate() {
            if tris.is_empty() {
                continue;
            }
            let offset = bin.len();
            let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
            for p in tris {
                for a in 0..3 {
                    lo[a] = lo[a].min(p[a]);
                    hi[a] = hi[a].max(p[a]);
                    bin.extend(p[a].to_le_bytes());
                }
            }
            views.push(json!({
                "buffer": 0, "byteOffset": offset, "byteLength": tris.len() * 12, "target": 34962
            }));
            accessors.push(json!({
                "bufferView": views.len() - 1, "componentType": 5126, "count": tris.len(),
                "type": "VEC3", "min": lo, "max": hi
            }));
            meshes.push(json!({
                "name": self.materials[m]["name"],
                "primitives": [{ "attributes": { "POSITION": accessors.len() - 1 }, "material": m }]
            }));
            nodes.push(json!({ "name": self.materials[m]["name"], "mesh": meshes.len() - 1 }));
        }
        nodes.extend(self.extra_nodes);
        let mut used = vec!["KHR_materials_emissive_strength"];
        let mut doc = json!({
            "asset": { "version": "2.0", "generator": generator },
            "scene": 0,
            "scenes": [{ "nodes": (0..nodes.len()).collect::<Vec<_>>() }],
            "nodes": nodes,
            "meshes": meshes,
            "materials": self.materials,
            "accessors": accessors,
            "bufferViews": views,
            "buffers": [{
                "byteLength": bin.len(),
                "uri": format!("data:application/octet-stream;base64,{}", base64(&bin))
            }]
        });
        if !self.lights.is_empty() {
            used.push("KHR_lights_punctual");
            doc["extensions"] = json!({ "KHR_lights_punctual": { "lights": self.lights } });
        }
        doc["extensionsUsed"] = json!(used);
        let mut s = serde_json::to_string_pretty(&doc).expect("JSON values serialise");
        s.push('\n');
        s
    }
}

/// The unit quaternion (x, y, z, w) turning unit `a` onto unit `b`.
fn rotation_between(a: P, b: P) -> [f32; 4] {
    let c = cross(a, b);
    let w = 1.0 + dot(a, b);
    if w < 1e-6 {
        // Opposite: half a turn about any axis perpendicular to a.
        return [1.0, 0.0, 0.0, 0.0];
    }
    let n = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2] + w * w).sqrt();
    [c[0] / n, c[1] / n, c[2] / n, w / n]
}

fn base64(data: &[u8]) -> String {
    const T: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(data.len().div_ceil(3) * 4);
    for chunk in data.chunks(3) {
        let b = [
            chunk[0],
            *chunk.get(1).unwrap_or(&0),
            *chunk.get(2).unwrap_or(&0),
        ];
        let n = (b[0] as u32) << 16 | (b[1] as u32) << 8 | b[2] as u32;
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(T[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

fn normalize(v: P) -> P {
    let l = dot(v, v).sqrt();
    [v[0] / l, v[1] / l, v[2] / l]
}

/// The Cornell box, from the Cornell program's published data (mm, read as cm).
pub(crate) fn cornell_box() -> String {
    let s = |p: [f32; 3]| [p[0] / 100.0, p[1] / 100.0, p[2] / 100.0];
    let q = |a: [[f32; 3]; 4]| a.map(s);
    let mut b = SceneBuilder::new();
    let white = b.material("white", [0.725, 0.71, 0.68], None);
    let red = b.material("red", [0.63, 0.065, 0.05], None);
    let green = b.material("green", [0.14, 0.45, 0.091], None);
    // The light's spectrum summarised as RGB, in cd/m² up to the strength.
    let light = b.material("light", [0.78, 0.78, 0.78], Some(([1.0, 0.71, 0.24], 17.0)));
    let centre = s([278.0, 274.4, 279.6]);
    b.quad_facing(
        white,
        q([
            [552.8, 0.0, 0.0],
            [0.0, 0.0, 0.0],
            [0.0, 0.0, 559.2],
            [549.6, 0.0, 559.2],
        ]),
        centre,
    );
    b.quad_facing(
        white,
        q([
            [556.0, 548.8, 0.0],
            [556.0, 548.8, 559.2],
            [0.0, 548.8, 559.2],
            [0.0, 548.8, 0.0],
        ]),
        centre,
    );
    b.quad_facing(
        white,
        q([
            [549.6, 0.0, 559.2],
            [0.0, 0.0, 559.2],
            [0.0, 548.8, 559.2],
            [556.0, 548.8, 559.2],
        ]),
        centre,
    );
    b.quad_facing(
        green,
        q([
            [0.0, 0.0, 559.2],
            [0.0, 0.0, 0.0],
            [0.0, 548.8, 0.0],
            [0.0, 548.8, 559.2],
        ]),
        centre,
    );
    b.quad_facing(
        red,
        q([
            [552.8, 0.0, 0.0],
            [549.6, 0.0, 559.2],
            [556.0, 548.8, 559.2],
            [556.0, 548.8, 0.0],
        ]),
        centre,
    );
    // Just below the ceiling, facing down.
    b.quad_normal(
        light,
        q([
            [343.0, 548.7, 227.0],
            [343.0, 548.7, 332.0],
            [213.0, 548.7, 332.0],
            [213.0, 548.7, 227.0],
        ]),
        [0.0, -1.0, 0.0],
    );
    let short = [
        [
            [130.0, 165.0, 65.0],
            [82.0, 165.0, 225.0],
            [240.0, 165.0, 272.0],
            [290.0, 165.0, 114.0],
        ],
        [
            [290.0, 0.0, 114.0],
            [290.0, 165.0, 114.0],
            [240.0, 165.0, 272.0],
            [240.0, 0.0, 272.0],
        ],
        [
            [130.0, 0.0, 65.0],
            [130.0, 165.0, 65.0],
            [290.0, 165.0, 114.0],
            [290.0, 0.0, 114.0],
        ],
        [
            [82.0, 0.0, 225.0],
            [82.0, 165.0, 225.0],
            [130.0, 165.0, 65.0],
            [130.0, 0.0, 65.0],
        ],
        [
            [240.0, 0.0, 272.0],
            [240.0, 165.0, 272.0],
            [82.0, 165.0, 225.0],
            [82.0, 0.0, 225.0],
        ],
    ];
    for f in short {
        b.quad_away(white, q(f), s([185.5, 82.5, 169.0]));
    }
    let tall = [
        [
            [423.0, 330.0, 247.0],
            [265.0, 330.0, 296.0],
            [314.0, 330.0, 456.0],
            [472.0, 330.0, 406.0],
        ],
        [
            [423.0, 0.0, 247.0],
            [423.0, 330.0, 247.0],
            [472.0, 330.0, 406.0],
            [472.0, 0.0, 406.0],
        ],
        [
            [472.0, 0.0, 406.0],
            [472.0, 330.0, 406.0],
            [314.0, 330.0, 456.0],
            [314.0, 0.0, 456.0],
        ],
        [
            [314.0, 0.0, 456.0],
            [314.0, 330.0, 456.0],
            [265.0, 330.0, 296.0],
            [265.0, 0.0, 296.0],
        ],
        [
            [265.0, 0.0, 296.0],
            [265.0, 330.0, 296.0],
            [423.0, 330.0, 247.0],
            [423.0, 0.0, 247.0],
        ],
    ];
    for f in tall {
        b.quad_away(white, q(f), s([368.5, 165.0, 351.5]));
    }
    // 11 x 10 x 11 cells of 0.5 m inside the walls.
    b.bake_box([0.03, 0.03, 0.03], [5.53, 5.03, 5.53]);
    b.finish("irv xtask assets: cornell-box")
}

/// A 6 × 3 × 4 m room of 0.2 m walls with a 1.2 × 2.2 m doorway in the +z wall, on a
/// 30 m ground, the sun shining in through the doorway.
pub(crate) fn doorway_room() -> String {
    let mut b = SceneBuilder::new();
    let plaster = b.material("plaster", [0.7, 0.68, 0.65], None);
    let floor = b.material("floor", [0.45, 0.35, 0.25], None);
    let ground = b.material("ground", [0.3, 0.32, 0.22], None);
    let (w, h, d, t) = (6.0f32, 3.0f32, 4.0f32, 0.2f32);
    // Interior: x in [0, w], y in [0, h], z in [0, d]; walls outside that.
    b.solid_box(floor, [-t, -t, -t], [w + t, 0.0, d + t], false);
    b.solid_box(plaster, [-t, h, -t], [w + t, h + t, d + t], false);
    b.solid_box(plaster, [-t, 0.0, -t], [0.0, h, d + t], true);
    b.solid_box(plaster, [w, 0.0, -t], [w + t, h, d + t], true);
    b.solid_box(plaster, [0.0, 0.0, -t], [w, h, 0.0], true);
    // The doorway wall at z in [d, d + t], opening x in [2.4, 3.6], y in [0, 2.2].
    let (x0, x1, top) = (2.4f32, 3.6f32, 2.2f32);
    b.solid_box(plaster, [0.0, 0.0, d], [x0, h, d + t], true);
    b.solid_box(plaster, [x1, 0.0, d], [w, h, d + t], true);
    b.solid_box(plaster, [x0, top, d], [x1, h, d + t], false);
    // The ground outside, just below the floor slab's underside level with its top.
    let g = 15.0;
    b.quad_normal(
        ground,
        [
            [-g, -t, -g],
            [g + w, -t, -g],
            [g + w, -t, g + d],
            [-g, -t, g + d],
        ],
        [0.0, 1.0, 0.0],
    );
    // Sun from the +z side, 40° above the horizon, slightly from +x.
    let dir = normalize([-0.25, -(40f32.to_radians().tan()), -1.0]);
    b.sun(dir, [1.0, 0.95, 0.85], 100_000.0);
    // The room and 2 m outside the doorway.
    b.bake_box([0.1, 0.1, 0.1], [w - 0.1, h - 0.1, d + t + 2.0]);
    b.finish("irv xtask assets: doorway-room")
}

/// A 40 × 40 m yard with a wall, a pillar and two crates, under sun and sky.
pub(crate) fn open_yard() -> String {
    let mut b = SceneBuilder::new();
    let ground = b.material("ground", [0.35, 0.33, 0.3], None);
    let stone = b.material("stone", [0.55, 0.55, 0.52], None);
    let wood = b.material("wood", [0.5, 0.35, 0.2], None);
    b.quad_normal(
        ground,
        [
            [-20.0, 0.0, -20.0],
            [20.0, 0.0, -20.0],
            [20.0, 0.0, 20.0],
            [-20.0, 0.0, 20.0],
        ],
        [0.0, 1.0, 0.0],
    );
    b.solid_box(stone, [-8.0, 0.0, -2.0], [4.0, 3.0, -1.5], true);
    b.solid_box(stone, [6.0, 0.0, 5.0], [6.8, 5.0, 5.8], true);
    b.solid_box(wood, [-3.0, 0.0, 4.0], [-2.0, 1.0, 5.0], true);
    b.solid_box(wood, [-2.9, 1.0, 4.1], [-2.2, 1.7, 4.8], false);
    let dir = normalize([0.5, -1.2, 0.7]);
    b.sun(dir, [1.0, 0.95, 0.85], 100_000.0);
    b.bake_box([-18.0, 0.1, -18.0], [18.0, 6.0, 18.0]);
    b.finish("irv xtask assets: open-yard")
}

/// A town for tiled bakes (issue 30): 5 × 5 blocks of 40 m between 10 m streets
/// (260 m across), two buildings a block of two or three storeys, each with 0.3 m
/// walls, a street door, windows on every storey, floor slabs, a partition wall with a
/// doorway inside and a few crates, on a ground of 2 m tiles, under sun and sky. About
/// 100 000 triangles; deterministic (a fixed hash picks the sizes and colours).
pub(crate) fn town() -> String {
    let mut b = SceneBuilder::new();
    let ground = b.material("street", [0.3, 0.3, 0.3], None);
    let pavement = b.material("pavement", [0.45, 0.43, 0.4], None);
    let walls: Vec<usize> = [
        [0.7, 0.62, 0.5],
        [0.6, 0.3, 0.25],
        [0.75, 0.72, 0.68],
        [0.5, 0.55, 0.6],
    ]
    .iter()
    .enumerate()
    .map(|(k, c)| b.material(&format!("wall {k}"), *c, None))
    .collect();
    let floor = b.material("floor", [0.45, 0.35, 0.25], None);
    let roof = b.material("roof", [0.35, 0.2, 0.15], None);
    let wood = b.material("crates", [0.5, 0.35, 0.2], None);
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 40) as f32 / (1u64 << 24) as f32
    };
    let (block, street, blocks) = (40.0f32, 10.0f32, 5usize);
    let size = blocks as f32 * block + (blocks + 1) as f32 * street;
    let half = size / 2.0;
    // The ground in 2 m tiles (a detailed scene's triangle count, and the streets' own
    // colour between the blocks' pavement).
    let tile = 2.0f32;
    let n = (size / tile) as usize;
    for i in 0..n {
        for j in 0..n {
            let (x, z) = (-half + i as f32 * tile, -half + j as f32 * tile);
            let (cx, cz) = (x + tile / 2.0 + half, z + tile / 2.0 + half);
            let in_block = |c: f32| (c % (block + street)) > street;
            let m = if in_block(cx) && in_block(cz) {
                pavement
            } else {
                ground
            };
            b.quad_normal(
                m,
                [
                    [x, 0.0, z],
                    [x + tile, 0.0, z],
                    [x + tile, 0.0, z + tile],
                    [x, 0.0, z + tile],
                ],
                [0.0, 1.0, 0.0],
            );
        }
    }
    let t = 0.3f32;
    for bi in 0..blocks {
        for bj in 0..blocks {
            let x0 = -half + street + bi as f32 * (block + street);
            let z0 = -half + street + bj as f32 * (block + street);
            for k in 0..2 {
                // Two buildings side by side along x, set back 2 m from the street.
                let w = 14.0 + 4.0 * next();
                let d = 12.0 + 6.0 * next();
                let storeys = 2 + (next() * 2.0) as usize;
                let bx = x0 + 2.0 + k as f32 * 20.0;
                let bz = z0 + 2.0 + (block - 4.0 - d) * next();
                let wall = walls[(next() * walls.len() as f32) as usize % walls.len()];
                building(
                    &mut b,
                    wall,
                    floor,
                    roof,
                    [bx, bz],
                    [w, d],
                    storeys,
                    t,
                    &mut next,
                );
                // Crates in the yard behind it.
                for c in 0..3 {
                    let cx = bx + 2.0 + c as f32 * 3.0 + next();
                    let cz = (bz + d + 1.5).min(z0 + block - 1.5);
                    let s = 0.6 + 0.6 * next();
                    b.solid_box(wood, [cx, 0.0, cz], [cx + s, s, cz + s], true);
                }
            }
        }
    }
    let dir = normalize([0.5, -1.2, 0.7]);
    b.sun(dir, [1.0, 0.95, 0.85], 100_000.0);
    b.bake_box(
        [-half + 1.0, 0.1, -half + 1.0],
        [half - 1.0, 12.0, half - 1.0],
    );
    b.finish("irv xtask assets: town")
}

/// One building of the town: outer walls of thickness `t` round `[x, x + w] × [z, z +
/// d]` with a door in the front (−z) wall and windows on every storey of every wall,
/// floor slabs, a partition across the middle with a doorway on each storey, and a roof.
#[allow(clippy::too_many_arguments)]
fn building(
    b: &mut SceneBuilder,
    wall: usize,
    floor: usize,
    roof: usize,
    at: [f32; 2],
    size: [f32; 2],
    storeys: usize,
    t: f32,
    next: &mut impl FnMut() -> f32,
) {
    let ([x, z], [w, d]) = (at, size);
    let h = storeys as f32 * STOREY;
    let front = Facade {
        wall,
        along_x: true,
        a: x,
        c: z,
        t,
        h,
        storeys,
    };
    front.build(b, w, true);
    Facade {
        c: z + d - t,
        ..front
    }
    .build(b, w, false);
    let side = Facade {
        along_x: false,
        a: z + t,
        c: x,
        ..front
    };
    side.build(b, d - 2.0 * t, false);
    Facade {
        c: x + w - t,
        ..side
    }
    .build(b, d - 2.0 * t, false);
    // Floor slabs between storeys and the roof.
    for st in 1..storeys {
        let y = st as f32 * STOREY;
        b.solid_box(
            floor,
            [x + t, y - 0.2, z + t],
            [x + w - t, y, z + d - t],
            false,
        );
    }
    b.solid_box(roof, [x, h, z], [x + w, h + 0.3, z + d], false);
    // A partition across the middle, a doorway through it on every storey.
    let px = x + w * (0.4 + 0.2 * next());
    for st in 0..storeys {
        let y0 = st as f32 * STOREY;
        let y1 = y0 + STOREY - if st + 1 < storeys { 0.2 } else { 0.0 };
        let door = z + t + 1.0 + (d - 2.0 * t - 3.0) * next();
        b.solid_box(wall, [px, y0, z + t], [px + 0.15, y1, door], y0 == 0.0);
        b.solid_box(
            wall,
            [px, y0, door + 1.0],
            [px + 0.15, y1, z + d - t],
            y0 == 0.0,
        );
        b.solid_box(
            wall,
            [px, y0 + 2.2, door],
            [px + 0.15, y1, door + 1.0],
            false,
        );
    }
}

/// A storey's height in the town (metres).
const STOREY: f32 = 3.0;

/// One wall of a town building: along x or z from `a`, at `c` on the other axis,
/// `t` thick and `h` high.
#[derive(Clone, Copy)]
struct Facade {
    wall: usize,
    along_x: bool,
    a: f32,
    c: f32,
    t: f32,
    h: f32,
    storeys: usize,
}

impl Facade {
    /// The solid box over `[s0, s1]` along the wall and `[y0, y1]` up it, if not empty.
    fn piece(&self, b: &mut SceneBuilder, s0: f32, s1: f32, y0: f32, y1: f32) {
        if s1 - s0 > 1e-3 && y1 - y0 > 1e-3 {
            let (a, c, t) = (self.a, self.c, self.t);
            let (lo, hi) = if self.along_x {
                ([a + s0, y0, c], [a + s1, y1, c + t])
            } else {
                ([c, y0, a + s0], [c + t, y1, a + s1])
            };
            b.solid_box(self.wall, lo, hi, y0 == 0.0);
        }
    }

    /// The wall, `len` long: piers between columns of 1 m openings every 2.5 m, a window
    /// on every storey of a column (a door on the ground floor of the middle column
    /// where `door`), solid between them.
    fn build(&self, b: &mut SceneBuilder, len: f32, door: bool) {
        let count = ((len - 1.5) / 2.5) as usize;
        let mut at = 0.0f32;
        for k in 0..count {
            let s0 = 1.0 + k as f32 * 2.5;
            let s1 = s0 + 1.0;
            self.piece(b, at, s0, 0.0, self.h);
            let mut y = 0.0f32;
            for st in 0..self.storeys {
                let base = st as f32 * STOREY;
                let (y0, y1) = if door && st == 0 && k == count / 2 {
                    (0.0, 2.2)
                } else {
                    (base + 0.9, base + 2.2)
                };
                self.piece(b, s0, s1, y, y0);
                y = y1;
            }
            self.piece(b, s0, s1, y, self.h);
            at = s1;
        }
        self.piece(b, at, len, 0.0, self.h);
    }
}

/// A closed bowl 0.3 m across opening towards +y (outer radius 0.15 m, inner 0.13 m,
/// the rim between them), a glazed ceramic of albedo 0.75: for PRT, whose inside both
/// shadows (the walls hide most of the sky) and interreflects. Flat-shaded triangles.
pub(crate) fn bowl() -> String {
    const RINGS: usize = 10;
    const SEGMENTS: usize = 32;
    let mut b = SceneBuilder::new();
    let glaze = b.material("glaze", [0.78, 0.75, 0.7], None);
    let at = |radius: f32, j: usize, k: usize| -> P {
        // j = 0 is the pole (the bottom), j = RINGS the rim.
        let theta = std::f32::consts::FRAC_PI_2 * j as f32 / RINGS as f32;
        let phi = std::f32::consts::TAU * (k % SEGMENTS) as f32 / SEGMENTS as f32;
        [
            radius * theta.sin() * phi.cos(),
            -radius * theta.cos() + 0.15,
            radius * theta.sin() * phi.sin(),
        ]
    };
    let tri = |b: &mut SceneBuilder, t: [P; 3], towards_centre: bool| {
        // Wind so the face looks away from (outer) or towards (inner) the sphere centre.
        let c = [0.0, 0.15, 0.0];
        let n = cross(sub(t[1], t[0]), sub(t[2], t[0]));
        let m = [
            (t[0][0] + t[1][0] + t[2][0]) / 3.0,
            (t[0][1] + t[1][1] + t[2][1]) / 3.0,
            (t[0][2] + t[1][2] + t[2][2]) / 3.0,
        ];
        let out = dot(n, sub(m, c)) > 0.0;
        let t = if out != towards_centre {
            t
        } else {
            [t[0], t[2], t[1]]
        };
        b.tris[glaze].extend(t);
    };
    for (radius, inner) in [(0.15f32, false), (0.13, true)] {
        for j in 0..RINGS {
            for k in 0..SEGMENTS {
                let (a, bb) = (at(radius, j, k), at(radius, j, k + 1));
                let (c, d) = (at(radius, j + 1, k + 1), at(radius, j + 1, k));
                if j > 0 {
                    tri(&mut b, [a, bb, c], inner);
                }
                tri(&mut b, [a, c, d], inner);
            }
        }
    }
    // The rim: an annulus at the top facing up.
    for k in 0..SEGMENTS {
        let q = [
            at(0.15, RINGS, k),
            at(0.15, RINGS, k + 1),
            at(0.13, RINGS, k + 1),
            at(0.13, RINGS, k),
        ];
        b.quad_normal(glaze, q, [0.0, 1.0, 0.0]);
    }
    b.finish("irv xtask assets: bowl")
}

#[cfg(test)]
mod tests {
    #[test]
    fn base64_matches_rfc_4648_vectors() {
        for (input, want) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(super::base64(input.as_bytes()), want);
        }
    }
}
