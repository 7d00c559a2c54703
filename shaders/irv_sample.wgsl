// irv_sample.wgsl: evaluate a baked irv irradiance volume on the GPU.
//
// The same queries as the `irv-runtime` crate (it is the reference; the agreement test in
// crates/render/tests/wgsl_agreement.rs runs both on random points): octree descent, the
// face/edge links that keep interpolation continuous across levels, invalid samples never
// contributing, corners a surface hides never contributing (the visibility lattices),
// and every mode:
//
//   IRV_MODE_NEAREST 0, IRV_MODE_TRILINEAR 1, IRV_MODE_INVERSE_DISTANCE 2,
//   IRV_MODE_TAYLOR 3, IRV_MODE_TRICUBIC 4.
//
// Entry points for the includer: `irv_sample_l2(p, mode)` (radiance SH, irv convention,
// bands beyond the file's zero) and `irv_irradiance(p, n, mode)`, and
// `irv_object_irradiance` for the per-vertex ObjectConstants path.
//
// Bindings, all in group 0 (edit `@group(0)` when your pipeline wants another): the
// buffers `irv_render::GpuVolume` uploads.
//   0 uniform IrvHeader
//   1 the file's octree section as u32 words: nodes (12 words each), then links (4 each)
//   2 coefficients as f32, sample-major, `3 B²` per sample (decoded from any encoding)
//   3 sample positions, 3 f32 each
//   4 validity flags, 4 bytes per u32 (little-endian)
//   5 per sample: index of its gradients in binding 6, or 0xffffffff
//   6 gradients, `9 B²` f32 per sample with gradients, one block per axis
// The octree buffer (binding 1) ends with the file's visibility section as u32 words
// (header, entries, pool; zero-padded) at word `IrvHeader.visibility_at` (0: none), so
// the module needs no eighth storage buffer (WebGPU's default limit per stage is 8).
//
// Loops are bounded by the validated file (depth <= 20, at most IRV_MAX_LINKS links per
// query, as on the CPU).

