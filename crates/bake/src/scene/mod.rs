//! glTF scenes as the baker sees them: world-space triangles, Lambertian materials,
//! punctual lights and the bake box.
//!
//! # Units
//! One photometric scale for everything that emits, so a scene needs no per-light fudge:
//! radiance is luminance in cd/m² (nits). Emission (`emissiveFactor` × `emissiveTexture` ×
//! `KHR_materials_emissive_strength`) and environment maps are read as cd/m²;
//! `KHR_lights_punctual` point and spot intensities are candela (a point light of `I` cd
//! gives `I / d²` lux at distance `d`), directional intensities lux. Baked radiance SH are
//! then in cd/m² and the irradiance evaluated from them in lux. Exposure is the
//! renderer's business.
//!
//! # Bad input
//! Never a panic and never a NaN: buffers shorter than declared, accessors outside their
//! views, indices out of range and non-finite positions, transforms or emission are errors
//! naming the mesh, primitive or item; degenerate triangles and non-triangle primitives
//! are dropped, and non-finite texture coordinates replaced by (0, 0), each counted in
//! [`ImportReport`].
//!
//! Layer rule: the scene is the data the baker starts from and imports nothing else of
//! the crate.

pub mod animation;
mod camera;
pub mod sky;

use std::path::{Path, PathBuf};

use gltf::mesh::Mode;
use irv_sh::glam::{Mat4, Vec2, Vec3, Vec4};

use crate::BakeError;
use crate::error::ImportError;
pub use camera::SceneCamera;
use camera::camera_in_world;

/// An axis-aligned box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// Minimum corner.
    pub min: Vec3,
    /// Maximum corner.
    pub max: Vec3,
}

impl Aabb {
    /// The empty box (grows with [`Aabb::extend`]).
    pub const EMPTY: Self = Self {
        min: Vec3::splat(f32::INFINITY),
        max: Vec3::splat(f32::NEG_INFINITY),
    };

    /// Grows the box to hold `p`.
    pub fn extend(&mut self, p: Vec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }

    /// Whether the box holds anything.
    pub fn is_empty(&self) -> bool {
        self.min.cmpgt(self.max).any()
    }
}

/// A world-space triangle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Triangle {
    /// Vertices, counter-clockwise seen from the front (winding fixed for mirroring
    /// transforms).
    pub p: [Vec3; 3],
    /// Texture coordinates of the set the material's textures use (zero without one).
    pub uv: [Vec2; 3],
    /// Index into [`Scene::materials`].
    pub material: u32,
}

/// How a material's alpha is treated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Alpha {
    /// Alpha ignored.
    Opaque,
    /// Transparent where alpha < the cutoff (foliage cards, fences).
    Mask(f32),
    /// Alpha blending; baked as opaque (documented: irv bakes no translucency yet).
    Blend,
}

/// A texture reference: which texture and which UV set.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TextureRef {
    /// Index into [`Scene::textures`].
    pub texture: u32,
    /// `TEXCOORD_n`.
    pub tex_coord: u32,
}

/// A Lambertian material.
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    /// The glTF name, or `#index`.
    pub name: String,
    /// Linear base colour and alpha (`baseColorFactor`).
    pub base_color: Vec4,
    /// Multiplies `base_color`.
    pub base_color_texture: Option<TextureRef>,
    /// Emitted luminance, cd/m² (`emissiveFactor` × `emissive_strength`).
    pub emissive: Vec3,
    /// Multiplies `emissive`.
    pub emissive_texture: Option<TextureRef>,
    /// Both faces are surfaces; otherwise a back-face hit is "inside geometry".
    pub double_sided: bool,
    /// Alpha treatment.
    pub alpha: Alpha,
}

/// How a texture repeats outside [0, 1].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wrap {
    /// `REPEAT`.
    Repeat,
    /// `CLAMP_TO_EDGE`.
    Clamp,
    /// `MIRRORED_REPEAT`.
    Mirror,
}

/// A decoded texture: linear RGBA (sRGB decoded: glTF stores base colour and emission
/// in sRGB), with its sampler's wrap modes.
#[derive(Clone, Debug, PartialEq)]
pub struct Texture {
    /// Texels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Row-major texels, top row first.
    pub texels: Vec<Vec4>,
    /// Horizontal wrap.
    pub wrap_s: Wrap,
    /// Vertical wrap.
    pub wrap_t: Wrap,
}

