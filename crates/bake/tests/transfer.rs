//! PRT transfer (`irv_bake::prt`): a convex object's unshadowed transfer is
//! irradiance shading exactly; a bowl's shadowed transfer darkens its inside, its
//! interreflected transfer brightens it again, and both agree with a brute-force path
//! tracer written here (its own ray–triangle test, no BVH) under the same SH lighting.

mod common;

use std::path::PathBuf;

use irv_bake::ObjectMesh;
use irv_bake::control::BakeControl;
use irv_bake::prt::{TransferSettings, bake_transfer};
use irv_format::{AlignedBytes, TransferKind, transfer_to_bytes};
use irv_runtime::{ObjectLighting, PrtLighting, PrtObject};
use irv_sh::glam::{DVec3, Quat, Vec3};
use irv_sh::{ShRgb, ShRotator};

/// Writes `text` to a fresh file and loads its meshes.
fn load(name: &str, text: &str) -> Vec<ObjectMesh> {
    let dir = std::env::temp_dir().join(format!("irv-transfer-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path: PathBuf = dir.join(name);
    std::fs::write(&path, text).unwrap();
    irv_bake::load_object_meshes(&path).unwrap()
}

/// A one-mesh glTF whose primitive uses a material of base colour `albedo`.
fn gltf_with_albedo(positions: &[f32], indices: &[u32], albedo: [f32; 3]) -> String {
    let material = format!(
        r#", "materials": [{{"pbrMetallicRoughness": {{"baseColorFactor": [{}, {}, {}, 1.0]}}}}]"#,
        albedo[0], albedo[1], albedo[2]
    );
    let text = common::gltf::gltf(positions, indices, "", &material, None);
    let patched = text.replace(r#""indices": 1}"#, r#""indices": 1, "material": 0}"#);
    assert_ne!(patched, text, "the helper's primitive JSON changed");
    patched
}

/// Triangles `(a, b, c)` wound so their face normal agrees with `outward(centroid)`.
fn push_oriented(
    positions: &[Vec3],
    indices: &mut Vec<u32>,
    t: [u32; 3],
    outward: impl Fn(Vec3) -> Vec3,
) {
    let [a, b, c] = t.map(|k| positions[k as usize]);
    let n = (b - a).cross(c - a);
    if n.dot(outward((a + b + c) / 3.0)) >= 0.0 {
        indices.extend(t);
    } else {
        indices.extend([t[0], t[2], t[1]]);
    }
}

/// A sphere of radius 0.5: an icosahedron subdivided twice (162 vertices, shared).
fn icosphere() -> (Vec<f32>, Vec<u32>) {
    let g = (1.0 + 5f32.sqrt()) / 2.0;
    let mut p: Vec<Vec3> = [
        [-1.0, g, 0.0],
        [1.0, g, 0.0],
        [-1.0, -g, 0.0],
        [1.0, -g, 0.0],
        [0.0, -1.0, g],
        [0.0, 1.0, g],
        [0.0, -1.0, -g],
        [0.0, 1.0, -g],
        [g, 0.0, -1.0],
        [g, 0.0, 1.0],
        [-g, 0.0, -1.0],
        [-g, 0.0, 1.0],
    ]
    .map(|v| Vec3::from_array(v).normalize())
    .to_vec();
    let mut faces: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..2 {
        let mut cache = std::collections::HashMap::new();
        let mut mid = |a: u32, b: u32, p: &mut Vec<Vec3>| {
            *cache.entry((a.min(b), a.max(b))).or_insert_with(|| {
                p.push(((p[a as usize] + p[b as usize]) / 2.0).normalize());
                p.len() as u32 - 1
            })
        };
        faces = faces
            .iter()
            .flat_map(|&[a, b, c]| {
                let (ab, bc, ca) = (mid(a, b, &mut p), mid(b, c, &mut p), mid(c, a, &mut p));
                [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
            })
            .collect();
    }
    let mut indices = Vec::new();
    for f in faces {
        push_oriented(&p, &mut indices, f, |c| c);
    }
    (
        p.iter().flat_map(|v| (*v * 0.5).to_array()).collect(),
        indices,
    )
}

/// A closed bowl opening towards +y: outer hemisphere of radius 1, inner of 0.85, and
/// the rim between them; each surface has its own vertices (so its own normals).
/// Returns the positions, indices and the index of the inner surface's bottom vertex.
fn bowl() -> (Vec<f32>, Vec<u32>, u32) {
    const RINGS: usize = 8;
    const SEGMENTS: usize = 24;
    let mut p: Vec<Vec3> = Vec::new();
    let mut indices = Vec::new();
    let mut inner_bottom = 0;
    for (radius, inward) in [(1.0f32, false), (0.85, true)] {
        let pole = p.len() as u32;
        if inward {
            inner_bottom = pole;
        }
        p.push(Vec3::new(0.0, -radius, 0.0));
        let ring = |j: usize, k: usize| pole + 1 + (j * SEGMENTS + k % SEGMENTS) as u32;
        for j in 0..RINGS {
            let theta = core::f32::consts::FRAC_PI_2 * (j + 1) as f32 / RINGS as f32;
            for k in 0..SEGMENTS {
                let phi = core::f32::consts::TAU * k as f32 / SEGMENTS as f32;
                p.push(
                    radius
                        * Vec3::new(
                            theta.sin() * phi.cos(),
                            -theta.cos(),
                            theta.sin() * phi.sin(),
                        ),
                );
            }
        }
        let outward = |c: Vec3| if inward { -c } else { c };
        for k in 0..SEGMENTS {
            push_oriented(
                &p,
                &mut indices,
                [pole, ring(0, k), ring(0, k + 1)],
                outward,
            );
            for j in 0..RINGS - 1 {
                let q = [
                    ring(j, k),
                    ring(j, k + 1),
                    ring(j + 1, k + 1),
                    ring(j + 1, k),
                ];
                push_oriented(&p, &mut indices, [q[0], q[1], q[2]], outward);
                push_oriented(&p, &mut indices, [q[0], q[2], q[3]], outward);
            }
        }
    }
    // The rim: an annulus in y = 0 facing +y.
    let first = p.len() as u32;
    for k in 0..SEGMENTS {
        let phi = core::f32::consts::TAU * k as f32 / SEGMENTS as f32;
        for r in [1.0f32, 0.85] {
            p.push(Vec3::new(r * phi.cos(), 0.0, r * phi.sin()));
        }
    }
    let rim = |k: usize, inner: usize| first + (2 * (k % SEGMENTS) + inner) as u32;
    for k in 0..SEGMENTS {
        let q = [rim(k, 0), rim(k + 1, 0), rim(k + 1, 1), rim(k, 1)];
        push_oriented(&p, &mut indices, [q[0], q[1], q[2]], |_| Vec3::Y);
        push_oriented(&p, &mut indices, [q[0], q[2], q[3]], |_| Vec3::Y);
    }
    (
        p.iter().flat_map(|v| v.to_array()).collect(),
        indices,
        inner_bottom,
    )
}

/// Distant lighting: a bright sky above a dim ground, a little warm from +x.
fn lighting() -> ShRgb<9> {
    let mut sh = ShRgb::<9>::ZERO;
    let c = [
        [2.0, 1.9, 1.8],
        [0.9, 0.95, 1.1],  // y
        [0.1, 0.05, -0.1], // z
        [0.3, 0.2, 0.05],  // x
        [0.05, 0.02, 0.0],
        [0.0, 0.03, 0.02],
        [-0.2, -0.18, -0.15],
        [0.04, 0.0, -0.02],
        [0.1, 0.08, 0.05],
    ];
    for (o, v) in sh.coeffs.iter_mut().zip(c) {
        *o = Vec3::from_array(v);
    }
    sh
}

fn settings(kind: TransferKind, rays: u32, bounces: u32) -> TransferSettings {
    TransferSettings {
        bands: 3,
        kind,
        bounces,
        rays,
        seed: 7,
    }
}

/// Bakes and shades every vertex of mesh 0 under [`lighting`] through the runtime.
fn shade(meshes: &[ObjectMesh], s: &TransferSettings) -> Vec<Vec3> {
    let bake = bake_transfer(meshes, s, BakeControl::default()).unwrap();
    let bytes = AlignedBytes::copy_from(&transfer_to_bytes(&bake.data).unwrap());
    let object = PrtObject::from_bytes(bytes.as_bytes()).unwrap();
    let world = ObjectLighting {
        centroid: Vec3::ZERO,
        sh: lighting(),
        gradient: [ShRgb::ZERO; 3],
    };
    let rotator = ShRotator::new(3).unwrap();
    let l = PrtLighting::new(&world, Quat::IDENTITY, Vec3::ZERO, false, &rotator).unwrap();
    let mut out = vec![Vec3::ZERO; meshes[0].positions.len()];
    object.shade(0, &l, &mut out).unwrap();
    out
}

#[test]
fn unshadowed_transfer_of_a_convex_object_is_irradiance_shading() {
    let (p, i) = icosphere();
    let albedo = [0.8, 0.5, 0.25];
    let meshes = load("sphere.gltf", &gltf_with_albedo(&p, &i, albedo));
    let rho = Vec3::from_array(albedo);
    let sh = lighting();
    let mut worst = 0.0f32;
    for kind in [
        TransferKind::Unshadowed,
        TransferKind::Shadowed,
        TransferKind::Interreflected,
    ] {
        let shaded = shade(&meshes, &settings(kind, 256, 2));
        for (v, got) in shaded.iter().enumerate() {
            // The plain irradiance path: irv-sh's clamped-cosine evaluation.
            let want = rho / core::f32::consts::PI * sh.irradiance(meshes[0].normals[v]);
            let err = (*got - want).abs().max_element() / want.max_element();
            worst = worst.max(err);
            assert!(
                err < 1e-5,
                "{} vertex {v}: {got} against {want}",
                kind.name()
            );
        }
    }
    eprintln!("worst relative difference over 3 kinds x 162 vertices: {worst:.2e}");
    // The sphere blocks none of its own rays (every ray leaves above the vertex's plane).
    let bake = bake_transfer(
        &meshes,
        &settings(TransferKind::Shadowed, 256, 0),
        BakeControl::default(),
    )
    .unwrap();
    assert_eq!(bake.blocked_fraction, 0.0);
}

/// Möller–Trumbore over every triangle: the nearest hit `(t, triangle, b1, b2)`.
fn brute_force_hit(
    p: &[DVec3],
    tris: &[[u32; 3]],
    o: DVec3,
    d: DVec3,
) -> Option<(f64, usize, f64, f64)> {
    let mut best: Option<(f64, usize, f64, f64)> = None;
    for (k, t) in tris.iter().enumerate() {
        let [a, b, c] = t.map(|i| p[i as usize]);
        let (e1, e2) = (b - a, c - a);
        let q = d.cross(e2);
        let det = e1.dot(q);
        if det.abs() < 1e-14 {
            continue;
        }
        let s = o - a;
        let u = s.dot(q) / det;
        let r = s.cross(e1);
        let v = d.dot(r) / det;
        let t = e2.dot(r) / det;
        if u >= 0.0 && v >= 0.0 && u + v <= 1.0 && t > 1e-9 && best.is_none_or(|b| t < b.0) {
            best = Some((t, k, u, v));
        }
    }
    best
}

/// Outgoing radiance at a surface point by path tracing under the SH lighting, with
/// `bounces` bounces: the quantity transfer vectors encode, estimated independently.
struct PathTracer<'a> {
    p: Vec<DVec3>,
    n: Vec<DVec3>,
    albedo: DVec3,
    tris: Vec<[u32; 3]>,
    sky: &'a ShRgb<9>,
    rng: u64,
}

impl PathTracer<'_> {
    fn uniform(&mut self) -> f64 {
        self.rng = irv_bake::trace::integrator::hash64(self.rng);
        (self.rng >> 11) as f64 / (1u64 << 53) as f64
    }

    fn radiance(&mut self, x: DVec3, n: DVec3, bounces: u32) -> DVec3 {
        // A cosine-distributed direction about n.
        let (u, w) = (self.uniform(), self.uniform());
        let (r, phi) = (u.sqrt(), core::f64::consts::TAU * w);
        let t1 = if n.x.abs() > 0.5 { DVec3::Y } else { DVec3::X }
            .cross(n)
            .normalize();
        let t2 = n.cross(t1);
        let d = (t1 * r * phi.cos() + t2 * r * phi.sin() + n * (1.0 - u).sqrt()).normalize();
        let incoming = match brute_force_hit(&self.p, &self.tris, x + n * 1e-6, d) {
            None => {
                let y = irv_sh::basis::eval_basis_fixed::<9>(d.as_vec3());
                self.sky
                    .coeffs
                    .iter()
                    .zip(y)
                    .fold(DVec3::ZERO, |acc, (c, y)| acc + c.as_dvec3() * y as f64)
            }
            Some((t, k, b1, b2)) => {
                let [a, b, c] = self.tris[k].map(|i| self.p[i as usize]);
                let front = (b - a).cross(c - a).dot(d) < 0.0;
                if bounces == 0 || !front {
                    DVec3::ZERO
                } else {
                    let [na, nb, nc] = self.tris[k].map(|i| self.n[i as usize]);
                    let ny = (na * (1.0 - b1 - b2) + nb * b1 + nc * b2).normalize();
                    self.radiance(x + d * t, ny, bounces - 1)
                }
            }
        };
        // ρ/π ∫ L cos dω with pdf cos/π: ρ · L.
        self.albedo * incoming
    }
}

#[test]
fn a_bowl_shadows_and_interreflects_as_a_path_tracer_sees_it() {
    let (p, i, inner_bottom) = bowl();
    let albedo = [0.8, 0.7, 0.6];
    let meshes = load("bowl.gltf", &gltf_with_albedo(&p, &i, albedo));
    let mesh = &meshes[0];
    let unshadowed = shade(&meshes, &settings(TransferKind::Unshadowed, 0, 0));
    let shadowed = shade(&meshes, &settings(TransferKind::Shadowed, 1024, 0));
    let inter = shade(&meshes, &settings(TransferKind::Interreflected, 1024, 2));

    // The inner surface's vertices: inside the bowl, below the rim.
    let inner: Vec<usize> = (inner_bottom as usize..inner_bottom as usize + 1 + 8 * 24)
        .filter(|&v| mesh.positions[v].y < -0.2)
        .collect();
    let lum = |c: Vec3| c.dot(Vec3::new(0.2126, 0.7152, 0.0722));
    let mean = |x: &[Vec3]| inner.iter().map(|&v| lum(x[v])).sum::<f32>() / inner.len() as f32;
    let (mu, ms, mi) = (mean(&unshadowed), mean(&shadowed), mean(&inter));
    eprintln!(
        "inside the bowl, mean luminance: unshadowed {mu:.4}, shadowed {ms:.4}, interreflected {mi:.4}"
    );
    assert!(
        ms < 0.8 * mu,
        "shadowing must darken the inside: {ms} against {mu}"
    );
    assert!(
        mi > 1.1 * ms,
        "interreflection must brighten it: {mi} against {ms}"
    );
    for &v in &inner {
        assert!(lum(shadowed[v]) < lum(unshadowed[v]) + 1e-4, "vertex {v}");
        assert!(lum(inter[v]) > lum(shadowed[v]), "vertex {v}");
    }

    // Brute force at a spread of vertices: the bottom, two inner rings, the rim and the
    // outside.
    let ring = |j: usize, k: usize| inner_bottom as usize + 1 + j * 24 + k;
    let checks = [
        inner_bottom as usize,
        ring(2, 5),
        ring(4, 11),
        ring(6, 17),
        1 + 3 * 24 + 2,
    ];
    let tris: Vec<[u32; 3]> = mesh
        .indices
        .chunks_exact(3)
        .map(|t| [t[0], t[1], t[2]])
        .collect();
    let sky = lighting();
    let mut tracer = PathTracer {
        p: mesh.positions.iter().map(|v| v.as_dvec3()).collect(),
        n: mesh.normals.iter().map(|v| v.as_dvec3()).collect(),
        albedo: DVec3::from_array(albedo.map(f64::from)),
        tris,
        sky: &sky,
        rng: 1,
    };
    const PATHS: usize = 8192;
    // Stated tolerance, in units of the vertex's unshadowed luminance: the reference's
    // noise at 8192 paths (1 σ ≈ 0.4 %), the transfer's at 1024 rays (≈ 0.6 %), and for
    // interreflection the linear interpolation of bounce transfer across triangles.
    const TOLERANCE: f32 = 0.02;
    let mut worst = [0.0f32; 2];
    for &v in &checks {
        let (x, n) = (mesh.positions[v].as_dvec3(), mesh.normals[v].as_dvec3());
        for (k, (bounces, prt)) in [(0, &shadowed), (2, &inter)].into_iter().enumerate() {
            let sum: DVec3 = (0..PATHS).map(|_| tracer.radiance(x, n, bounces)).sum();
            let reference = (sum / PATHS as f64).as_vec3();
            let err = (lum(prt[v]) - lum(reference)).abs() / lum(unshadowed[v]);
            worst[k] = worst[k].max(err);
            eprintln!(
                "vertex {v} ({:.2} {:.2} {:.2}), {bounces} bounces: transfer {:.4}, path traced {:.4}, unshadowed {:.4}",
                x.x,
                x.y,
                x.z,
                lum(prt[v]),
                lum(reference),
                lum(unshadowed[v])
            );
            assert!(
                err < TOLERANCE,
                "vertex {v}, {bounces} bounces: off by {err:.3}"
            );
        }
    }
    eprintln!(
        "worst difference: shadowed {:.4}, interreflected {:.4} (of unshadowed)",
        worst[0], worst[1]
    );
    // The tolerance is tight enough to tell the kinds apart at the bottom of the bowl.
    let b = inner_bottom as usize;
    assert!((lum(inter[b]) - lum(shadowed[b])) / lum(unshadowed[b]) > 3.0 * TOLERANCE);
}

#[test]
fn transfer_is_the_same_for_any_thread_count() {
    let (p, i, _) = bowl();
    let meshes = load("bowl-threads.gltf", &gltf_with_albedo(&p, &i, [0.5; 3]));
    let s = settings(TransferKind::Interreflected, 64, 1);
    let run = |threads| {
        let control = BakeControl {
            threads,
            ..BakeControl::default()
        };
        bake_transfer(&meshes, &s, control).unwrap().data
    };
    assert_eq!(run(1), run(2));
}

#[test]
fn bad_settings_are_refused_with_the_reason() {
    let (p, i) = icosphere();
    let meshes = load("sphere-bad.gltf", &gltf_with_albedo(&p, &i, [1.0; 3]));
    for (s, what) in [
        (
            TransferSettings {
                bands: 7,
                ..settings(TransferKind::Shadowed, 16, 0)
            },
            "bands",
        ),
        (
            TransferSettings {
                bands: 0,
                ..settings(TransferKind::Shadowed, 16, 0)
            },
            "bands",
        ),
        (settings(TransferKind::Shadowed, 0, 0), "rays"),
        (settings(TransferKind::Interreflected, 16, 0), "bounces"),
    ] {
        let e = bake_transfer(&meshes, &s, BakeControl::default()).unwrap_err();
        assert!(e.to_string().contains(what), "{e}");
    }
}
