//! What every backend computes the same way, whatever machine traces: the counter-based
//! random numbers (a probe's rotation, each path vertex's numbers), and the light
//! tables built once per scene (emissive triangles by power, the sky by luminance).
//! The CPU integrator ([`super::integrator`]) samples them; the Vulkan backend uploads
//! them and `shaders/bake_probe.wgsl` samples them the same way.

use core::f32::consts::PI;

use irv_sh::glam::{Mat3, Vec3};

use crate::scene::Scene;
use crate::scene::sky::{ANGLE_MARGIN, Sky, cell_clear_of_edges, fast_atan2};

/// See [`Tracer::light_tables`].
pub(crate) struct LightTables<'a> {
    pub(crate) emitter_triangle: &'a [u32],
    pub(crate) emitter_cdf: &'a [f32],
    pub(crate) emitter_pick: &'a [f32],
    pub(crate) entry_of: &'a [u32],
    pub(crate) sky: Option<(&'a [f32], &'a [f32])>,
}

/// Emissive triangles, chosen in proportion to their power.
#[derive(Clone, Debug, Default)]
pub(crate) struct Emitters {
    /// Scene triangle of each entry.
    pub(crate) triangle: Vec<u32>,
    /// Cumulative selection probability (last = 1).
    pub(crate) cdf: Vec<f32>,
    /// Selection probability of each entry.
    pub(crate) pick: Vec<f32>,
    /// For each scene triangle, its entry or `u32::MAX`.
    pub(crate) entry_of: Vec<u32>,
    guide: CdfGuide,
}

/// The sky as a table of equal-area cells (uniform in `cos θ` and `φ` about +Y) for
/// drawing directions by luminance, mixed with uniform sampling so every direction keeps
/// a positive density (a sun smaller than the table's probes still gets found).
#[derive(Clone, Debug)]
pub(crate) struct SkyTable {
    pub(crate) cdf: Vec<f32>,
    pub(crate) pdf_cell: Vec<f32>,
    guide: CdfGuide,
    /// The largest cell's density over the uniform one's: 1 for a constant sky, large
    /// where a sun or a bright window dominates.
    pub(crate) peak: f32,
}

pub(crate) const SKY_Z: usize = 32;
pub(crate) const SKY_PHI: usize = 64;
pub(crate) const SKY_UNIFORM: f32 = 0.1;

/// Where in a CDF the first entry above `u` lies, by bucket of `u` (the guide table of
/// Chen and Asau): a short search instead of one over the whole table, with the same
/// answer as `partition_point`.
#[derive(Clone, Debug, Default)]
struct CdfGuide {
    /// Per bucket `k` of [`CdfGuide::BUCKETS`], and one past the last: the first entry
    /// above `k / BUCKETS`. Empty where the CDF is not sorted (then every search is
    /// the whole table's, as before).
    start: Vec<u32>,
}

impl CdfGuide {
    /// A power of two, so that `u · BUCKETS` and the buckets' bounds are exact.
    const BUCKETS: usize = 1024;

    fn new(cdf: &[f32]) -> Self {
        if !cdf.is_sorted() {
            return Self::default();
        }
        let start = (0..=Self::BUCKETS)
            .map(|k| {
                let bound = k as f32 / Self::BUCKETS as f32;
                cdf.partition_point(|&c| c <= bound) as u32
            })
            .collect();
        Self { start }
    }

    /// `cdf.partition_point(|&c| c <= u)`: entries before bucket `k`'s start are at most
    /// `k / BUCKETS <= u`, and the next bucket's start is above `(k + 1) / BUCKETS > u`.
    fn find(&self, cdf: &[f32], u: f32) -> usize {
        if self.start.is_empty() || !(0.0..1.0).contains(&u) {
            return cdf.partition_point(|&c| c <= u);
        }
        let k = (u * Self::BUCKETS as f32) as usize;
        let (lo, hi) = (self.start[k] as usize, self.start[k + 1] as usize);
        lo + cdf[lo..hi].partition_point(|&c| c <= u)
    }
}

