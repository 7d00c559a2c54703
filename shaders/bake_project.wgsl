// Projection of the probe kernel's per-ray radiance to SH, one workgroup per probe, with
// a fixed-order reduction (no float atomics): each of the 64 invocations sums its rays
// (i = lane, lane + 64, ...) in order, then a tree over the 64 partial sums in a fixed
// pattern. So a probe's result depends only on its rays, never on scheduling. The basis
// is irv-sh's closed form for l <= 4 (orthonormal, no Condon-Shortley phase, index
// l(l+1)+m). The firefly clamp and the statistics the bake reports (back faces, the
// nearest back face, rays traced, clamped and total energy) are reduced the same way;
// the host adds the punctual lights the probe sees and the 4π/N weight's rounding is the
// same on every device. The probe's noise comes from the tree too: after its first three
// steps lanes 0–7 hold the sums of rays i ≡ lane (mod 8), the interleaved groups of
// `NoiseGroups` (crates/bake/src/trace/estimator.rs), whose spread is reported.

struct Params {
    probe_count: u32,
    rays: u32,
    coeffs: u32,
    // Largest per-channel radiance of one ray; 0: no clamp.
    clamp: f32,
    first_probe: u32,
    p0: u32,
    p1: u32,
    p2: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> primary: array<PrimaryRay>;
@group(0) @binding(2) var<storage, read> result: array<RayResult>;
// Per probe, 27 vec4: 25 coefficients (rgb), then (back faces, nearest back t or -1,
// its ray, rays traced) and (clamped energy, total energy, groups' spread, 0), energies as
// Σ luminance, the spread Σ_k Â_k² Σ_g (8·s_gk − S_k)² of luminance over bands 0–2.
@group(0) @binding(3) var<storage, read_write> projected: array<vec4<f32>>;

const PER_PROBE: u32 = 27u;
const NO_BACK: f32 = 0x1.fffffep+127f;

var<workgroup> partial: array<vec4<f32>, 64>;
// Luminance of the eight groups' sums of one coefficient.
var<workgroup> groups: array<f32, 8>;

const NOISE_GROUPS: u32 = 8u;
const NOISE_COEFFS: u32 = 9u;

// `NOISE_WEIGHTS`: Â_l² of coefficient k (bands 0–2).
fn noise_weight(k: u32) -> f32 {
    let pi2 = 9.869604401089358;
    if k == 0u {
        return pi2;
    }
    if k < 4u {
        return pi2 * 4.0 / 9.0;
    }
    return pi2 / 16.0;
}

fn basis(d: vec3<f32>, k: u32) -> f32 {
    let x = d.x;
    let y = d.y;
    let z = d.z;
    let x2 = x * x;
    let y2 = y * y;
    let z2 = z * z;
    switch k {
        case 0u: { return 0.28209479177387814; }
        case 1u: { return 0.4886025119029199 * y; }
        case 2u: { return 0.4886025119029199 * z; }
        case 3u: { return 0.4886025119029199 * x; }
        case 4u: { return 1.0925484305920792 * x * y; }
        case 5u: { return 1.0925484305920792 * y * z; }
        case 6u: { return 0.31539156525252005 * (3.0 * z2 - 1.0); }
        case 7u: { return 1.0925484305920792 * x * z; }
        case 8u: { return 0.5462742152960396 * (x2 - y2); }
        case 9u: { return 0.5900435899266435 * y * (3.0 * x2 - y2); }
        case 10u: { return 2.890611442640554 * x * y * z; }
        case 11u: { return 0.4570457994644658 * y * (5.0 * z2 - 1.0); }
        case 12u: { return 0.3731763325901154 * z * (5.0 * z2 - 3.0); }
        case 13u: { return 0.4570457994644658 * x * (5.0 * z2 - 1.0); }
        case 14u: { return 1.445305721320277 * z * (x2 - y2); }
        case 15u: { return 0.5900435899266435 * x * (x2 - 3.0 * y2); }
        case 16u: { return 2.5033429417967046 * x * y * (x2 - y2); }
        case 17u: { return 1.7701307697799304 * y * z * (3.0 * x2 - y2); }
        case 18u: { return 0.9461746957575601 * x * y * (7.0 * z2 - 1.0); }
        case 19u: { return 0.6690465435572892 * y * z * (7.0 * z2 - 3.0); }
        case 20u: { return 0.10578554691520431 * (35.0 * z2 * z2 - 30.0 * z2 + 3.0); }
        case 21u: { return 0.6690465435572892 * x * z * (7.0 * z2 - 3.0); }
        case 22u: { return 0.47308734787878004 * (x2 - y2) * (7.0 * z2 - 1.0); }
        case 23u: { return 1.7701307697799304 * x * z * (x2 - 3.0 * y2); }
        case 24u: { return 0.6258357354491761 * (x2 * (x2 - 3.0 * y2) - y2 * (3.0 * x2 - y2)); }
        default: { return 0.0; }
    }
}

fn luminance(c: vec3<f32>) -> f32 {
    return 0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z;
}

fn all_finite(v: vec3<f32>) -> bool {
    return all(abs(v) <= vec3<f32>(NO_BACK));
}

// Sums `partial` over the 64 lanes in a fixed tree; lane 0 ends with the total, and
// `groups` holds the luminance of the eight groups' sums (rgb in `partial.xyz`) met on
// the way. Called in uniform control flow by the whole workgroup.
fn reduce_sum(lane: u32) {
    workgroupBarrier();
    for (var s = 32u; s > 0u; s = s / 2u) {
        if lane < s {
            partial[lane] += partial[lane + s];
        }
        workgroupBarrier();
        if s == NOISE_GROUPS && lane < NOISE_GROUPS {
            groups[lane] = luminance(partial[lane].xyz);
        }
    }
}

@compute @workgroup_size(64)
fn main(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) lane: u32) {
    let probe = params.first_probe + wg.x;
    // Uniform across the workgroup: every lane returns or none does.
    if probe >= params.probe_count {
        return;
    }
    let base = probe * params.rays;
    var acc: array<vec3<f32>, 25>;
    var back = 0.0;
    var nearest = NO_BACK;
    var nearest_ray = 0.0;
    var traced = 0.0;
    var clamped = 0.0;
    var total = 0.0;
    for (var i = lane; i < params.rays; i += 64u) {
        let r = result[base + i];
        traced += f32(r.traced);
        if r.back_t >= 0.0 {
            back += 1.0;
            if r.back_t < nearest {
                nearest = r.back_t;
                nearest_ray = f32(i);
            }
        }
        var radiance = r.radiance;
        if all(radiance == vec3<f32>(0.0)) || !all_finite(radiance) {
            continue;
        }
        let lum = luminance(radiance);
        total += lum;
        if params.clamp > 0.0 {
            let peak = max(max(radiance.x, radiance.y), radiance.z);
            if peak > params.clamp {
                radiance *= params.clamp / peak;
                clamped += lum - luminance(radiance);
            }
        }
        let d = primary[base + i].dir;
        for (var k = 0u; k < params.coeffs; k++) {
            acc[k] += radiance * basis(d, k);
        }
    }
    let out = probe * PER_PROBE;
    var spread = 0.0;
    for (var k = 0u; k < params.coeffs; k++) {
        partial[lane] = vec4<f32>(acc[k], 0.0);
        reduce_sum(lane);
        if lane == 0u {
            projected[out + k] = partial[0];
            if k < NOISE_COEFFS {
                let whole = luminance(partial[0].xyz);
                var sum = 0.0;
                for (var g = 0u; g < NOISE_GROUPS; g++) {
                    let d = f32(NOISE_GROUPS) * groups[g] - whole;
                    sum += d * d;
                }
                spread += noise_weight(k) * sum;
            }
        }
        workgroupBarrier();
    }
    partial[lane] = vec4<f32>(back, traced, clamped, total);
    reduce_sum(lane);
    let sums = partial[0];
    workgroupBarrier();
    // The nearest back face: minimum distance, ties to the lower ray, in a fixed tree.
    partial[lane] = vec4<f32>(nearest, nearest_ray, 0.0, 0.0);
    workgroupBarrier();
    for (var s = 32u; s > 0u; s = s / 2u) {
        if lane < s {
            let a = partial[lane];
            let b = partial[lane + s];
            if b.x < a.x || (b.x == a.x && b.y < a.y) {
                partial[lane] = b;
            }
        }
        workgroupBarrier();
    }
    if lane == 0u {
        var t = partial[0].x;
        if t == NO_BACK {
            t = -1.0;
        }
        projected[out + 25u] = vec4<f32>(sums.x, t, partial[0].y, sums.y);
        projected[out + 26u] = vec4<f32>(sums.z, sums.w, spread, 0.0);
    }
}
