//! The real light probes in `../shared/envmaps/`: SH irradiance against brute-force
//! cosine integration of the same maps, published coefficients, and the loaders.

mod common;

use common::shared_dir;
use irv_sh::env::{self, EnvLayout, EnvMap};
use irv_sh::glam::{DVec3, Vec3};
use irv_sh::project::{
    cube_direction, cube_rect_solid_angle, equirect_texel, spherical_fibonacci_f64,
};
use irv_sh::{Convention, ShRgbVec};

/// Every texel of a map as (direction, radiance × solid angle).
fn weighted_texels(map: &EnvMap) -> Vec<(DVec3, DVec3)> {
    match map {
        EnvMap::Equirect {
            width,
            height,
            texels,
        } => texels
            .iter()
            .enumerate()
            .map(|(k, t)| {
                let (d, w) = equirect_texel(*width, *height, k % width, k / width);
                (d, t.as_dvec3() * w)
            })
            .collect(),
        EnvMap::Cube { size, faces } => {
            let step = 2.0 / *size as f64;
            let mut out = Vec::new();
            for (f, texels) in faces.iter().enumerate() {
                for (k, t) in texels.iter().enumerate() {
                    let (s0, t0) = (
                        -1.0 + step * (k % size) as f64,
                        -1.0 + step * (k / size) as f64,
                    );
                    let d = cube_direction(f, s0 + 0.5 * step, t0 + 0.5 * step).normalize();
                    out.push((
                        d,
                        t.as_dvec3() * cube_rect_solid_angle(s0, s0 + step, t0, t0 + step),
                    ));
                }
            }
            out
        }
        _ => unreachable!("the shared probes are equirectangular maps and cube maps"),
    }
}

struct ErrorStats {
    /// Mean of |E_SH - E| / E over normals and channels.
    mean: f64,
    /// Max of |E_SH - E| / E.
    max: f64,
    /// Max of |E_SH - E| / ∫L (the scale of the rigorous kernel bound).
    max_of_total: f64,
    /// Max relative disagreement between irv and brute force with the *truncated* kernel.
    pipeline: f64,
}

/// Legendre P_l(t) by the three-term recurrence (the test's own).
fn legendre(l: usize, t: f64) -> f64 {
    let (mut a, mut b) = (1.0, t);
    if l == 0 {
        return 1.0;
    }
    for k in 1..l {
        let c = ((2 * k + 1) as f64 * t * b - k as f64 * a) / (k + 1) as f64;
        a = b;
        b = c;
    }
    b
}

/// Zonal factors of the clamped cosine, from their defining integral
/// `Â_l = 2π ∫_0^1 t P_l(t) dt` (Gauss–Legendre, exact), not irv's closed form.
fn kernel_factors(bands: usize) -> Vec<f64> {
    let (x, w) = irv_sh::quadrature::gauss_legendre(64);
    (0..bands)
        .map(|l| {
            2.0 * std::f64::consts::PI
                * x.iter()
                    .zip(&w)
                    .map(|(xi, wi)| {
                        let t = 0.5 * (xi + 1.0);
                        0.5 * wi * t * legendre(l, t)
                    })
                    .sum::<f64>()
        })
        .collect()
}

/// The truncated kernel `A_L(t) = Σ_{l<L} Â_l (2l+1)/4π P_l(t)` (addition theorem).
fn truncated_kernel(factors: &[f64], t: f64) -> f64 {
    factors
        .iter()
        .enumerate()
        .map(|(l, a)| a * (2 * l + 1) as f64 / (4.0 * std::f64::consts::PI) * legendre(l, t))
        .sum()
}

/// `max_t |max(0, t) - A_L(t)|`: irradiance from `bands` bands is within this times ∫L
/// of the truth for *any* non-negative lighting, since the error is ∫ L (A - A_L).
fn kernel_bound(factors: &[f64]) -> f64 {
    (0..=20_000)
        .map(|i| {
            let t = -1.0 + 2.0 * i as f64 / 20_000.0;
            (t.max(0.0) - truncated_kernel(factors, t)).abs()
        })
        .fold(0.0, f64::max)
}