impl Texture {
    /// Nearest texel at `uv` with the sampler's wrap (bilinear filtering is not worth it
    /// at the scale probes see).
    pub fn sample(&self, uv: Vec2) -> Vec4 {
        let wrap = |x: f32, mode: Wrap| -> f32 {
            match mode {
                Wrap::Repeat => x - x.floor(),
                Wrap::Clamp => x.clamp(0.0, 1.0),
                Wrap::Mirror => {
                    let m = x.rem_euclid(2.0);
                    if m > 1.0 { 2.0 - m } else { m }
                }
            }
        };
        let u = wrap(uv.x, self.wrap_s);
        let v = wrap(uv.y, self.wrap_t);
        let x = ((u * self.width as f32) as u32).min(self.width - 1);
        let y = ((v * self.height as f32) as u32).min(self.height - 1);
        self.texels[(y * self.width + x) as usize]
    }
}

/// A `KHR_lights_punctual` light in world space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Light {
    /// Emits equally in all directions.
    Point {
        /// Position.
        position: Vec3,
        /// Colour × intensity, candela.
        intensity: Vec3,
        /// Distance beyond which it is cut off (`None`: infinite).
        range: Option<f32>,
    },
    /// A cone.
    Spot {
        /// Position.
        position: Vec3,
        /// Unit direction the cone points along.
        direction: Vec3,
        /// Colour × intensity, candela.
        intensity: Vec3,
        /// Cut-off distance.
        range: Option<f32>,
        /// Full intensity inside this angle from the axis (radians).
        inner_cone: f32,
        /// Zero outside this angle.
        outer_cone: f32,
    },
    /// Parallel light, like the sun.
    Directional {
        /// Unit direction the light travels.
        direction: Vec3,
        /// Colour × illuminance, lux.
        illuminance: Vec3,
    },
}

impl Light {
    /// Whether every number of the light is finite (a range may be `None`).
    pub fn is_finite(&self) -> bool {
        let range_ok = |r: Option<f32>| r.is_none_or(|r| !r.is_nan());
        match *self {
            Light::Point {
                position,
                intensity,
                range,
            } => position.is_finite() && intensity.is_finite() && range_ok(range),
            Light::Spot {
                position,
                direction,
                intensity,
                range,
                inner_cone,
                outer_cone,
            } => {
                position.is_finite()
                    && direction.is_finite()
                    && intensity.is_finite()
                    && range_ok(range)
                    && inner_cone.is_finite()
                    && outer_cone.is_finite()
            }
            Light::Directional {
                direction,
                illuminance,
            } => direction.is_finite() && illuminance.is_finite(),
        }
    }
}

/// What an import dropped or changed, reported in the bake summary.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ImportReport {
    /// Mesh instances (node × mesh) imported.
    pub mesh_instances: usize,
    /// Triangles kept.
    pub triangles: usize,
    /// Zero-area triangles dropped.
    pub degenerate_triangles: usize,
    /// Points, lines and strips of lines dropped (only triangles bound light).
    pub non_triangle_primitives: usize,
    /// Triangles whose winding was flipped because their node mirrors (negative scale).
    pub mirrored_triangles: usize,
    /// Texture coordinates that were NaN or infinite, replaced by (0, 0) (a texture
    /// lookup needs a finite point; the triangle's shape is still sound, so it is kept).
    pub non_finite_texcoords: usize,
}

/// A scene ready to bake.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// The glTF file.
    pub path: PathBuf,
    /// World-space triangles.
    pub triangles: Vec<Triangle>,
    /// Materials (one more than the glTF's: the last is glTF's default material).
    pub materials: Vec<Material>,
    /// Decoded textures, by glTF texture index.
    pub textures: Vec<Texture>,
    /// Punctual lights.
    pub lights: Vec<Light>,
    /// The box of a node whose `extras` hold `"irv_bake_box": true`: its unit cube
    /// [-1, 1]³ transformed to world space (Blender's cube empty).
    pub bake_box: Option<Aabb>,
    /// Bounds of all triangles.
    pub bounds: Aabb,
    /// The glTF's perspective cameras, in node order (viewers start from the first).
    pub cameras: Vec<SceneCamera>,
    /// What was dropped or changed.
    pub report: ImportReport,
}

