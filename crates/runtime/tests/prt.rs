//! PRT shading (`irv_runtime::prt`) against a reference that uses no SH rotation code:
//! the lighting an object sees is re-projected by quadrature from the world lighting
//! evaluated at rotated directions.

use irv_format::transfer::TransferVertex;
use irv_format::{AlignedBytes, TransferData, TransferKind, TransferMesh, transfer_to_bytes};
use irv_runtime::{ObjectLighting, PrtLighting, PrtObject, RuntimeError};
use irv_sh::glam::{DVec3, Mat3, Quat, Vec3};
use irv_sh::{ShRgb, ShRotator};

struct Rng(u64);

impl Rng {
    fn f32(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
    fn signed(&mut self) -> f32 {
        2.0 * self.f32() - 1.0
    }
    fn unit(&mut self) -> Vec3 {
        loop {
            let v = Vec3::new(self.signed(), self.signed(), self.signed());
            if v.length_squared() > 0.01 && v.length_squared() <= 1.0 {
                return v.normalize();
            }
        }
    }
    fn rotation(&mut self) -> Quat {
        Quat::from_axis_angle(self.unit(), 3.0 * self.signed())
    }
    fn sh<const N: usize>(&mut self, scale: f32) -> ShRgb<N> {
        let mut sh = ShRgb::<N>::ZERO;
        for c in &mut sh.coeffs {
            *c = Vec3::new(self.signed(), self.signed(), self.signed()) * scale;
        }
        sh
    }
}

/// A transfer file of `verts` random vertices with random vectors (L`bands - 1`).
fn transfer_file(bands: u8, verts: usize, seed: u64) -> AlignedBytes {
    let mut rng = Rng(seed);
    let per = (bands as usize).pow(2) * 3;
    let mesh = TransferMesh {
        name: "random".into(),
        vertices: (0..verts)
            .map(|_| TransferVertex {
                position: [rng.signed(), rng.signed(), rng.signed()],
                normal: rng.unit().to_array(),
            })
            .collect(),
        indices: (0..verts as u32 / 3 * 3).collect(),
        vectors: (0..verts * per).map(|_| rng.signed()).collect(),
    };
    let data = TransferData {
        bands,
        kind: TransferKind::Shadowed,
        bounces: 0,
        rays: 16,
        meshes: vec![mesh],
        metadata: Default::default(),
    };
    AlignedBytes::copy_from(&transfer_to_bytes(&data).unwrap())
}

/// `g` with `g(ω) = f(M ω)`, projected by a product Gauss rule exact for the degree
/// (no rotation code: `f` is evaluated at `M ω`).
fn reproject<const N: usize>(f: &ShRgb<N>, m: Mat3) -> ShRgb<N> {
    let mut out = [DVec3::ZERO; N];
    for (d, w) in irv_sh::quadrature::sphere_rule(12) {
        let y = irv_sh::basis::eval_basis_fixed::<N>(d.as_vec3());
        let fy = irv_sh::basis::eval_basis_fixed::<N>((m * d.as_vec3()).normalize());
        let value: DVec3 = f
            .coeffs
            .iter()
            .zip(fy)
            .map(|(c, y)| c.as_dvec3() * y as f64)
            .sum();
        for i in 0..N {
            out[i] += value * (w * y[i] as f64);
        }
    }
    let mut sh = ShRgb::<N>::ZERO;
    for (o, v) in sh.coeffs.iter_mut().zip(out) {
        *o = v.as_vec3();
    }
    sh
}

fn dot<const N: usize>(t: &[f32], l: &ShRgb<N>) -> Vec3 {
    t.chunks_exact(3)
        .zip(&l.coeffs)
        .map(|(t, l)| Vec3::new(t[0], t[1], t[2]) * *l)
        .sum()
}

fn still(sh: ShRgb<9>) -> ObjectLighting<9> {
    ObjectLighting {
        centroid: Vec3::ZERO,
        sh,
        gradient: [ShRgb::ZERO; 3],
    }
}

fn shade(object: &PrtObject<'_>, l: &PrtLighting<9>) -> Vec<Vec3> {
    let mut out = vec![Vec3::ZERO; object.file().mesh(0).unwrap().vertices.len()];
    object.shade(0, l, &mut out).unwrap();
    out
}

fn largest_difference(a: &[Vec3], b: &[Vec3]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(a, b)| (*a - *b).abs().max_element())
        .fold(0.0, f32::max)
}

#[test]
fn rotating_the_object_and_its_lighting_together_leaves_shading_unchanged() {
    let bytes = transfer_file(3, 40, 1);
    let object = PrtObject::from_bytes(bytes.as_bytes()).unwrap();
    let rotator = ShRotator::new(3).unwrap();
    let mut rng = Rng(2);
    for _ in 0..20 {
        let world = rng.sh::<9>(1.0);
        let (q, t) = (rng.rotation(), Vec3::new(rng.signed(), 5.0, rng.signed()));
        let at_rest =
            PrtLighting::new(&still(world), Quat::IDENTITY, Vec3::ZERO, false, &rotator).unwrap();
        // The lighting turned with the object: g(Rω) = f(ω), i.e. g(ω) = f(R⁻¹ω).
        let r = Mat3::from_quat(q);
        let turned = reproject(&world, r.transpose());
        let moved = PrtLighting::new(&still(turned), q, t, false, &rotator).unwrap();
        let (a, b) = (shade(&object, &at_rest), shade(&object, &moved));
        let d = largest_difference(&a, &b);
        assert!(d < 2e-5, "shading changed by {d}");
    }
}