/// Errors of SH irradiance for each band count in `band_counts`, over 200 Fibonacci
/// normals and 3 channels, in one pass over the texels.
fn irradiance_errors(map: &EnvMap, band_counts: &[usize]) -> Vec<ErrorStats> {
    let texels = weighted_texels(map);
    let total = texels.iter().fold(DVec3::ZERO, |a, (_, lw)| a + *lw);
    let shs: Vec<ShRgbVec> = band_counts
        .iter()
        .map(|b| map.project(*b).unwrap())
        .collect();
    let factors: Vec<Vec<f64>> = band_counts.iter().map(|b| kernel_factors(*b)).collect();
    // The truncated kernels are polynomials of degree < 5: tabulate them finely in t
    // and interpolate linearly (error < 1e-9) instead of a Legendre series per texel.
    const TABLE: usize = 1 << 16;
    let tables: Vec<Vec<f64>> = factors
        .iter()
        .map(|f| {
            (0..=TABLE)
                .map(|i| truncated_kernel(f, -1.0 + 2.0 * i as f64 / TABLE as f64))
                .collect()
        })
        .collect();
    let n_normals = 200;
    let mut stats: Vec<ErrorStats> = band_counts
        .iter()
        .map(|_| ErrorStats {
            mean: 0.0,
            max: 0.0,
            max_of_total: 0.0,
            pipeline: 0.0,
        })
        .collect();
    for i in 0..n_normals {
        let n = spherical_fibonacci_f64(i, n_normals);
        let mut brute = DVec3::ZERO;
        let mut truncated = vec![DVec3::ZERO; band_counts.len()];
        for (d, lw) in &texels {
            let t = n.dot(*d).clamp(-1.0, 1.0);
            brute += *lw * t.max(0.0);
            let x = (t + 1.0) * 0.5 * TABLE as f64;
            let k = (x as usize).min(TABLE - 1);
            let frac = x - k as f64;
            for (acc, table) in truncated.iter_mut().zip(&tables) {
                *acc += *lw * (table[k] + (table[k + 1] - table[k]) * frac);
            }
        }
        for ((s, sh), tr) in stats.iter_mut().zip(&shs).zip(&truncated) {
            let got = sh.irradiance(n.as_vec3()).as_dvec3();
            for ch in 0..3 {
                let rel = (got[ch] - brute[ch]).abs() / brute[ch];
                s.mean += rel / (3 * n_normals) as f64;
                s.max = s.max.max(rel);
                s.max_of_total = s.max_of_total.max((got[ch] - brute[ch]).abs() / total[ch]);
                s.pipeline = s.pipeline.max((got[ch] - tr[ch]).abs() / total[ch]);
            }
        }
    }
    stats
}

fn probes() -> Vec<(String, EnvMap)> {
    let dir = shared_dir().join("envmaps");
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".hdr") || n.ends_with(".dds"))
        .collect();
    names.sort();
    assert!(
        names.len() >= 9,
        "expected the 5 .hdr and 4 .dds probes in {}",
        dir.display()
    );
    names
        .into_iter()
        .map(|n| {
            let map = env::load(&dir.join(&n), EnvLayout::Auto).unwrap_or_else(|e| panic!("{e}"));
            (n, map)
        })
        .collect()
}

#[test]
fn sh_irradiance_matches_brute_force_on_real_probes() {
    // Two checks per probe and band count:
    // 1. irv's projection + convolution + evaluation equals brute-force integration of the
    //    map against the truncated kernel A_L (addition theorem): exact up to f32 rounding.
    // 2. Against the true clamped cosine, the error is at most max|max(0,t) - A_L(t)| ∫L,
    //    a bound from the kernel alone that holds for any lighting. The relative errors
    //    per normal are reported: they are large where a probe is dark (Ennis's room
    //    facing away from the window), which is why engines judge SH on bright sides.
    let (f2, f4) = (kernel_factors(3), kernel_factors(5));
    let (b2, b4) = (kernel_bound(&f2), kernel_bound(&f4));
    println!("kernel bounds: L2 {:.4} ∫L, L4 {:.4} ∫L", b2, b4);
    println!(
        "{:<20} {:>9} {:>9} {:>10} {:>9} {:>9} {:>10}",
        "probe", "L2 mean", "L2 max", "L2 max/∫L", "L4 mean", "L4 max", "L4 max/∫L"
    );
    for (name, map) in probes() {
        let mut both = irradiance_errors(&map, &[3, 5]).into_iter();
        let (l2, l4) = (both.next().unwrap(), both.next().unwrap());
        println!(
            "{name:<20} {:>8.2}% {:>8.2}% {:>10.5} {:>8.2}% {:>8.2}% {:>10.5}",
            100.0 * l2.mean,
            100.0 * l2.max,
            l2.max_of_total,
            100.0 * l4.mean,
            100.0 * l4.max,
            l4.max_of_total
        );
        for (label, st, bound) in [("L2", &l2, b2), ("L4", &l4, b4)] {
            assert!(
                st.pipeline < 1e-5,
                "{name} {label}: irv differs from the truncated kernel by {:e} ∫L",
                st.pipeline
            );
            assert!(
                st.max_of_total <= bound,
                "{name} {label}: error {} ∫L exceeds the kernel bound {bound}",
                st.max_of_total
            );
        }
        assert!(
            l4.mean < l2.mean,
            "{name}: 25 coefficients must beat 9 on average"
        );
    }
}