impl Scene {
    /// Loads a `.gltf` (with external or embedded buffers) or `.glb` file.
    pub fn load(path: &Path) -> Result<Self, BakeError> {
        let bytes = std::fs::read(path).map_err(|source| BakeError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::from_slice(&bytes, path)
    }

    /// Imports glTF bytes; `path` names the file in errors and resolves relative URIs.
    pub fn from_slice(bytes: &[u8], path: &Path) -> Result<Self, BakeError> {
        let gltf = gltf::Gltf::from_slice(bytes).map_err(|source| ImportError::Gltf {
            path: path.to_owned(),
            source,
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        let buffers = load_buffers(&gltf, base)?;
        let doc = &gltf.document;

        let textures = doc
            .textures()
            .map(|t| load_texture(&t, &buffers, base))
            .collect::<Result<Vec<_>, _>>()?;
        let mut materials: Vec<Material> = doc.materials().map(|m| material(&m)).collect();
        for m in &materials {
            if !m.emissive.is_finite() || !m.base_color.is_finite() {
                return Err(BakeError::NonFinite {
                    item: format!("material {} emission or colour", m.name),
                });
            }
        }
        let default_material = materials.len() as u32;
        materials.push(Material {
            name: "glTF default".into(),
            base_color: Vec4::ONE,
            base_color_texture: None,
            emissive: Vec3::ZERO,
            emissive_texture: None,
            double_sided: false,
            alpha: Alpha::Opaque,
        });

        let mut scene = Scene {
            path: path.to_owned(),
            triangles: Vec::new(),
            materials,
            textures,
            lights: Vec::new(),
            bake_box: None,
            bounds: Aabb::EMPTY,
            cameras: Vec::new(),
            report: ImportReport::default(),
        };
        let mut cameras: Vec<(usize, SceneCamera)> = Vec::new();
        let Some(root) = doc.default_scene().or_else(|| doc.scenes().next()) else {
            return Err(BakeError::from(ImportError::EmptyScene {
                path: path.to_owned(),
            }));
        };
        // Depth-first with explicit transforms; glTF forbids cycles and the parser checks
        // indices, but bound the depth anyway against hostile files.
        let mut stack: Vec<(gltf::Node, Mat4, usize)> =
            root.nodes().map(|n| (n, Mat4::IDENTITY, 0)).collect();
        while let Some((node, parent, depth)) = stack.pop() {
            let local = Mat4::from_cols_array_2d(&node.transform().matrix());
            let world = parent * local;
            let name = node
                .name()
                .map(str::to_owned)
                .unwrap_or_else(|| format!("#{}", node.index()));
            if !world.is_finite() {
                return Err(BakeError::NonFinite {
                    item: format!("node {name}'s transform"),
                });
            }
            if let Some(mesh) = node.mesh() {
                scene.add_mesh(&mesh, world, &buffers, default_material)?;
            }
            if let Some(light) = node.light() {
                scene.lights.push(light_in_world(&light, world, &name)?);
            }
            if let Some(camera) = node
                .camera()
                .and_then(|c| camera_in_world(&c, world, &name))
            {
                cameras.push((node.index(), camera));
            }
            if let Some(extras) = node.extras() {
                let v: serde_json::Value =
                    serde_json::from_str(extras.get()).unwrap_or(serde_json::Value::Null);
                if v.get("irv_bake_box").and_then(|b| b.as_bool()) == Some(true) {
                    let mut b = Aabb::EMPTY;
                    for k in 0..8 {
                        let c = Vec3::new(
                            if k & 1 == 0 { -1.0 } else { 1.0 },
                            if k & 2 == 0 { -1.0 } else { 1.0 },
                            if k & 4 == 0 { -1.0 } else { 1.0 },
                        );
                        b.extend(world.transform_point3(c));
                    }
                    scene.bake_box = Some(b);
                }
            }
            if depth < 256 {
                stack.extend(node.children().map(|c| (c, world, depth + 1)));
            }
        }
        cameras.sort_by_key(|c| c.0);
        scene.cameras = cameras.into_iter().map(|c| c.1).collect();
        if scene.triangles.is_empty() {
            return Err(BakeError::from(ImportError::EmptyScene {
                path: path.to_owned(),
            }));
        }
        scene.report.triangles = scene.triangles.len();
        Ok(scene)
    }

    fn add_mesh(
        &mut self,
        mesh: &gltf::Mesh,
        world: Mat4,
        buffers: &[Vec<u8>],
        default_material: u32,
    ) -> Result<(), BakeError> {
        self.report.mesh_instances += 1;
        let mirrored = world.determinant() < 0.0;
        let mesh_name = mesh
            .name()
            .map(str::to_owned)
            .unwrap_or_else(|| format!("#{}", mesh.index()));
        for prim in mesh.primitives() {
            let item = format!("mesh {mesh_name}, primitive {}", prim.index());
            if prim.mode() != Mode::Triangles {
                // Strips and fans are rare in exported scenes; points and lines bound no
                // light. Counted, not guessed at.
                self.report.non_triangle_primitives += 1;
                continue;
            }
            let material = prim
                .material()
                .index()
                .map_or(default_material, |i| i as u32);
            let m = &self.materials[material as usize];
            let uv_set = m
                .base_color_texture
                .or(m.emissive_texture)
                .map_or(0, |t| t.tex_coord);
            let Some(pos_acc) = prim.get(&gltf::Semantic::Positions) else {
                return Err(BakeError::from(ImportError::Accessor {
                    item,
                    what: "no POSITION attribute".into(),
                }));
            };
            check_accessor(&pos_acc, buffers, &item)?;
            if let Some(acc) = prim.indices() {
                check_accessor(&acc, buffers, &item)?;
            }
            if let Some(acc) = prim.get(&gltf::Semantic::TexCoords(uv_set)) {
                check_accessor(&acc, buffers, &item)?;
            }
            let reader = prim.reader(|b| buffers.get(b.index()).map(Vec::as_slice));
            let positions: Vec<Vec3> = reader
                .read_positions()
                .map(|it| {
                    it.map(|p| world.transform_point3(Vec3::from_array(p)))
                        .collect()
                })
                .unwrap_or_default();
            if let Some(bad) = positions.iter().position(|p| !p.is_finite()) {
                return Err(BakeError::NonFinite {
                    item: format!("{item}, vertex {bad} (after its node's transform)"),
                });
            }
            let mut uvs: Vec<Vec2> = reader
                .read_tex_coords(uv_set)
                .map(|t| t.into_f32().map(Vec2::from_array).collect())
                .unwrap_or_default();
            for uv in &mut uvs {
                if !uv.is_finite() {
                    *uv = Vec2::ZERO;
                    self.report.non_finite_texcoords += 1;
                }
            }
            let indices = read_indices(&reader, positions.len(), &item)?;
            for (k, tri) in indices.chunks_exact(3).enumerate() {
                let mut p = [0, 1, 2].map(|k| positions[tri[k] as usize]);
                let mut uv =
                    [0, 1, 2].map(|k| uvs.get(tri[k] as usize).copied().unwrap_or(Vec2::ZERO));
                let area2 = (p[1] - p[0]).cross(p[2] - p[0]).length_squared();
                if !area2.is_finite() {
                    return Err(BakeError::NonFinite {
                        item: format!("{item}, triangle {k}'s area (absurd coordinates)"),
                    });
                }
                if area2 <= 0.0 {
                    self.report.degenerate_triangles += 1;
                    continue;
                }
                if mirrored {
                    // A mirroring transform turns the winding around: restore it so the
                    // front face stays the front face.
                    p.swap(1, 2);
                    uv.swap(1, 2);
                    self.report.mirrored_triangles += 1;
                }
                for q in p {
                    self.bounds.extend(q);
                }
                self.triangles.push(Triangle { p, uv, material });
            }
        }
        Ok(())
    }
}

/// A primitive's triangle indices (its vertices in order where it has none), each
/// checked against the vertex count.
fn read_indices<'a, 's, F>(
    reader: &gltf::mesh::Reader<'a, 's, F>,
    vertices: usize,
    item: &str,
) -> Result<Vec<u32>, BakeError>
where
    F: Clone + Fn(gltf::Buffer<'a>) -> Option<&'s [u8]>,
{
    let indices: Vec<u32> = match reader.read_indices() {
        Some(i) => i.into_u32().collect(),
        None => (0..vertices as u32).collect(),
    };
    if let Some(&bad) = indices.iter().find(|&&i| i as usize >= vertices) {
        return Err(BakeError::from(ImportError::IndexOutOfRange {
            item: item.to_owned(),
            index: bad,
            vertices,
        }));
    }
    Ok(indices)
}

/// A glTF file parsed, with its buffers loaded (embedded, GLB or beside it).
fn read_gltf(path: &Path) -> Result<(gltf::Gltf, Vec<Vec<u8>>), BakeError> {
    let bytes = std::fs::read(path).map_err(|source| BakeError::Io {
        path: path.to_owned(),
        source,
    })?;
    let gltf = gltf::Gltf::from_slice(&bytes).map_err(|source| ImportError::Gltf {
        path: path.to_owned(),
        source,
    })?;
    let base = path.parent().unwrap_or(Path::new("."));
    let buffers = load_buffers(&gltf, base)?;
    Ok((gltf, buffers))
}

/// One glTF mesh in its own object space (no node transform): what PRT transfer is
/// computed for. The mesh's primitives are merged; vertices are not shared between them.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectMesh {
    /// The glTF mesh name, or `#index`.
    pub name: String,
    /// Vertex positions (object space, metres).
    pub positions: Vec<Vec3>,
    /// Unit vertex normals: the file's `NORMAL`, or area-weighted face normals where it
    /// has none (or a zero one).
    pub normals: Vec<Vec3>,
    /// Albedo per vertex: its primitive's base colour factor (textures are not sampled).
    pub albedo: Vec<Vec3>,
    /// Triangle indices into the vertices (degenerate triangles dropped).
    pub indices: Vec<u32>,
}

/// Every mesh of a glTF file in object space, in the file's mesh order (meshes with no
/// triangles are skipped). Accessors are bounds-checked as [`Scene::load`] checks them.
pub fn load_object_meshes(path: &Path) -> Result<Vec<ObjectMesh>, BakeError> {
    let (gltf, buffers) = read_gltf(path)?;
    let mut out = Vec::new();
    for mesh in gltf.document.meshes() {
        let name = mesh
            .name()
            .map(str::to_owned)
            .unwrap_or_else(|| format!("#{}", mesh.index()));
        let mut m = ObjectMesh {
            name: name.clone(),
            positions: Vec::new(),
            normals: Vec::new(),
            albedo: Vec::new(),
            indices: Vec::new(),
        };
        for prim in mesh.primitives() {
            let item = format!("mesh {name}, primitive {}", prim.index());
            if prim.mode() != Mode::Triangles {
                continue;
            }
            let albedo =
                Vec4::from_array(prim.material().pbr_metallic_roughness().base_color_factor())
                    .truncate();
            if !albedo.is_finite() {
                return Err(BakeError::NonFinite {
                    item: format!("{item}'s base colour"),
                });
            }
            let Some(pos_acc) = prim.get(&gltf::Semantic::Positions) else {
                return Err(BakeError::from(ImportError::Accessor {
                    item,
                    what: "no POSITION attribute".into(),
                }));
            };
            check_accessor(&pos_acc, &buffers, &item)?;
            if let Some(acc) = prim.indices() {
                check_accessor(&acc, &buffers, &item)?;
            }
            let normal_acc = prim.get(&gltf::Semantic::Normals);
            if let Some(acc) = &normal_acc {
                check_accessor(acc, &buffers, &item)?;
            }
            let reader = prim.reader(|b| buffers.get(b.index()).map(Vec::as_slice));
            let positions: Vec<Vec3> = reader
                .read_positions()
                .map(|it| it.map(Vec3::from_array).collect())
                .unwrap_or_default();
            if let Some(bad) = positions.iter().position(|p| !p.is_finite()) {
                return Err(BakeError::NonFinite {
                    item: format!("{item}, vertex {bad}"),
                });
            }
            let mut normals: Vec<Vec3> = reader
                .read_normals()
                .map(|it| it.map(Vec3::from_array).collect())
                .unwrap_or_default();
            if normals.len() != positions.len() {
                normals = vec![Vec3::ZERO; positions.len()];
            }
            let indices = read_indices(&reader, positions.len(), &item)?;
            // Face normals, area-weighted, for vertices the file gives none (or a zero
            // or non-finite one).
            let mut face_sum = vec![Vec3::ZERO; positions.len()];
            let first = m.positions.len() as u32;
            for tri in indices.chunks_exact(3) {
                let p = [0, 1, 2].map(|k| positions[tri[k] as usize]);
                let n2 = (p[1] - p[0]).cross(p[2] - p[0]);
                let area2 = n2.length_squared();
                if area2.is_nan() || area2 <= 0.0 {
                    continue;
                }
                for &k in tri {
                    face_sum[k as usize] += n2;
                }
                m.indices.extend(tri.iter().map(|&k| first + k));
            }
            for (k, p) in positions.iter().enumerate() {
                let n = normals[k];
                let n = if n.is_finite() && n.length_squared() > 0.0 {
                    n.normalize()
                } else {
                    face_sum[k].normalize_or(Vec3::Y)
                };
                m.positions.push(*p);
                m.normals.push(n);
                m.albedo.push(albedo);
            }
        }
        if !m.indices.is_empty() {
            out.push(m);
        }
    }
    if out.is_empty() {
        return Err(BakeError::from(ImportError::EmptyScene {
            path: path.to_owned(),
        }));
    }
    Ok(out)
}

/// The world-space path of node `name`'s translation animation (its first animation
/// channel targeting translation): key times and the node's origin at each, through its
/// parents' (static) transforms. The path joins the keys linearly whatever the sampler:
/// exact for linear samplers; a cubic spline's keys are taken at its values (its
/// tangents ignored); a step sampler's object jumps from key to key, where the path
/// moves between them, so its samples between keys light places the object never is.
pub fn load_node_path(
    path: &Path,
    name: &str,
) -> Result<crate::scene::animation::AnimationPath, BakeError> {
    let (gltf, buffers) = read_gltf(path)?;
    let doc = &gltf.document;
    let not_found = |what: String| BakeError::settings(what);
    let node = doc
        .nodes()
        .find(|n| n.name() == Some(name))
        .ok_or_else(|| not_found(format!("{}: no node named {name:?}", path.display())))?;
    // The parents' transform: find the chain from a root down to the node.
    let mut parent_of = vec![None; doc.nodes().len()];
    for n in doc.nodes() {
        for c in n.children() {
            parent_of[c.index()] = Some(n.index());
        }
    }
    let nodes: Vec<gltf::Node> = doc.nodes().collect();
    let mut parent_world = Mat4::IDENTITY;
    let mut at = parent_of[node.index()];
    let mut depth = 0;
    while let Some(p) = at {
        parent_world = Mat4::from_cols_array_2d(&nodes[p].transform().matrix()) * parent_world;
        at = parent_of[p];
        depth += 1;
        if depth > 256 {
            return Err(not_found(format!(
                "node {name:?}: its parents form a cycle"
            )));
        }
    }
    for anim in doc.animations() {
        for channel in anim.channels() {
            let target = channel.target();
            if target.node().index() != node.index()
                || target.property() != gltf::animation::Property::Translation
            {
                continue;
            }
            let item = format!("animation {}, channel {}", anim.index(), channel.index());
            let sampler = channel.sampler();
            check_accessor(&sampler.input(), &buffers, &item)?;
            check_accessor(&sampler.output(), &buffers, &item)?;
            let reader = channel.reader(|b| buffers.get(b.index()).map(Vec::as_slice));
            let times: Vec<f32> = reader
                .read_inputs()
                .map(|i| i.collect())
                .unwrap_or_default();
            let values: Vec<Vec3> = match reader.read_outputs() {
                Some(gltf::animation::util::ReadOutputs::Translations(t)) => {
                    t.map(Vec3::from_array).collect()
                }
                _ => Vec::new(),
            };
            let values = if sampler.interpolation() == gltf::animation::Interpolation::CubicSpline {
                // (in-tangent, value, out-tangent) per key.
                values.chunks_exact(3).map(|c| c[1]).collect()
            } else {
                values
            };
            let positions = values
                .iter()
                .map(|v| parent_world.transform_point3(*v))
                .collect();
            return crate::scene::animation::AnimationPath::new(times, positions);
        }
    }
    Err(not_found(format!(
        "{}: node {name:?} has no translation animation",
        path.display()
    )))
}

fn material(m: &gltf::Material) -> Material {
    let pbr = m.pbr_metallic_roughness();
    let tex = |info: Option<gltf::texture::Info>| {
        info.map(|i| TextureRef {
            texture: i.texture().index() as u32,
            tex_coord: i.tex_coord(),
        })
    };
    Material {
        name: m
            .name()
            .map(str::to_owned)
            .unwrap_or_else(|| format!("#{}", m.index().unwrap_or(0))),
        base_color: Vec4::from_array(pbr.base_color_factor()),
        base_color_texture: tex(pbr.base_color_texture()),
        emissive: Vec3::from_array(m.emissive_factor()) * m.emissive_strength().unwrap_or(1.0),
        emissive_texture: tex(m.emissive_texture()),
        double_sided: m.double_sided(),
        alpha: match m.alpha_mode() {
            gltf::material::AlphaMode::Opaque => Alpha::Opaque,
            gltf::material::AlphaMode::Mask => Alpha::Mask(m.alpha_cutoff().unwrap_or(0.5)),
            gltf::material::AlphaMode::Blend => Alpha::Blend,
        },
    }
}

fn light_in_world(
    light: &gltf::khr_lights_punctual::Light,
    world: Mat4,
    node: &str,
) -> Result<Light, BakeError> {
    use gltf::khr_lights_punctual::Kind;
    let color = Vec3::from_array(light.color()) * light.intensity();
    let position = world.transform_point3(Vec3::ZERO);
    // Lights point along their node's -Z.
    let direction = world.transform_vector3(-Vec3::Z).normalize_or_zero();
    if !color.is_finite() || !position.is_finite() {
        return Err(BakeError::NonFinite {
            item: format!("light on node {node}"),
        });
    }
    Ok(match light.kind() {
        Kind::Point => Light::Point {
            position,
            intensity: color,
            range: light.range(),
        },
        Kind::Spot {
            inner_cone_angle,
            outer_cone_angle,
        } => Light::Spot {
            position,
            direction,
            intensity: color,
            range: light.range(),
            inner_cone: inner_cone_angle,
            outer_cone: outer_cone_angle,
        },
        Kind::Directional => Light::Directional {
            direction,
            illuminance: color,
        },
    })
}

fn load_buffers(gltf: &gltf::Gltf, base: &Path) -> Result<Vec<Vec<u8>>, BakeError> {
    gltf.document
        .buffers()
        .map(|b| {
            let index = b.index();
            let data = match b.source() {
                gltf::buffer::Source::Bin => gltf.blob.clone().ok_or_else(|| {
                    BakeError::from(ImportError::Buffer {
                        index,
                        what: "refers to the GLB binary chunk, which is missing".into(),
                    })
                })?,
                gltf::buffer::Source::Uri(uri) => read_uri(uri, base)
                    .map_err(|what| BakeError::from(ImportError::Buffer { index, what }))?,
            };
            if data.len() < b.length() {
                return Err(BakeError::from(ImportError::Buffer {
                    index,
                    what: format!(
                        "holds {} bytes, the glTF declares {}",
                        data.len(),
                        b.length()
                    ),
                }));
            }
            Ok(data)
        })
        .collect()
}

/// A buffer or image URI: a base64 `data:` URI or a file relative to the glTF.
fn read_uri(uri: &str, base: &Path) -> Result<Vec<u8>, String> {
    if let Some(rest) = uri.strip_prefix("data:") {
        let (_, data) = rest
            .split_once(";base64,")
            .ok_or_else(|| "data URI without ;base64,".to_owned())?;
        return decode_base64(data).ok_or_else(|| "malformed base64 in data URI".to_owned());
    }
    let path = base.join(percent_decode(uri));
    std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))
}

fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%'
            && i + 2 < b.len()
            && let Ok(v) = u8::from_str_radix(s.get(i + 1..i + 3).unwrap_or(""), 16)
        {
            out.push(v);
            i += 3;
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

fn decode_base64(s: &str) -> Option<Vec<u8>> {
    let val = |c: u8| -> Option<u32> {
        Some(match c {
            b'A'..=b'Z' => (c - b'A') as u32,
            b'a'..=b'z' => (c - b'a' + 26) as u32,
            b'0'..=b'9' => (c - b'0' + 52) as u32,
            b'+' | b'-' => 62,
            b'/' | b'_' => 63,
            _ => return None,
        })
    };
    let clean: Vec<u8> = s
        .bytes()
        .filter(|c| !c.is_ascii_whitespace() && *c != b'=')
        .collect();
    let mut out = Vec::with_capacity(clean.len() * 3 / 4);
    for chunk in clean.chunks(4) {
        let mut acc = 0u32;
        for &c in chunk {
            acc = acc << 6 | val(c)?;
        }
        match chunk.len() {
            4 => out.extend_from_slice(&[(acc >> 16) as u8, (acc >> 8) as u8, acc as u8]),
            3 => out.extend_from_slice(&[(acc >> 10) as u8, (acc >> 2) as u8]),
            2 => out.push((acc >> 4) as u8),
            _ => return None,
        }
    }
    Some(out)
}

/// Checks that every element of `acc` lies inside its view and buffer (the reader would
/// otherwise panic or read garbage on a hostile file).
fn check_accessor(acc: &gltf::Accessor, buffers: &[Vec<u8>], item: &str) -> Result<(), BakeError> {
    let bad = |what: String| {
        BakeError::from(ImportError::Accessor {
            item: item.to_owned(),
            what,
        })
    };
    if acc.sparse().is_some() {
        return Err(bad(format!(
            "accessor {} is sparse (not supported)",
            acc.index()
        )));
    }
    let Some(view) = acc.view() else {
        return Err(bad(format!("accessor {} has no buffer view", acc.index())));
    };
    let buffer_len = buffers.get(view.buffer().index()).map_or(0, Vec::len);
    let view_end = view.offset().checked_add(view.length());
    if view_end.is_none_or(|e| e > buffer_len) {
        return Err(bad(format!(
            "buffer view {} ends past its buffer ({buffer_len} bytes)",
            view.index()
        )));
    }
    let elem = acc.size();
    let stride = view.stride().unwrap_or(elem).max(elem);
    if acc.count() > 0 {
        let end = (acc.count() - 1)
            .checked_mul(stride)
            .and_then(|x| x.checked_add(acc.offset()))
            .and_then(|x| x.checked_add(elem));
        if end.is_none_or(|e| e > view.length()) {
            return Err(bad(format!(
                "accessor {} ({} elements) ends past buffer view {}",
                acc.index(),
                acc.count(),
                view.index()
            )));
        }
    }
    Ok(())
}

fn load_texture(t: &gltf::Texture, buffers: &[Vec<u8>], base: &Path) -> Result<Texture, BakeError> {
    let image = t.source();
    let item = format!("#{}", image.index());
    let bytes = match image.source() {
        gltf::image::Source::View { view, .. } => {
            let data = buffers.get(view.buffer().index()).ok_or_else(|| {
                BakeError::from(ImportError::Image {
                    item: item.clone(),
                    message: "its buffer is missing".into(),
                })
            })?;
            let end = view.offset() + view.length();
            data.get(view.offset()..end)
                .ok_or_else(|| {
                    BakeError::from(ImportError::Image {
                        item: item.clone(),
                        message: "its buffer view ends past the buffer".into(),
                    })
                })?
                .to_vec()
        }
        gltf::image::Source::Uri { uri, .. } => read_uri(uri, base).map_err(|message| {
            BakeError::from(ImportError::Image {
                item: format!("{item} ({uri})"),
                message,
            })
        })?,
    };
    let decoded = image::load_from_memory(&bytes).map_err(|e| {
        BakeError::from(ImportError::Image {
            item: item.clone(),
            message: e.to_string(),
        })
    })?;
    let rgba = decoded.to_rgba8();
    let srgb = |c: u8| {
        let c = c as f32 / 255.0;
        if c <= 0.04045 {
            c / 12.92
        } else {
            ((c + 0.055) / 1.055).powf(2.4)
        }
    };
    let texels = rgba
        .pixels()
        .map(|p| Vec4::new(srgb(p[0]), srgb(p[1]), srgb(p[2]), p[3] as f32 / 255.0))
        .collect();
    let wrap = |w: gltf::texture::WrappingMode| match w {
        gltf::texture::WrappingMode::Repeat => Wrap::Repeat,
        gltf::texture::WrappingMode::ClampToEdge => Wrap::Clamp,
        gltf::texture::WrappingMode::MirroredRepeat => Wrap::Mirror,
    };
    let sampler = t.sampler();
    Ok(Texture {
        width: rgba.width(),
        height: rgba.height(),
        texels,
        wrap_s: wrap(sampler.wrap_s()),
        wrap_t: wrap(sampler.wrap_t()),
    })
}