struct IrvHeader {
    bounds_min: vec3<f32>,
    bands: u32,
    bounds_max: vec3<f32>,
    node_count: u32,
    inv_root_cell: vec3<f32>,
    visibility_at: u32,
    root_cell: vec3<f32>,
    _pad1: u32,
    dims: vec3<u32>,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> irv_header: IrvHeader;
@group(0) @binding(1) var<storage, read> irv_octree: array<u32>;
@group(0) @binding(2) var<storage, read> irv_coefficients: array<f32>;
@group(0) @binding(3) var<storage, read> irv_positions: array<f32>;
@group(0) @binding(4) var<storage, read> irv_validity: array<u32>;
@group(0) @binding(5) var<storage, read> irv_gradient_index: array<u32>;
@group(0) @binding(6) var<storage, read> irv_gradients: array<f32>;

const IRV_MODE_NEAREST: u32 = 0u;
const IRV_MODE_TRILINEAR: u32 = 1u;
const IRV_MODE_INVERSE_DISTANCE: u32 = 2u;
const IRV_MODE_TAYLOR: u32 = 3u;
const IRV_MODE_TRICUBIC: u32 = 4u;

const IRV_NO_CHILD: u32 = 0xffffffffu;
const IRV_NO_GRADIENT: u32 = 0xffffffffu;
const IRV_LATTICE_BITS: u32 = 20u;
const IRV_LINK_ONE: f32 = 1048576.0;
const IRV_MAX_LINKS: u32 = 32u;
const IRV_MAX_STENCIL: u32 = 40u;

struct IrvLeaf {
    node: u32,
    local: vec3<f32>,
    size: vec3<f32>,
}

// The stencil of the current query: samples, value weights, gradient weights.
var<private> irv_s: array<u32, 40>;
var<private> irv_w: array<f32, 40>;
var<private> irv_gw: array<vec3<f32>, 40>;
var<private> irv_len: u32;
var<private> irv_link_at: array<vec3<f32>, 32>;
var<private> irv_link_inv_width: array<f32, 32>;

fn irv_locate(p_in: vec3<f32>) -> IrvLeaf {
    let p = clamp(p_in, irv_header.bounds_min, irv_header.bounds_max);
    let g = (p - irv_header.bounds_min) * irv_header.inv_root_cell;
    let dims = irv_header.dims;
    let r = min(vec3<u32>(max(g, vec3<f32>(0.0))), dims - vec3<u32>(1u));
    let q = min(vec3<u32>((g - vec3<f32>(r)) * IRV_LINK_ONE), vec3<u32>(1048575u));
    var node = r.x + dims.x * (r.y + dims.y * r.z);
    var level = 0u;
    loop {
        let first = irv_octree[node * 12u];
        if first == IRV_NO_CHILD || level >= IRV_LATTICE_BITS {
            break;
        }
        let shift = IRV_LATTICE_BITS - 1u - level;
        let o = ((q.x >> shift) & 1u) | (((q.y >> shift) & 1u) << 1u) | (((q.z >> shift) & 1u) << 2u);
        node = first + o;
        level += 1u;
    }
    let scale = f32(1u << level);
    let cell = vec3<f32>(r) * scale + vec3<f32>(q >> vec3<u32>(IRV_LATTICE_BITS - level));
    var leaf: IrvLeaf;
    leaf.node = node;
    leaf.size = irv_header.root_cell / scale;
    leaf.local = clamp(g * scale - cell, vec3<f32>(0.0), vec3<f32>(1.0));
    return leaf;
}

fn irv_trilinear(t: vec3<f32>, k: u32) -> f32 {
    let b = vec3<f32>(vec3<u32>(k & 1u, (k >> 1u) & 1u, (k >> 2u) & 1u));
    let w = mix(vec3<f32>(1.0) - t, t, b);
    return w.x * w.y * w.z;
}

fn irv_tent(t: vec3<f32>, at: vec3<f32>, inv_width: f32) -> f32 {
    let d = max(vec3<f32>(1.0) - abs(t - at) * inv_width, vec3<f32>(0.0));
    return d.x * d.y * d.z;
}

fn irv_valid(s: u32) -> bool {
    return ((irv_validity[s >> 2u] >> ((s & 3u) * 8u)) & 1u) != 0u;
}

// Valid, and not dilated unless `allow_dilated` (validity bits 0 and 2).
fn irv_usable(s: u32, allow_dilated: bool) -> bool {
    let flags = (irv_validity[s >> 2u] >> ((s & 3u) * 8u)) & 0xffu;
    // Dilated (4) and unreachable (16) samples only where nothing else has weight.
    return (flags & 1u) != 0u && (allow_dilated || (flags & 20u) == 0u);
}

fn irv_position(s: u32) -> vec3<f32> {
    return vec3<f32>(irv_positions[3u * s], irv_positions[3u * s + 1u], irv_positions[3u * s + 2u]);
}

fn irv_link_depth(c: vec3<u32>) -> u32 {
    let tz = min(countTrailingZeros(c), vec3<u32>(IRV_LATTICE_BITS));
    return IRV_LATTICE_BITS - min(min(tz.x, tz.y), tz.z);
}

// Corrections by the samples finer neighbours put on the leaf's faces and edges: each
// sample's tent at its own grid level, scaled by its surplus (see irv-runtime's stencil).
fn irv_add_links(node: u32, t: vec3<f32>, v: array<f32, 8>) {
    let base = node * 12u;
    let first = irv_octree[base + 9u];
    let count = irv_octree[base + 10u] & 0xffffu;
    let links = irv_header.node_count * 12u;
    var n = 0u;
    for (var l = 0u; l < count; l += 1u) {
        let o = links + 4u * (first + l);
        let s = irv_octree[o];
        let c = vec3<u32>(irv_octree[o + 1u], irv_octree[o + 2u], irv_octree[o + 3u]);
        let width = 1.0 / f32(1u << irv_link_depth(c));
        let u = vec3<f32>(c) / IRV_LINK_ONE;
        let d = abs(t - u);
        if max(max(d.x, d.y), d.z) >= 2.0 * width || !irv_valid(s) {
            continue;
        }
        if n == IRV_MAX_LINKS {
            break;
        }
        irv_link_at[n] = u;
        irv_link_inv_width[n] = 1.0 / width;
        irv_s[irv_len] = s;
        // A link is as visible as the corners around it (irv-runtime's stencil).
        var visible = 0.0;
        for (var k = 0u; k < 8u; k += 1u) {
            visible += irv_trilinear(u, k) * v[k];
        }
        irv_w[irv_len] = visible * irv_tent(t, u, 1.0 / width);
        irv_gw[irv_len] = vec3<f32>(0.0);
        irv_len += 1u;
        n += 1u;
    }
    for (var jj = 0u; jj < n; jj += 1u) {
        let j = n - 1u - jj;
        let beta = irv_w[8u + j];
        if beta == 0.0 {
            continue;
        }
        for (var k = 0u; k < j; k += 1u) {
            if irv_link_inv_width[k] < irv_link_inv_width[j] {
                irv_w[8u + k] -= beta * irv_tent(irv_link_at[j], irv_link_at[k], irv_link_inv_width[k]);
            }
        }
        for (var c = 0u; c < 8u; c += 1u) {
            irv_w[c] -= beta * irv_trilinear(irv_link_at[j], c);
        }
    }
}

// 1D cubic Hermite basis at t: (value at 0, value at 1, slope at 0, slope at 1).
fn irv_hermite_basis(t: f32) -> vec4<f32> {
    let t2 = t * t;
    let t3 = t2 * t;
    return vec4<f32>(2.0 * t3 - 3.0 * t2 + 1.0, 3.0 * t2 - 2.0 * t3, t3 - 2.0 * t2 + t, t3 - t2);
}

// Tricubic: B(t) · (Hermite − trilinear-Taylor) on the corners, B the trilinear blend of
// "not a level junction"; Hermite − trilinear is the slope basis times (slope − secant).
fn irv_add_hermite(node: u32, t: vec3<f32>, size: vec3<f32>, p: vec3<f32>, fade: f32) {
    let junctions = irv_octree[node * 12u + 11u] & 0xffu;
    var blend = 0.0;
    for (var k = 0u; k < 8u; k += 1u) {
        if ((junctions >> k) & 1u) == 0u {
            blend += irv_trilinear(t, k);
        }
    }
    if blend <= 0.0 {
        return;
    }
    blend *= fade;
    let bx = irv_hermite_basis(t.x);
    let by = irv_hermite_basis(t.y);
    let bz = irv_hermite_basis(t.z);
    for (var c = 0u; c < 8u; c += 1u) {
        let s = irv_s[c];
        if irv_gradient_index[s] == IRV_NO_GRADIENT {
            continue;
        }
        let ex = c & 1u;
        let ey = (c >> 1u) & 1u;
        let ez = (c >> 2u) & 1u;
        let v = vec3<f32>(bx[ex], by[ey], bz[ez]);
        let d = vec3<f32>(bx[2u + ex], by[2u + ey], bz[2u + ez]);
        let g = vec3<f32>(d.x * v.y * v.z, v.x * d.y * v.z, v.x * v.y * d.z);
        irv_gw[c] += blend * (g * size - irv_trilinear(t, c) * (p - irv_position(s)));
        for (var a = 0u; a < 3u; a += 1u) {
            let lo = c & ~(1u << a);
            let hi = c | (1u << a);
            irv_w[hi] -= blend * g[a];
            irv_w[lo] += blend * g[a];
        }
    }
}

// Word `k` of the visibility section.
fn irv_visibility_word(k: u32) -> u32 {
    return irv_octree[irv_header.visibility_at + k];
}

// Byte `addr` of the visibility section.
fn irv_visibility_byte(addr: u32) -> u32 {
    return (irv_visibility_word(addr >> 2u) >> ((addr & 3u) * 8u)) & 0xffu;
}

// Entry `entry`'s byte at lattice point `point`: its palette entry, by the packed index.
fn irv_lattice_byte(entry: u32, point: u32) -> u32 {
    let pool = 16u + 8u * irv_visibility_word(1);
    let offset = irv_visibility_word(4u + 2u * entry);
    let e = irv_visibility_word(5u + 2u * entry);
    let palette = e & 0xffffu;
    let bits = (e >> 16u) & 0xffu;
    var index = 0u;
    if bits > 0u {
        let bit = point * bits;
        let word = irv_visibility_byte(pool + offset + palette + bit / 8u);
        index = (word >> (bit % 8u)) & ((1u << bits) - 1u);
    }
    return irv_visibility_byte(pool + offset + index);
}

// Fills the stencil of p (what irv-runtime's Volume::stencil returns).
fn irv_build(p_in: vec3<f32>, mode: u32) {
    let leaf = irv_locate(p_in);
    let p = clamp(p_in, irv_header.bounds_min, irv_header.bounds_max);
    let base = leaf.node * 12u;
    let t = leaf.local;
    for (var k = 0u; k < 8u; k += 1u) {
        irv_s[k] = irv_octree[base + 1u + k];
        irv_w[k] = irv_trilinear(t, k);
        irv_gw[k] = vec3<f32>(0.0);
    }
    irv_len = 8u;
    // Which corners p sees (the lattice's bits around p, blended), where the leaf has a
    // lattice; a link counts as visible as the corners around it.
    var v = array<f32, 8>(1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0);
    let entry = irv_octree[base + 11u] >> 8u;
    if entry != 0u && irv_header.visibility_at != 0u {
        let side = max(irv_visibility_word(0), 1u);
        let n = side + 1u;
        let g = clamp(t, vec3<f32>(0.0), vec3<f32>(1.0)) * f32(side);
        let cell = min(floor(g), vec3<f32>(f32(side - 1u)));
        let f = g - cell;
        let c0 = vec3<u32>(cell);
        var bytes = array<u32, 8>(0u, 0u, 0u, 0u, 0u, 0u, 0u, 0u);
        var every = 0xffu;
        var some = 0u;
        for (var o = 0u; o < 8u; o += 1u) {
            let at = (c0.z + ((o >> 2u) & 1u)) * n * n + (c0.y + ((o >> 1u) & 1u)) * n
                + c0.x + (o & 1u);
            bytes[o] = irv_lattice_byte(entry - 1u, at);
            every &= bytes[o];
            some |= bytes[o];
        }
        // Where the points agree, their bits exactly.
        for (var c = 0u; c < 8u; c += 1u) {
            v[c] = 0.0;
        }
        for (var o = 0u; o < 8u; o += 1u) {
            let w = select(irv_trilinear(f, o), select(0.0, 1.0, o == 0u), every == some);
            for (var c = 0u; c < 8u; c += 1u) {
                if ((bytes[o] >> c) & 1u) == 1u {
                    v[c] += w;
                }
            }
        }
    }
    var least = 1.0;
    for (var c = 0u; c < 8u; c += 1u) {
        least = min(least, v[c]);
    }
    if (irv_octree[base + 10u] & 0xffffu) > 0u {
        irv_add_links(leaf.node, t, v);
    }
    // A corner a surface hides loses its weight in proportion to the lattice points
    // around p that do not see it; where p sees no weighted corner the weights stay.
    var least_visible = 1.0;
    var scaled = false;
    if least < 1.0 {
        var seen = 0.0;
        for (var c = 0u; c < 8u; c += 1u) {
            seen += irv_w[c] * v[c];
        }
        if seen > 1e-6 {
            for (var c = 0u; c < 8u; c += 1u) {
                irv_w[c] *= v[c];
            }
            least_visible = least;
            scaled = true;
        }
    }
    // Invalid samples never contribute; dilated ones only where no traced sample has
    // weight (as irv-runtime's stencil: a room must not blend in the far side of a wall).
    var traced = 0.0;
    for (var j = 0u; j < irv_len; j += 1u) {
        if irv_usable(irv_s[j], false) {
            traced += irv_w[j];
        }
    }
    let allow_dilated = traced <= 1e-6;
    var total = 0.0;
    var all_valid = true;
    for (var j = 0u; j < irv_len; j += 1u) {
        if !irv_usable(irv_s[j], allow_dilated) {
            irv_w[j] = 0.0;
            all_valid = false;
        }
        total += irv_w[j];
    }
    if !all_valid || scaled {
        if total > 1e-6 {
            for (var j = 0u; j < irv_len; j += 1u) {
                irv_w[j] /= total;
            }
        } else {
            for (var j = 0u; j < irv_len; j += 1u) {
                irv_w[j] = 0.0;
            }
            return;
        }
    }
    if mode == IRV_MODE_TAYLOR || mode == IRV_MODE_TRICUBIC {
        for (var j = 0u; j < irv_len; j += 1u) {
            if irv_w[j] != 0.0 {
                irv_gw[j] = irv_w[j] * (p - irv_position(irv_s[j]));
            }
        }
        // Faded out as corners go out of sight, so it stays continuous.
        if mode == IRV_MODE_TRICUBIC && all_valid && least_visible > 0.0 {
            irv_add_hermite(leaf.node, t, leaf.size, p, least_visible);
        }
    } else if mode == IRV_MODE_INVERSE_DISTANCE {
        let eps = 1e-12 * dot(leaf.size, leaf.size);
        var sum = 0.0;
        var exact = IRV_MAX_STENCIL;
        for (var j = 0u; j < irv_len; j += 1u) {
            let w = max(irv_w[j], 0.0);
            if w == 0.0 {
                irv_w[j] = 0.0;
                continue;
            }
            let d = irv_position(irv_s[j]) - p;
            let d2 = dot(d, d);
            if d2 <= eps {
                exact = j;
                break;
            }
            irv_w[j] = w / d2;
            sum += irv_w[j];
        }
        for (var j = 0u; j < irv_len; j += 1u) {
            if exact != IRV_MAX_STENCIL {
                irv_w[j] = select(0.0, 1.0, j == exact);
            } else if sum > 0.0 {
                irv_w[j] /= sum;
            }
        }
    } else if mode == IRV_MODE_NEAREST {
        var best = IRV_MAX_STENCIL;
        var best_d2 = 3.4e38;
        for (var j = 0u; j < irv_len; j += 1u) {
            if irv_w[j] > 0.0 {
                let d = irv_position(irv_s[j]) - p;
                let d2 = dot(d, d);
                if d2 < best_d2 {
                    best_d2 = d2;
                    best = j;
                }
            }
        }
        for (var j = 0u; j < irv_len; j += 1u) {
            irv_w[j] = select(0.0, 1.0, j == best);
        }
    }
}

// Radiance SH (irv convention) at p, L2; bands beyond the file's are zero.
fn irv_sample_l2(p: vec3<f32>, mode: u32) -> array<vec3<f32>, 9> {
    irv_build(p, mode);
    let nb = irv_header.bands * irv_header.bands;
    let count = min(nb, 9u);
    var out: array<vec3<f32>, 9>;
    for (var i = 0u; i < 9u; i += 1u) {
        out[i] = vec3<f32>(0.0);
    }
    let uses_gradients = mode == IRV_MODE_TAYLOR || mode == IRV_MODE_TRICUBIC;
    for (var j = 0u; j < irv_len; j += 1u) {
        let s = irv_s[j];
        let w = irv_w[j];
        let cbase = s * 3u * nb;
        for (var i = 0u; i < count; i += 1u) {
            let o = cbase + 3u * i;
            out[i] += w * vec3<f32>(irv_coefficients[o], irv_coefficients[o + 1u], irv_coefficients[o + 2u]);
        }
        let gi = irv_gradient_index[s];
        if uses_gradients && gi != IRV_NO_GRADIENT {
            let d = irv_gw[j];
            let g = gi * 9u * nb;
            for (var i = 0u; i < count; i += 1u) {
                for (var c = 0u; c < 3u; c += 1u) {
                    let k = 3u * i + c;
                    out[i][c] += d.x * irv_gradients[g + k] + d.y * irv_gradients[g + 3u * nb + k]
                        + d.z * irv_gradients[g + 6u * nb + k];
                }
            }
        }
    }
    return out;
}

// Irradiance E(n) from L2 radiance SH in irv's convention (clamped-cosine convolution
// folded into the basis constants, as irv_sh::IrradianceConstants).
fn irv_sh_irradiance(sh: array<vec3<f32>, 9>, n: vec3<f32>) -> vec3<f32> {
    let pi = 3.14159265358979;
    let a0 = pi;
    let a1 = 2.0 * pi / 3.0;
    let a2 = pi / 4.0;
    let c0 = 0.2820948;
    let c1 = 0.4886025;
    let c2 = 1.0925484;
    let c3 = 0.31539157;
    let c4 = 0.5462742;
    return a0 * c0 * sh[0]
        + a1 * c1 * (sh[3] * n.x + sh[1] * n.y + sh[2] * n.z)
        + a2 * (c2 * (sh[4] * n.x * n.y + sh[5] * n.y * n.z + sh[7] * n.z * n.x)
            + c3 * sh[6] * (3.0 * n.z * n.z - 1.0)
            + c4 * sh[8] * (n.x * n.x - n.y * n.y));
}

fn irv_irradiance(p: vec3<f32>, n: vec3<f32>, mode: u32) -> vec3<f32> {
    return irv_sh_irradiance(irv_sample_l2(p, mode), n);
}

// Per-vertex lighting of a moving object from irv_runtime::ObjectConstants (29 vec4:
// centroid, the seven irradiance constants, their x, y, z derivatives), as the talk's
// demo did: the constants extrapolated to the vertex, then the DirectX SDK evaluation.
fn irv_object_irradiance(k: array<vec4<f32>, 29>, v: vec3<f32>, n: vec3<f32>) -> vec3<f32> {
    let d = v - k[0].xyz;
    var c: array<vec4<f32>, 7>;
    for (var i = 0u; i < 7u; i += 1u) {
        c[i] = k[1u + i] + d.x * k[8u + i] + d.y * k[15u + i] + d.z * k[22u + i];
    }
    let n1 = vec4<f32>(n, 1.0);
    let x1 = vec3<f32>(dot(c[0], n1), dot(c[1], n1), dot(c[2], n1));
    let vb = n.xyzz * n.yzzx;
    let x2 = vec3<f32>(dot(c[3], vb), dot(c[4], vb), dot(c[5], vb));
    let x3 = c[6].xyz * (n.x * n.x - n.y * n.y);
    return x1 + x2 + x3;
}
