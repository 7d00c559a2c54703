//! Triangle meshes as the renderer draws them: non-indexed triangle lists with a normal,
//! a diffuse albedo and an emission per vertex.

use irv_sh::glam::Vec3;

/// A triangle list: every three vertices make one triangle. Positions are world space for
/// the static scene and object space (centred on the object's origin) for objects.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions (metres).
    pub positions: Vec<Vec3>,
    /// Unit normals. The renderer shades both sides, facing the camera.
    pub normals: Vec<Vec3>,
    /// Linear diffuse albedo (reflectance in [0, 1] per channel).
    pub albedo: Vec<Vec3>,
    /// Emitted radiance (the scene's units, as the bake's).
    pub emission: Vec<Vec3>,
}

impl Mesh {
    /// Number of vertices.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// Whether the mesh has no vertices.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Appends a flat-shaded triangle (its normal from the winding; none for degenerate
    /// triangles, which are skipped).
    pub fn push_triangle(&mut self, p: [Vec3; 3], albedo: Vec3, emission: Vec3) {
        let n = (p[1] - p[0]).cross(p[2] - p[0]);
        let len = n.length();
        if len <= 0.0 || !len.is_finite() {
            return;
        }
        let n = n / len;
        for v in p {
            self.positions.push(v);
            self.normals.push(n);
            self.albedo.push(albedo);
            self.emission.push(emission);
        }
    }

    /// Appends `other`, moved by `offset`.
    pub fn append(&mut self, other: &Mesh, offset: Vec3) {
        self.positions
            .extend(other.positions.iter().map(|&p| p + offset));
        self.normals.extend_from_slice(&other.normals);
        self.albedo.extend_from_slice(&other.albedo);
        self.emission.extend_from_slice(&other.emission);
    }

    /// A UV sphere of `radius` centred on the origin, smooth-shaded, `rings` ≥ 2 bands of
    /// latitude and `2 · rings` of longitude.
    pub fn sphere(radius: f32, rings: u32, albedo: Vec3) -> Mesh {
        let rings = rings.max(2);
        let segments = 2 * rings;
        let at = |r: u32, s: u32| {
            let theta = core::f32::consts::PI * r as f32 / rings as f32;
            let phi = 2.0 * core::f32::consts::PI * s as f32 / segments as f32;
            Vec3::new(
                theta.sin() * phi.cos(),
                theta.cos(),
                theta.sin() * phi.sin(),
            )
        };
        let mut m = Mesh::default();
        for r in 0..rings {
            for s in 0..segments {
                let (a, b, c, d) = (at(r, s), at(r + 1, s), at(r + 1, s + 1), at(r, s + 1));
                for tri in [[a, b, c], [a, c, d]] {
                    // The two pole rows have one degenerate triangle per quad.
                    if (tri[1] - tri[0]).cross(tri[2] - tri[0]).length() < 1e-9 {
                        continue;
                    }
                    for n in tri {
                        m.positions.push(n * radius);
                        m.normals.push(n);
                        m.albedo.push(albedo);
                        m.emission.push(Vec3::ZERO);
                    }
                }
            }
        }
        m
    }

    /// Smallest and largest corner of the positions (`None` when empty).
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let first = *self.positions.first()?;
        Some(
            self.positions
                .iter()
                .fold((first, first), |(lo, hi), &p| (lo.min(p), hi.max(p))),
        )
    }

    /// The vertices as the shader's `Vertex` records (four `vec4` each).
    pub(crate) fn gpu_vertices(&self) -> Vec<[f32; 16]> {
        (0..self.len())
            .map(|i| {
                let (p, n, a, e) = (
                    self.positions[i],
                    self.normals[i],
                    self.albedo[i],
                    self.emission[i],
                );
                [
                    p.x, p.y, p.z, 1.0, n.x, n.y, n.z, 0.0, a.x, a.y, a.z, 0.0, e.x, e.y, e.z, 0.0,
                ]
            })
            .collect()
    }
}