#[test]
fn rotating_only_the_object_shades_it_as_the_rotated_lighting_predicts() {
    let bytes = transfer_file(3, 40, 3);
    let object = PrtObject::from_bytes(bytes.as_bytes()).unwrap();
    let mesh = object.file().mesh(0).unwrap();
    let rotator = ShRotator::new(3).unwrap();
    let mut rng = Rng(4);
    for _ in 0..20 {
        let world = rng.sh::<9>(1.0);
        let q = rng.rotation();
        let l = PrtLighting::new(&still(world), q, Vec3::ZERO, false, &rotator).unwrap();
        let got = shade(&object, &l);
        // The object sees the world from R ω: g(ω) = f(Rω).
        let seen = reproject(&world, Mat3::from_quat(q));
        let want: Vec<Vec3> = mesh
            .vectors
            .chunks_exact(27)
            .map(|t| dot(t, &seen))
            .collect();
        assert!(largest_difference(&got, &want) < 2e-5);
        let unrotated =
            PrtLighting::new(&still(world), Quat::IDENTITY, Vec3::ZERO, false, &rotator).unwrap();
        assert!(
            largest_difference(&got, &shade(&object, &unrotated)) > 1e-2,
            "the rotation must matter"
        );
    }
}

#[test]
fn with_the_gradient_each_vertex_sees_the_lighting_at_its_world_position() {
    let bytes = transfer_file(3, 30, 5);
    let object = PrtObject::from_bytes(bytes.as_bytes()).unwrap();
    let mesh = object.file().mesh(0).unwrap();
    let rotator = ShRotator::new(3).unwrap();
    let mut rng = Rng(6);
    for _ in 0..10 {
        let world = ObjectLighting {
            centroid: Vec3::new(rng.signed(), rng.signed(), rng.signed()) * 3.0,
            sh: rng.sh::<9>(1.0),
            gradient: [rng.sh::<9>(0.3), rng.sh::<9>(0.3), rng.sh::<9>(0.3)],
        };
        let (q, t) = (rng.rotation(), world.centroid + Vec3::new(0.1, -0.2, 0.05));
        let l = PrtLighting::new(&world, q, t, true, &rotator).unwrap();
        let got = shade(&object, &l);
        let r = Mat3::from_quat(q);
        let want: Vec<Vec3> = mesh
            .vertices
            .iter()
            .zip(mesh.vectors.chunks_exact(27))
            .map(|(v, tv)| {
                let y = r * Vec3::from_array(v.position) + t;
                dot(tv, &reproject(&world.extrapolate(y), r))
            })
            .collect();
        let d = largest_difference(&got, &want);
        assert!(d < 5e-5, "off by {d}");
        let without = PrtLighting::new(&world, q, t, false, &rotator).unwrap();
        assert!(largest_difference(&got, &shade(&object, &without)) > 1e-2);
    }
}

#[test]
fn lower_band_lighting_shades_with_the_lowest_coefficients() {
    let bytes = transfer_file(5, 12, 7);
    let object = PrtObject::from_bytes(bytes.as_bytes()).unwrap();
    let mesh = object.file().mesh(0).unwrap();
    let rotator = ShRotator::new(3).unwrap();
    let sh = Rng(8).sh::<9>(1.0);
    let l = PrtLighting::new(&still(sh), Quat::IDENTITY, Vec3::ZERO, false, &rotator).unwrap();
    let got = shade(&object, &l);
    for (g, t) in got.iter().zip(mesh.vectors.chunks_exact(75)) {
        assert!((*g - dot(&t[..27], &sh)).abs().max_element() < 1e-6);
    }
}

#[test]
fn bad_calls_are_errors_not_panics() {
    let bytes = transfer_file(3, 9, 9);
    let object = PrtObject::from_bytes(bytes.as_bytes()).unwrap();
    let rotator = ShRotator::new(3).unwrap();
    let l = PrtLighting::new(
        &still(ShRgb::ZERO),
        Quat::IDENTITY,
        Vec3::ZERO,
        false,
        &rotator,
    )
    .unwrap();
    let mut out = vec![Vec3::ZERO; 9];
    assert!(matches!(
        object.shade(1, &l, &mut out),
        Err(RuntimeError::MeshIndex { mesh: 1, count: 1 })
    ));
    assert!(matches!(
        object.shade(0, &l, &mut out[..8]),
        Err(RuntimeError::OutputLength {
            expected: 9,
            found: 8
        })
    ));
    let small = ShRotator::new(2).unwrap();
    assert!(matches!(
        PrtLighting::new(
            &still(ShRgb::ZERO),
            Quat::IDENTITY,
            Vec3::ZERO,
            false,
            &small
        ),
        Err(RuntimeError::RotatorBands {
            rotator: 2,
            needed: 3
        })
    ));
    let nan = Quat::from_xyzw(f32::NAN, 0.0, 0.0, 1.0);
    assert!(matches!(
        PrtLighting::new(&still(ShRgb::ZERO), nan, Vec3::ZERO, false, &rotator),
        Err(RuntimeError::NonFiniteTransform)
    ));
    // Truncated input.
    let junk = AlignedBytes::copy_from(b"\x89IRT\r\n\x1a\n");
    assert!(matches!(
        PrtObject::from_bytes(junk.as_bytes()),
        Err(RuntimeError::Format(_))
    ));
}