#[test]
fn grace_cathedral_matches_ramamoorthi_hanrahan_table() {
    // Ramamoorthi and Hanrahan (2001), Figure 4, Grace Cathedral, L_lm in their frame.
    // The DirectX SDK's grace-cube.dds is the same probe, authored for Direct3D's
    // left-handed world; irv reads cube maps with the Vulkan/D3D face table, so the
    // projection is in that left-handed frame: mirror z to reach irv's right-handed one,
    // then convert to R&H's convention. Their table is printed to two decimals, scaled
    // to their exposure; compare after matching L00 red: within 0.012 (rounding plus
    // resampling of the probe).
    #[rustfmt::skip]
    let table: [[f32; 3]; 9] = [
        [0.79, 0.44, 0.54],
        [0.39, 0.35, 0.60], [-0.34, -0.18, -0.27], [-0.29, -0.06, 0.01],
        [-0.11, -0.05, -0.12], [-0.26, -0.22, -0.47], [-0.16, -0.09, -0.15], [0.56, 0.21, 0.14], [0.21, -0.05, -0.30],
    ];
    let path = shared_dir().join("envmaps/grace-cube.dds");
    let map = env::load(&path, EnvLayout::Auto).unwrap();
    let mut c: Vec<Vec3> = map.project(3).unwrap().into_coeffs();
    irv_sh::rotate::reflect(&mut c, irv_sh::rotate::Axis::Z);
    Convention::RamamoorthiHanrahan.from_irv(&mut c);
    let scale = table[0][0] / c[0].x;
    for (i, want) in table.iter().enumerate() {
        let got = c[i] * scale;
        for ch in 0..3 {
            assert!(
                (got[ch] - want[ch]).abs() <= 0.012,
                "coefficient {i} channel {ch}: irv {:.3}, R&H {:.2}",
                got[ch],
                want[ch]
            );
        }
    }
}

/// Writes six faces as a KTX2 cube map (RGBA32F, or RGBA16F with `half`, one level),
/// following the KTX 2.0 specification's layout: header, index, level index, then level 0
/// (faces in order).
fn write_ktx2(size: usize, faces: &[Vec<Vec3>; 6], half: bool) -> Vec<u8> {
    let mut out = Vec::new();
    out.extend_from_slice(&[
        0xAB, b'K', b'T', b'X', b' ', b'2', b'0', 0xBB, b'\r', b'\n', 0x1A, b'\n',
    ]);
    let data_offset = 112u64; // 80 (header + index) + 24 (one level entry), 16-aligned
    let texel_bytes = if half { 8 } else { 16 };
    let face_bytes = (size * size * texel_bytes) as u64;
    let (vk_format, type_size) = if half { (97u32, 2u32) } else { (109, 4) };
    for v in [
        vk_format,
        type_size,
        size as u32,
        size as u32,
        0,
        0,
        6,
        1,
        0,
    ] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    // dfd, kvd (empty), sgd (none)
    for v in [0u32, 0, 0, 0] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.extend_from_slice(&0u64.to_le_bytes());
    out.extend_from_slice(&0u64.to_le_bytes());
    for v in [data_offset, 6 * face_bytes, 6 * face_bytes] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.resize(data_offset as usize, 0);
    for f in faces {
        for t in f {
            for v in [t.x, t.y, t.z, 1.0] {
                if half {
                    out.extend_from_slice(&irv_sh::half::f32_to_f16_saturating(v).to_le_bytes());
                } else {
                    out.extend_from_slice(&v.to_le_bytes());
                }
            }
        }
    }
    out
}

#[test]
fn ktx2_and_dds_of_the_same_cube_project_identically() {
    let map = env::load(
        &shared_dir().join("envmaps/stpeters-cube.dds"),
        EnvLayout::Auto,
    )
    .unwrap();
    let EnvMap::Cube { size, faces } = &map else {
        panic!("a DDS cube map loads as a cube")
    };
    let dir = std::env::temp_dir().join(format!("irv-sh-ktx2-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("stpeters.ktx2");
    std::fs::write(&path, write_ktx2(*size, faces, false)).unwrap();
    let ktx = env::load(&path, EnvLayout::Auto).unwrap();
    assert_eq!(ktx, map, "the KTX2 copy must decode to the same texels");
    assert_eq!(ktx.project(4).unwrap(), map.project(4).unwrap());
    // The DDS holds half floats already, so a half-float KTX2 copy is exact too.
    std::fs::write(&path, write_ktx2(*size, faces, true)).unwrap();
    assert_eq!(env::load(&path, EnvLayout::Auto).unwrap(), map);
    std::fs::remove_dir_all(&dir).ok();
}
