//! Criterion benchmarks of the hot SH operations (`cargo xtask bench sh`).
//!
//! Goals from issue 2: L2 basis ≤ 5 ns per direction; 512×256 equirect projection at L2
//! ≤ 5 ms on one core; rotation of L2 RGB ≤ 50 ns and L6 RGB ≤ 1 µs (building the band
//! matrices included); L2 irradiance evaluation ≤ 5 ns.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use irv_sh::basis::eval_basis_fixed;
use irv_sh::glam::{Mat3, Quat, Vec3};
use irv_sh::project::{EquirectImage, project_equirect};
use irv_sh::{IrradianceConstants, ShRgbL2, ShRotationL2, ShRotator};

fn directions(n: usize) -> Vec<Vec3> {
    (0..n as u32)
        .map(|i| irv_sh::project::spherical_fibonacci(i, n as u32))
        .collect()
}

/// Per-direction costs are measured over a batch of 1024 directions whose results are
/// stored (as a renderer or baker would), reported as throughput: ns per direction is
/// 1000 / (Melem/s). Timing single calls through `black_box` instead measures the
/// store-forwarding of the returned array, ~5x the real cost.
const BATCH: usize = 1024;

fn basis(c: &mut Criterion) {
    let dirs = directions(BATCH);
    let mut g = c.benchmark_group("basis");
    g.throughput(Throughput::Elements(BATCH as u64));
    macro_rules! eval_n {
        ($name:literal, $n:literal) => {
            let mut out = vec![[0.0f32; $n]; BATCH];
            g.bench_function($name, |b| {
                b.iter(|| {
                    for (o, d) in out.iter_mut().zip(black_box(&dirs)) {
                        *o = eval_basis_fixed::<$n>(*d);
                    }
                    black_box(&out);
                })
            });
        };
    }
    eval_n!("L1", 4);
    eval_n!("L2", 9);
    eval_n!("L4", 25);
    eval_n!("L8", 81);
    g.finish();
}

fn projection(c: &mut Criterion) {
    let (w, h) = (512usize, 256usize);
    let texels: Vec<Vec3> = (0..w * h)
        .map(|k| Vec3::new((k % 7) as f32, (k % 13) as f32 * 0.1, 1.0))
        .collect();
    let img = EquirectImage {
        width: w,
        height: h,
        texels: &texels,
    };
    c.bench_function("project equirect 512x256 L2", |b| {
        b.iter(|| black_box(project_equirect::<9>(black_box(&img)).unwrap()))
    });
}

fn rotation(c: &mut Criterion) {
    let r = Mat3::from_quat(Quat::from_euler(
        irv_sh::glam::EulerRot::YXZ,
        0.3,
        -1.1,
        2.0,
    ));
    let l2 = ShRgbL2::new(std::array::from_fn(|i| Vec3::splat(i as f32 * 0.1 + 0.3)));
    c.bench_function("rotate L2 RGB (matrices + apply)", |b| {
        b.iter(|| black_box(ShRotationL2::new(black_box(r)).rotate(black_box(&l2))))
    });
    c.bench_function("rotate L2 RGB (rotate_l2, one pass)", |b| {
        b.iter(|| black_box(irv_sh::rotate::rotate_l2(black_box(r), black_box(&l2))))
    });
    let prepared = ShRotationL2::new(r);
    c.bench_function("rotate L2 RGB (apply a prepared rotation)", |b| {
        b.iter(|| black_box(black_box(&prepared).rotate(black_box(&l2))))
    });
    let mut rot = ShRotator::new(7).unwrap();
    let mut coeffs: Vec<Vec3> = (0..49).map(|i| Vec3::splat(i as f32 * 0.01)).collect();
    c.bench_function("rotate L6 RGB (matrices + apply)", |b| {
        b.iter(|| {
            rot.set_rotation(black_box(r));
            rot.rotate_in_place(black_box(&mut coeffs)).unwrap();
        })
    });
    c.bench_function("rotate L6 RGB (direct: Euler angles, no matrices)", |b| {
        b.iter(|| {
            rot.rotate_direct(black_box(r), black_box(&mut coeffs))
                .unwrap()
        })
    });
    let rot2 = ShRotator::new(3).unwrap();
    let mut c2: Vec<Vec3> = l2.coeffs.to_vec();
    c.bench_function("rotate L2 RGB (direct: Euler angles, no matrices)", |b| {
        b.iter(|| {
            rot2.rotate_direct(black_box(r), black_box(&mut c2))
                .unwrap()
        })
    });
    rot.set_rotation(r);
    c.bench_function("rotate L6 RGB (apply a prepared rotation)", |b| {
        b.iter(|| {
            black_box(&rot)
                .rotate_in_place(black_box(&mut coeffs))
                .unwrap()
        })
    });
}

fn irradiance(c: &mut Criterion) {
    let dirs = directions(BATCH);
    let sh = ShRgbL2::new(std::array::from_fn(|i| {
        Vec3::new(1.0, 0.5, 0.25) * (i as f32 + 1.0)
    }));
    let k = IrradianceConstants::from_radiance(&sh);
    let mut out = vec![Vec3::ZERO; BATCH];
    let mut g = c.benchmark_group("L2 irradiance");
    g.throughput(Throughput::Elements(BATCH as u64));
    g.bench_function("ShRgbL2::irradiance", |b| {
        b.iter(|| {
            let sh = black_box(&sh);
            for (o, n) in out.iter_mut().zip(black_box(&dirs)) {
                *o = sh.irradiance(*n);
            }
            black_box(&out);
        })
    });
    g.bench_function("IrradianceConstants::eval", |b| {
        b.iter(|| {
            let k = black_box(&k);
            for (o, n) in out.iter_mut().zip(black_box(&dirs)) {
                *o = k.eval(*n);
            }
            black_box(&out);
        })
    });
    g.finish();
}

criterion_group!(benches, basis, projection, rotation, irradiance);
criterion_main!(benches);