/// SplitMix64 finaliser: a counter-based hash (same input, same output, any thread).
pub fn hash64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A uniformly distributed rotation for `(seed, probe)` (Shoemake's method).
pub fn probe_rotation(seed: u64, probe: u64) -> Mat3 {
    let h = |k: u64| {
        (hash64(seed ^ hash64(probe.wrapping_mul(3).wrapping_add(k))) >> 11) as f64
            / (1u64 << 53) as f64
    };
    let (u1, u2, u3) = (h(0), h(1), h(2));
    let tau = core::f64::consts::TAU;
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let q = irv_sh::glam::Quat::from_xyzw(
        (a * (tau * u2).sin()) as f32,
        (a * (tau * u2).cos()) as f32,
        (b * (tau * u3).sin()) as f32,
        (b * (tau * u3).cos()) as f32,
    );
    Mat3::from_quat(q.normalize())
}

/// A 32-bit integer hash (Wellons' lowbias32). The path random numbers use only 32-bit
/// arithmetic so that the Vulkan kernel (WGSL has no 64-bit integers) draws the very same
/// sequence.
pub fn hash32(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^ (x >> 16)
}

/// The seed folded to the 32 bits the path random numbers start from.
pub fn seed32(seed: u64) -> u32 {
    hash32(seed as u32 ^ hash32((seed >> 32) as u32))
}

/// Rec. 709 luminance of linear RGB: what the light tables weigh by.
pub(crate) fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// Uniform numbers in [0, 1) for one path vertex, drawn by counter (a Weyl sequence
/// through [`hash32`]).
pub(crate) struct Rng {
    key: u32,
    next: u32,
}

impl Rng {
    pub(crate) fn new(seed32: u32, probe: u32, ray: u32, vertex: u32) -> Self {
        let key = hash32(hash32(hash32(seed32 ^ hash32(probe)) ^ ray) ^ vertex);
        Self { key, next: 0 }
    }

    pub(crate) fn uniform(&mut self) -> f32 {
        self.next = self.next.wrapping_add(1);
        let h = hash32(self.key.wrapping_add(self.next.wrapping_mul(0x9e37_79b9)));
        // 24 bits: exactly representable, strictly below 1.
        (h >> 8) as f32 * (1.0 / 16_777_216.0)
    }
}

impl Emitters {
    pub(crate) fn build(scene: &Scene) -> Self {
        let mut triangle = Vec::new();
        let mut power = Vec::new();
        let mut entry_of = vec![u32::MAX; scene.triangles.len()];
        // Mean emission of each material (its texture averaged once).
        let mean: Vec<f32> = scene
            .materials
            .iter()
            .map(|m| {
                let tex = m
                    .emissive_texture
                    .and_then(|t| scene.textures.get(t.texture as usize))
                    .map_or(Vec3::ONE, |t| {
                        let sum: Vec3 = t.texels.iter().map(|c| c.truncate()).sum();
                        sum / t.texels.len().max(1) as f32
                    });
                let sides = if m.double_sided { 2.0 } else { 1.0 };
                luminance(m.emissive * tex).max(0.0) * sides
            })
            .collect();
        for (i, t) in scene.triangles.iter().enumerate() {
            let e = mean.get(t.material as usize).copied().unwrap_or(0.0);
            let area = 0.5 * (t.p[1] - t.p[0]).cross(t.p[2] - t.p[0]).length();
            let p = e as f64 * area as f64 * core::f64::consts::PI;
            if p > 0.0 && p.is_finite() {
                entry_of[i] = triangle.len() as u32;
                triangle.push(i as u32);
                power.push(p);
            }
        }
        let sum: f64 = power.iter().sum();
        let mut acc = 0.0;
        let mut cdf = Vec::with_capacity(power.len());
        let mut pick = Vec::with_capacity(power.len());
        for p in &power {
            acc += p;
            cdf.push((acc / sum) as f32);
            pick.push((p / sum) as f32);
        }
        if let Some(last) = cdf.last_mut() {
            *last = 1.0;
        }
        Self {
            guide: CdfGuide::new(&cdf),
            triangle,
            cdf,
            pick,
            entry_of,
        }
    }

    /// The entry for uniform `u` and its probability.
    pub(crate) fn choose(&self, u: f32) -> Option<(usize, f32)> {
        if self.cdf.is_empty() {
            return None;
        }
        let i = self.guide.find(&self.cdf, u).min(self.cdf.len() - 1);
        Some((i, self.pick[i]))
    }
}

impl SkyTable {
    /// `None` for a black sky (nothing to sample).
    pub(crate) fn build(sky: &Sky) -> Option<Self> {
        let mut weight = Vec::with_capacity(SKY_Z * SKY_PHI);
        for j in 0..SKY_Z {
            for i in 0..SKY_PHI {
                // Mean luminance over a 4 × 4 grid of probes in the cell.
                let mut sum = 0.0f64;
                for a in 0..4 {
                    for b in 0..4 {
                        let z = (j as f32 + (a as f32 + 0.5) / 4.0) / SKY_Z as f32;
                        let phi = (i as f32 + (b as f32 + 0.5) / 4.0) / SKY_PHI as f32;
                        sum += luminance(sky.radiance(cell_direction(z, phi))).max(0.0) as f64;
                    }
                }
                weight.push(if sum.is_finite() { sum } else { 0.0 });
            }
        }
        let total: f64 = weight.iter().sum();
        if total.is_nan() || total <= 0.0 {
            return None;
        }
        let cells = weight.len() as f64;
        let mut acc = 0.0;
        let mut cdf = Vec::with_capacity(weight.len());
        let mut pdf_cell = Vec::with_capacity(weight.len());
        for w in &weight {
            // Mixed with uniform so that no direction has density zero.
            let p = (1.0 - SKY_UNIFORM as f64) * w / total + SKY_UNIFORM as f64 / cells;
            acc += p;
            cdf.push(acc as f32);
            pdf_cell.push(p as f32);
        }
        if let Some(last) = cdf.last_mut() {
            *last = 1.0;
        }
        let peak = pdf_cell.iter().fold(0.0f32, |m, &p| m.max(p)) * cells as f32;
        Some(Self {
            guide: CdfGuide::new(&cdf),
            cdf,
            pdf_cell,
            peak,
        })
    }

    /// A direction and its solid-angle density.
    pub(crate) fn sample(&self, u0: f32, u1: f32, u2: f32) -> (Vec3, f32) {
        let c = self.guide.find(&self.cdf, u0).min(self.cdf.len() - 1);
        let (j, i) = (c / SKY_PHI, c % SKY_PHI);
        let z = (j as f32 + u1) / SKY_Z as f32;
        let phi = (i as f32 + u2) / SKY_PHI as f32;
        let cell_solid_angle = 4.0 * PI / (SKY_Z * SKY_PHI) as f32;
        (cell_direction(z, phi), self.pdf_cell[c] / cell_solid_angle)
    }

    pub(crate) fn pdf(&self, d: Vec3) -> f32 {
        let z = (0.5 * (1.0 - d.y)).clamp(0.0, 1.0);
        let j = ((z * SKY_Z as f32) as usize).min(SKY_Z - 1);
        let i = phi_cell(d);
        let cell_solid_angle = 4.0 * PI / (SKY_Z * SKY_PHI) as f32;
        self.pdf_cell[j * SKY_PHI + i] / cell_solid_angle
    }
}

/// The column of [`SkyTable`]'s cells that holds `d`: the fast angle where it picks the
/// same cell as `atan2` (see `scene::sky`), `atan2` elsewhere.
fn phi_cell(d: Vec3) -> usize {
    let fast = {
        let phi = fast_atan2(d.z, d.x) / (2.0 * PI);
        let phi = if phi < 0.0 { phi + 1.0 } else { phi };
        cell_clear_of_edges(
            phi * SKY_PHI as f32,
            SKY_PHI,
            ANGLE_MARGIN * SKY_PHI as f32 / (2.0 * PI),
        )
    };
    fast.unwrap_or_else(|| phi_cell_exact(d))
}

fn phi_cell_exact(d: Vec3) -> usize {
    let mut phi = d.z.atan2(d.x) / (2.0 * PI);
    if phi < 0.0 {
        phi += 1.0;
    }
    ((phi * SKY_PHI as f32) as usize).min(SKY_PHI - 1)
}

/// The direction at fractional cell coordinates: `z` from +Y (0) to −Y (1) uniformly in
/// `cos θ`, `phi` around Y from +X towards +Z.
pub(crate) fn cell_direction(z: f32, phi: f32) -> Vec3 {
    let y = 1.0 - 2.0 * z;
    let r = (1.0 - y * y).max(0.0).sqrt();
    let a = 2.0 * PI * phi;
    Vec3::new(r * a.cos(), y, r * a.sin())
}

/// Interleaved groups a probe's estimate is split into to measure its own noise: ray
/// (and light sample) `i` belongs to group `i mod NOISE_GROUPS`, so on the device the
/// groups are the lanes of the projection's tree left after its first three steps.
pub(crate) const NOISE_GROUPS: usize = 8;
/// Coefficients the noise is measured on (bands 0–2: the irradiance beyond them is
/// under 0.2 % of the total weight).
pub(crate) const NOISE_COEFFS: usize = 9;

/// `Â_l²` per coefficient of bands 0–2: irradiance weights of the radiance coefficients
/// (Parseval, as the octree's error measure). `shaders/bake_project.wgsl` has the same.
pub(crate) const NOISE_WEIGHTS: [f64; NOISE_COEFFS] = {
    let a0 = core::f64::consts::PI * core::f64::consts::PI;
    let a1 = a0 * 4.0 / 9.0;
    let a2 = a0 / 16.0;
    [a0, a1, a1, a1, a2, a2, a2, a2, a2]
};

/// A probe's estimate split into [`NOISE_GROUPS`] interleaved groups, in luminance:
/// the spread of the groups' own estimates measures the Monte Carlo error of the whole.
/// Each group is a coarser direction set than the whole and misses part of its
/// stratification, so this is an upper estimate (`tests/probe.rs` holds it between 1×
/// and 3.2× the actual error on the Cornell box).
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct NoiseGroups {
    sums: [[f64; NOISE_COEFFS]; NOISE_GROUPS],
}

impl NoiseGroups {
    /// Adds term `index`, of luminance `value` (already weighted as in the estimate), in
    /// direction basis values `y`.
    pub(crate) fn add(&mut self, index: usize, y: &[f32], value: f64) {
        let group = &mut self.sums[index % NOISE_GROUPS];
        for (s, y) in group.iter_mut().zip(y) {
            *s += value * *y as f64;
        }
    }

    /// `Σ_k Â_k² Var(ĉ_k)`: the estimate's variance in the irradiance weights, from the
    /// groups' spread `Σ_g (K·s_g − S)²` over `K(K−1)`.
    pub(crate) fn variance(&self) -> f64 {
        let k = NOISE_GROUPS as f64;
        (0..NOISE_COEFFS)
            .map(|c| {
                let total: f64 = self.sums.iter().map(|g| g[c]).sum();
                let spread: f64 = self.sums.iter().map(|g| (k * g[c] - total).powi(2)).sum();
                NOISE_WEIGHTS[c] * spread
            })
            .sum::<f64>()
            / (k * (k - 1.0))
    }
}

/// The standard error of a probe's RMS irradiance over the sphere (lux, luminance) from
/// the variance of its independent parts ([`NoiseGroups::variance`]).
pub(crate) fn irradiance_noise(variance: f64) -> f32 {
    (variance.max(0.0) / (4.0 * core::f64::consts::PI)).sqrt() as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn guided_searches_find_what_partition_point_finds() {
        let mut state = 0x853c_49e6_748f_ea9bu64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for len in [1usize, 2, 7, 300, 2048, 5000] {
            // Weights with runs of zeros (repeated entries) and a few large ones.
            let weights: Vec<f64> = (0..len)
                .map(|_| match next() % 4 {
                    0 => 0.0,
                    1 => (next() % 1000) as f64 * 1e3,
                    _ => (next() % 1000) as f64,
                })
                .collect();
            let sum = weights.iter().sum::<f64>().max(1.0);
            let mut acc = 0.0;
            let mut cdf: Vec<f32> = weights
                .iter()
                .map(|w| {
                    acc += w;
                    (acc / sum) as f32
                })
                .collect();
            *cdf.last_mut().unwrap() = 1.0;
            let guide = CdfGuide::new(&cdf);
            assert!(cdf.is_sorted() && !guide.start.is_empty());
            let mut us: Vec<f32> = (0..20_000)
                .map(|_| (next() >> 40) as f32 / (1u64 << 24) as f32)
                .collect();
            // The entries themselves, beside them, and the buckets' bounds.
            for &c in &cdf {
                us.extend([c, c.next_down(), c.next_up()]);
            }
            us.extend((0..=CdfGuide::BUCKETS).map(|k| k as f32 / CdfGuide::BUCKETS as f32));
            us.extend([0.0, -0.0, 1.0, 1.5, -1.0, f32::NAN, f32::INFINITY]);
            for u in us {
                assert_eq!(
                    guide.find(&cdf, u),
                    cdf.partition_point(|&c| c <= u),
                    "{len} entries, u = {u}"
                );
            }
        }
    }

    #[test]
    fn sky_cells_found_by_the_fast_angle_are_the_exact_ones() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
        };
        let mut directions: Vec<Vec3> = (0..200_000)
            .map(|_| Vec3::new(next(), next(), next()).normalize_or(Vec3::Y))
            .collect();
        // On and beside every cell edge, where the fast path must step aside.
        for i in 0..=SKY_PHI {
            for off in [-1e-6f32, 0.0, 1e-6] {
                let a = 2.0 * PI * (i as f32 / SKY_PHI as f32 + off);
                directions.push(Vec3::new(a.cos(), 0.3, a.sin()).normalize());
            }
        }
        directions.extend([Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z]);
        directions.push(Vec3::new(-1.0, 0.0, -0.0));
        directions.push(Vec3::new(f32::NAN, 0.0, 1.0));
        for d in directions {
            assert_eq!(phi_cell(d), phi_cell_exact(d), "{d:?}");
        }
    }
}
