// The probe integrator in compute (build.rs prepends bake_bvh.wgsl): one invocation
// traces one primary ray of one probe, a port of `Tracer::radiance` in
// crates/bake/src/trace/integrator.rs — the same estimator (next-event estimation to
// punctual lights, one emissive triangle chosen by power and one sky direction from the
// luminance table; power-heuristic MIS against cosine sampling; Russian roulette) and the
// same counter-based 32-bit random numbers; or, with a radiance cache, `cached_radiance`:
// the cache's irradiance read where the ray first hits (`RadianceCache::irradiance`). Per-ray radiance goes to bake_project.wgsl, which
// projects and reduces it per probe in a fixed order (no float atomics).
//
// Loops are bounded: traversal by its stack, alpha-masked pass-throughs by 16, bounces
// by the uniform `bounces`, binary searches by 32 steps.

struct Params {
    ray_count: u32,
    first_ray: u32,
    bounces: u32,
    rr_from: u32,
    seed32: u32,
    light_count: u32,
    emitter_count: u32,
    // 0 constant, 1 equirect, 2 cube, 3 angular.
    sky_kind: u32,
    sky_width: u32,
    sky_height: u32,
    sky_offset: u32,
    // 1 when the sky has a sampling table (non-black).
    sky_table: u32,
    sky_color: vec3<f32>,
    // Light samples each probe draws itself (0: none) and its rays: a probe ray that
    // finds light those samples also draw is weighted against them (power heuristic).
    probe_lights: u32,
    probe_rays: u32,
    // 1 when the probe's samples include sky directions (a peaked sky).
    sky_at_probe: u32,
    // 1 when probe rays read the radiance cache where they hit.
    cache: u32,
    pad: u32,
}

struct Material {
    base: vec4<f32>,
    emissive: vec3<f32>,
    // Bit 0: double-sided. Bit 1: alpha mask.
    flags: u32,
    cutoff: f32,
    base_tex: i32,
    emissive_tex: i32,
    pad: u32,
}

struct TexInfo {
    offset: u32,
    width: u32,
    height: u32,
    // Wrap s in bits 0..8, t in 8..16: 0 repeat, 1 clamp, 2 mirror.
    wrap: u32,
}

struct Light {
    // 0 point, 1 spot, 2 directional.
    kind: u32,
    // 0: no range.
    range: f32,
    cos_inner: f32,
    cos_outer: f32,
    position: vec3<f32>,
    p0: f32,
    direction: vec3<f32>,
    p1: f32,
    intensity: vec3<f32>,
    p2: f32,
}

struct Emitter {
    triangle: u32,
    cdf: f32,
    pick: f32,
    pad: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
// Per scene triangle: (u0, v0, u1, v1), (u2, v2, 0, 0).
@group(0) @binding(3) var<storage, read> tri_uv: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> materials: array<Material>;
// Every texture's texels, then the sky map's.
@group(0) @binding(5) var<storage, read> texels: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read> textures: array<TexInfo>;
@group(0) @binding(7) var<storage, read> lights: array<Light>;
@group(0) @binding(8) var<storage, read> emitters: array<Emitter>;
@group(0) @binding(9) var<storage, read> entry_of: array<u32>;
// (cdf, pdf of the cell) per sky cell, 32 rows of 64.
@group(0) @binding(10) var<storage, read> sky_cells: array<vec2<f32>>;
@group(0) @binding(11) var<storage, read> primary: array<PrimaryRay>;
@group(0) @binding(12) var<storage, read_write> result: array<RayResult>;
// The radiance cache: per scene triangle and side (2·t front, 2·t + 1 back) its first
// record and lattice steps k (first NO_ENTRY: none); per record two vec4s: irradiance
// and 1 where usable, then the side of its triangle it holds on ((a, b, c, 0): where
// a·b1 + b·b2 + c ≥ 0). One dummy entry each where there is no cache.
@group(0) @binding(13) var<storage, read> cache_spans: array<vec2<u32>>;
@group(0) @binding(14) var<storage, read> cache_records: array<vec4<f32>>;

var<private> traced: u32;

const PI: f32 = 3.14159265358979;
const SKY_Z: u32 = 32u;
const SKY_PHI: u32 = 64u;
const NO_ENTRY: u32 = 0xffffffffu;

fn hash32(x_in: u32) -> u32 {
    var x = x_in;
    x ^= x >> 16u;
    x *= 0x7feb352du;
    x ^= x >> 15u;
    x *= 0x846ca68bu;
    return x ^ (x >> 16u);
}

struct Rng {
    key: u32,
    next: u32,
}

fn rng_new(probe: u32, ray: u32, vertex: u32) -> Rng {
    return Rng(hash32(hash32(hash32(params.seed32 ^ hash32(probe)) ^ ray) ^ vertex), 0u);
}

fn rand(r: ptr<function, Rng>) -> f32 {
    (*r).next += 1u;
    let h = hash32((*r).key + (*r).next * 0x9e3779b9u);
    return f32(h >> 8u) * (1.0 / 16777216.0);
}

fn luminance(c: vec3<f32>) -> f32 {
    return 0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z;
}

fn power_heuristic(a: f32, b: f32) -> f32 {
    let a2 = a * a;
    let b2 = b * b;
    if a2 + b2 > 0.0 {
        return a2 / (a2 + b2);
    }
    return 0.0;
}

fn cosine_hemisphere(n: vec3<f32>, u1: f32, u2: f32) -> vec3<f32> {
    let r = sqrt(u1);
    let phi = 2.0 * PI * u2;
    var sign = 1.0;
    if n.z < 0.0 || (n.z == 0.0 && bitcast<u32>(n.z) != 0u) {
        sign = -1.0;
    }
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    let t = vec3<f32>(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x);
    let bt = vec3<f32>(b, sign + n.y * n.y * a, -n.y);
    return normalize(t * (r * cos(phi)) + bt * (r * sin(phi)) + n * sqrt(max(1.0 - u1, 0.0)));
}

// The ray-origin offset of `bvh::offset_ray_origin`: 256 ULPs (`bvh::OFFSET_ULPS`) of the larger of |p| per
// axis and the hit triangle's reach around p.
fn offset_ray_origin(p: vec3<f32>, n: vec3<f32>, extent: f32) -> vec3<f32> {
    var out = p;
    for (var a = 0u; a < 3u; a++) {
        let m = max(max(abs(p[a]), extent), 1.17549435e-38);
        let step = bitcast<f32>(bitcast<u32>(m) & 0x7f800000u) * (256.0 / 8388608.0);
        out[a] = p[a] + n[a] * step;
    }
    return out;
}

// `bvh::triangle_extent`.
fn triangle_extent(v0: vec3<f32>, v1: vec3<f32>, v2: vec3<f32>, p: vec3<f32>) -> f32 {
    let a = abs(v0 - p);
    let b = abs(v1 - p);
    let c = abs(v2 - p);
    let m = max(max(a, b), c);
    return max(max(m.x, m.y), m.z);
}

fn wrap(x: f32, mode: u32) -> f32 {
    if mode == 1u {
        return clamp(x, 0.0, 1.0);
    }
    if mode == 2u {
        let m = x - 2.0 * floor(x / 2.0);
        if m > 1.0 {
            return 2.0 - m;
        }
        return m;
    }
    return x - floor(x);
}

fn texel(tex: i32, uv: vec2<f32>) -> vec4<f32> {
    if tex < 0 || u32(tex) >= arrayLength(&textures) {
        return vec4<f32>(1.0);
    }
    let t = textures[u32(tex)];
    let u = wrap(uv.x, t.wrap & 0xffu);
    let v = wrap(uv.y, (t.wrap >> 8u) & 0xffu);
    let x = min(u32(u * f32(t.width)), t.width - 1u);
    let y = min(u32(v * f32(t.height)), t.height - 1u);
    return texels[t.offset + y * t.width + x];
}

fn sky_index(x: f32, n: u32) -> u32 {
    return min(u32(max(x * f32(n), 0.0)), max(n, 1u) - 1u);
}

// As `sky::Sky::radiance`.
fn sky_radiance(d: vec3<f32>) -> vec3<f32> {
    let w = params.sky_width;
    let h = params.sky_height;
    let base = params.sky_offset;
    switch params.sky_kind {
        case 1u: {
            let theta = acos(clamp(d.y, -1.0, 1.0));
            let phi = atan2(d.x, -d.z);
            let u = phi / (2.0 * PI) + 0.5;
            let i = sky_index(u - floor(u), w);
            let j = sky_index(theta / PI, h);
            return texels[base + j * w + i].xyz;
        }
        case 2u: {
            let a = abs(d);
            var face = 0u;
            var s = 0.0;
            var t = 0.0;
            if a.x >= a.y && a.x >= a.z {
                if d.x > 0.0 {
                    face = 0u; s = -d.z / a.x; t = -d.y / a.x;
                } else {
                    face = 1u; s = d.z / a.x; t = -d.y / a.x;
                }
            } else if a.y >= a.z {
                if d.y > 0.0 {
                    face = 2u; s = d.x / a.y; t = d.z / a.y;
                } else {
                    face = 3u; s = d.x / a.y; t = -d.z / a.y;
                }
            } else if d.z > 0.0 {
                face = 4u; s = d.x / a.z; t = -d.y / a.z;
            } else {
                face = 5u; s = -d.x / a.z; t = -d.y / a.z;
            }
            let i = sky_index(0.5 * (s + 1.0), w);
            let j = sky_index(0.5 * (t + 1.0), w);
            return texels[base + face * w * w + j * w + i].xyz;
        }
        case 3u: {
            let theta = acos(clamp(-d.z, -1.0, 1.0));
            let r = theta / PI;
            let len = sqrt(d.x * d.x + d.y * d.y);
            var u = 0.0;
            var v = 0.0;
            if len > 0.0 {
                u = r * d.x / len;
                v = r * d.y / len;
            }
            let i = sky_index(0.5 * (u + 1.0), w);
            let j = sky_index(0.5 * (1.0 - v), w);
            return texels[base + j * w + i].xyz;
        }
        default: {
            return params.sky_color;
        }
    }
}

fn cell_direction(z: f32, phi: f32) -> vec3<f32> {
    let y = 1.0 - 2.0 * z;
    let r = sqrt(max(1.0 - y * y, 0.0));
    let a = 2.0 * PI * phi;
    return vec3<f32>(r * cos(a), y, r * sin(a));
}

// First index whose cdf exceeds u (the CPU's `partition_point(|c| c <= u)`).
fn sky_search(u: f32) -> u32 {
    var lo = 0u;
    var hi = SKY_Z * SKY_PHI;
    for (var k = 0u; k < 32u && lo < hi; k++) {
        let mid = (lo + hi) / 2u;
        if sky_cells[mid].x <= u {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    return min(lo, SKY_Z * SKY_PHI - 1u);
}

fn emitter_search(u: f32) -> u32 {
    var lo = 0u;
    var hi = params.emitter_count;
    for (var k = 0u; k < 32u && lo < hi; k++) {
        let mid = (lo + hi) / 2u;
        if emitters[mid].cdf <= u {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    return min(lo, params.emitter_count - 1u);
}

const CELL_SOLID_ANGLE: f32 = 4.0 * PI / 2048.0;

fn sky_pdf(d: vec3<f32>) -> f32 {
    let z = clamp(0.5 * (1.0 - d.y), 0.0, 1.0);
    var phi = atan2(d.z, d.x) / (2.0 * PI);
    if phi < 0.0 {
        phi += 1.0;
    }
    let j = min(u32(z * f32(SKY_Z)), SKY_Z - 1u);
    let i = min(u32(phi * f32(SKY_PHI)), SKY_PHI - 1u);
    return sky_cells[j * SKY_PHI + i].y / CELL_SOLID_ANGLE;
}

struct Surface {
    found: bool,
    p: vec3<f32>,
    n: vec3<f32>,
    emission: vec3<f32>,
    albedo: vec3<f32>,
    back_face: bool,
    // The back by winding, single- or double-sided: what validity counts.
    facing_away: bool,
    triangle: u32,
    // Barycentrics of the second and third vertex.
    b: vec2<f32>,
    t: f32,
    extent: f32,
}

fn surface_hit(origin: vec3<f32>, dir: vec3<f32>) -> Surface {
    var s: Surface;
    s.found = false;
    var o = origin;
    var travelled = 0.0;
    for (var k = 0u; k < 16u; k++) {
        traced += 1u;
        let h = closest_hit(o, dir, INF);
        if h.t < 0.0 {
            return s;
        }
        let bt = triangles[h.triangle];
        let m = materials[bt.material];
        let b0 = 1.0 - h.b1 - h.b2;
        let uva = tri_uv[2u * bt.source];
        let uvb = tri_uv[2u * bt.source + 1u];
        let uv = uva.xy * b0 + uva.zw * h.b1 + uvb.xy * h.b2;
        let p = bt.v0 * b0 + bt.v1 * h.b1 + bt.v2 * h.b2;
        let ng_raw = cross(bt.v1 - bt.v0, bt.v2 - bt.v0);
        var ng = vec3<f32>(0.0);
        if dot(ng_raw, ng_raw) > 0.0 {
            ng = normalize(ng_raw);
        }
        let front = dot(ng, dir) < 0.0;
        var n = -ng;
        if front {
            n = ng;
        }
        let base = m.base * texel(m.base_tex, uv);
        if (m.flags & 2u) != 0u && base.w < m.cutoff {
            travelled += h.t;
            o = offset_ray_origin(p, -n, triangle_extent(bt.v0, bt.v1, bt.v2, p));
            continue;
        }
        let back_face = !front && (m.flags & 1u) == 0u;
        s.found = true;
        s.p = p;
        s.n = n;
        if back_face {
            s.emission = vec3<f32>(0.0);
        } else {
            s.emission = m.emissive * texel(m.emissive_tex, uv).xyz;
        }
        s.albedo = clamp(base.xyz, vec3<f32>(0.0), vec3<f32>(1.0));
        s.back_face = back_face;
        s.facing_away = !front;
        s.extent = triangle_extent(bt.v0, bt.v1, bt.v2, p);
        s.triangle = bt.source;
        s.b = vec2<f32>(h.b1, h.b2);
        s.t = travelled + h.t;
        return s;
    }
    return s;
}

fn range_falloff(d: f32, range: f32) -> f32 {
    if range > 0.0 {
        let q = d / range;
        return clamp(1.0 - q * q * q * q, 0.0, 1.0);
    }
    return 1.0;
}

// Irradiance from a punctual light on a surface of normal n at p (cosine included), zero
// when occluded or behind.
fn punctual(l: Light, p: vec3<f32>, n: vec3<f32>) -> vec3<f32> {
    var dir: vec3<f32>;
    var dist = INF;
    var e: vec3<f32>;
    if l.kind == 2u {
        dir = -l.direction;
        e = l.intensity;
    } else {
        let to = l.position - p;
        let d2 = dot(to, to);
        let d = sqrt(d2);
        dir = to / d;
        dist = d;
        e = l.intensity * (range_falloff(d, l.range) / d2);
        if l.kind == 1u {
            let scale = 1.0 / max(l.cos_inner - l.cos_outer, 0.001);
            let t = clamp(dot(-dir, l.direction) * scale - l.cos_outer * scale, 0.0, 1.0);
            e = l.intensity * (t * t * range_falloff(d, l.range) / d2);
        }
    }
    let c = dot(dir, n);
    if !(c > 0.0) || all(e == vec3<f32>(0.0)) || !all_finite(e) || !all_finite(dir) {
        return vec3<f32>(0.0);
    }
    if any_hit(p, dir, dist) {
        return vec3<f32>(0.0);
    }
    return e * c;
}

fn light_samples(o: vec3<f32>, n: vec3<f32>, rng: ptr<function, Rng>) -> vec3<f32> {
    var sum = vec3<f32>(0.0);
    for (var i = 0u; i < params.light_count; i++) {
        traced += 1u;
        sum += punctual(lights[i], o, n);
    }
    let u0 = rand(rng);
    let u1 = rand(rng);
    let u2 = rand(rng);
    if params.emitter_count > 0u {
        let entry = emitter_search(u0);
        let em = emitters[entry];
        let tri = triangles_by_source(em.triangle);
        let su = sqrt(u1);
        let b1 = su * (1.0 - u2);
        let b2 = su * u2;
        let q = tri.v0 * (1.0 - b1 - b2) + tri.v1 * b1 + tri.v2 * b2;
        let to = q - o;
        let d2 = dot(to, to);
        let cr = cross(tri.v1 - tri.v0, tri.v2 - tri.v0);
        let area = 0.5 * length(cr);
        if d2 > 0.0 && area > 0.0 {
            let d = sqrt(d2);
            let w = to / d;
            let cos_x = dot(w, n);
            let ng = cr / (2.0 * area);
            let m = materials[tri.material];
            let cos_l = -dot(w, ng);
            let facing = cos_l > 0.0 || (m.flags & 1u) != 0u;
            if cos_x > 0.0 && facing {
                traced += 1u;
                // As the CPU: to just off the emitter on this side, the whole way.
                var side = -ng;
                if cos_l > 0.0 {
                    side = ng;
                }
                let end = offset_ray_origin(q, side, triangle_extent(tri.v0, tri.v1, tri.v2, q));
                let d_end = length(end - o);
                if d_end > 0.0 && !any_hit(o, (end - o) / d_end, d_end) {
                    let uva = tri_uv[2u * em.triangle];
                    let uvb = tri_uv[2u * em.triangle + 1u];
                    let uv = uva.xy * (1.0 - b1 - b2) + uva.zw * b1 + uvb.xy * b2;
                    let le = m.emissive * texel(m.emissive_tex, uv).xyz;
                    let pdf_light = em.pick / area * d2 / max(abs(cos_l), 1e-8);
                    let pdf_bsdf = cos_x / PI;
                    sum += le * (cos_x / pdf_light * power_heuristic(pdf_light, pdf_bsdf));
                }
            }
        }
    }
    if params.sky_table != 0u {
        let v0 = rand(rng);
        let v1 = rand(rng);
        let v2 = rand(rng);
        let c = sky_search(v0);
        let j = c / SKY_PHI;
        let i = c % SKY_PHI;
        let w = cell_direction((f32(j) + v1) / f32(SKY_Z), (f32(i) + v2) / f32(SKY_PHI));
        let pdf_sky = sky_cells[c].y / CELL_SOLID_ANGLE;
        let cos_x = dot(w, n);
        if cos_x > 0.0 && pdf_sky > 0.0 {
            traced += 1u;
            if !any_hit(o, w, INF) {
                let pdf_bsdf = cos_x / PI;
                sum += sky_radiance(w) * (cos_x / pdf_sky * power_heuristic(pdf_sky, pdf_bsdf));
            }
        }
    }
    return sum;
}

// The scene triangle `source` as a BVH triangle: the host stores, per scene triangle,
// its position in the BVH's order (entry_of's second half).
fn triangles_by_source(source: u32) -> Triangle {
    return triangles[entry_of[arrayLength(&entry_of) / 2u + source]];
}

fn emitter_pdf(triangle: u32, t: f32, dir: vec3<f32>, n: vec3<f32>) -> f32 {
    let entry = entry_of[triangle];
    if entry == NO_ENTRY {
        return 0.0;
    }
    let tri = triangles_by_source(triangle);
    let area = 0.5 * length(cross(tri.v1 - tri.v0, tri.v2 - tri.v0));
    let cos_l = max(abs(dot(-dir, n)), 1e-8);
    return emitters[entry].pick / area * t * t / cos_l;
}

// `Tracer::probe_ray_weight`: a probe ray's weight against the probe's own light samples.
fn probe_ray_weight(pdf_light: f32) -> f32 {
    if params.probe_lights == 0u || pdf_light <= 0.0 {
        return 1.0;
    }
    let uniform = f32(max(params.probe_rays, 1u)) / (4.0 * PI);
    return power_heuristic(uniform, f32(params.probe_lights) * pdf_light);
}

// `lattice_index` of cache.rs.
fn lattice_index(k: u32, i: u32, j: u32) -> u32 {
    var below = 0u;
    if i > 0u {
        below = i * (i - 1u) / 2u;
    }
    return i * (k + 1u) - below + j;
}

// `RadianceCache::irradiance`: the three records of the lattice cell around b,
// interpolated linearly, those a wall cuts off from b left out, then those not usable,
// where others remain. Two vec4s a record: irradiance and usability, then its side.
fn cache_irradiance(span: u32, b: vec2<f32>) -> vec3<f32> {
    if span >= arrayLength(&cache_spans) {
        return vec3<f32>(0.0);
    }
    let first = cache_spans[span].x;
    let k = cache_spans[span].y;
    if first == NO_ENTRY {
        return vec3<f32>(0.0);
    }
    if k == 0u {
        return cache_records[2u * first].xyz;
    }
    let kf = f32(k);
    let u = clamp(b.x * kf, 0.0, kf);
    let v = clamp(b.y * kf, 0.0, kf);
    let i = min(u32(floor(u)), k - 1u);
    let j = min(u32(floor(v)), k - 1u - i);
    let fu = clamp(u - f32(i), 0.0, 1.0);
    let fv = clamp(v - f32(j), 0.0, 1.0);
    var idx: array<u32, 3>;
    var w: array<f32, 3>;
    if fu + fv <= 1.0 || i + j + 1u >= k {
        let w0 = max(1.0 - fu - fv, 0.0);
        let s = w0 + fu + fv;
        idx = array<u32, 3>(lattice_index(k, i, j), lattice_index(k, i + 1u, j), lattice_index(k, i, j + 1u));
        w = array<f32, 3>(w0 / s, fu / s, fv / s);
    } else {
        idx = array<u32, 3>(lattice_index(k, i + 1u, j + 1u), lattice_index(k, i, j + 1u), lattice_index(k, i + 1u, j));
        w = array<f32, 3>(fu + fv - 1.0, 1.0 - fu, 1.0 - fv);
    }
    var sum = vec3<f32>(0.0);
    var wsum = 0.0;
    var seen = vec3<f32>(0.0);
    var seen_w = 0.0;
    var plain = vec3<f32>(0.0);
    for (var c = 0u; c < 3u; c++) {
        let r = cache_records[2u * (first + idx[c])];
        let side = cache_records[2u * (first + idx[c]) + 1u];
        plain += r.xyz * w[c];
        var wc = w[c];
        if side.x * b.x + side.y * b.y + side.z < 0.0 {
            wc = 0.0;
        }
        seen += r.xyz * wc;
        seen_w += wc;
        sum += r.xyz * (wc * r.w);
        wsum += wc * r.w;
    }
    if wsum > 1e-6 {
        return sum / wsum;
    }
    if seen_w > 1e-6 {
        return seen / seen_w;
    }
    return plain;
}

fn all_finite(v: vec3<f32>) -> bool {
    // NaN fails every comparison; infinities exceed the largest float.
    return all(abs(v) <= vec3<f32>(INF));
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    let k = id.x;
    if k >= params.ray_count {
        return;
    }
    let pr = primary[params.first_ray + k];
    traced = 0u;
    let first = surface_hit(pr.origin, pr.dir);
    if !first.found {
        var w = 1.0;
        if params.sky_at_probe != 0u {
            w = probe_ray_weight(sky_pdf(pr.dir));
        }
        result[params.first_ray + k] = RayResult(sky_radiance(pr.dir) * w, -1.0, traced, 0u, 0u, 0u);
        return;
    }
    // The distance to a first surface met from its back (by winding), else -1.
    var back_distance = -1.0;
    if first.facing_away {
        back_distance = first.t;
    }
    if first.back_face {
        result[params.first_ray + k] = RayResult(vec3<f32>(0.0), back_distance, traced, 0u, 0u, 0u);
        return;
    }
    var total = first.emission;
    if any(total != vec3<f32>(0.0)) {
        total *= probe_ray_weight(emitter_pdf(first.triangle, first.t, pr.dir, first.n));
    }
    if params.cache != 0u {
        var side = 0u;
        if first.facing_away {
            side = 1u;
        }
        total += first.albedo / PI * cache_irradiance(2u * first.triangle + side, first.b);
        if !all_finite(total) {
            total = vec3<f32>(0.0);
        }
        result[params.first_ray + k] = RayResult(total, back_distance, traced, 0u, 0u, 0u);
        return;
    }
    var throughput = vec3<f32>(1.0);
    var at = first;
    for (var vertex = 1u; vertex <= params.bounces; vertex++) {
        var rng = rng_new(pr.probe, pr.ray, vertex);
        throughput *= at.albedo;
        if all(throughput == vec3<f32>(0.0)) {
            break;
        }
        if vertex >= params.rr_from {
            let survive = min(max(max(throughput.x, throughput.y), throughput.z), 0.95);
            if rand(&rng) >= survive {
                break;
            }
            throughput /= survive;
        }
        let o = offset_ray_origin(at.p, at.n, at.extent);
        total += throughput * light_samples(o, at.n, &rng) / PI;
        let u1 = rand(&rng);
        let u2 = rand(&rng);
        let next_dir = cosine_hemisphere(at.n, u1, u2);
        let pdf_bsdf = max(dot(next_dir, at.n), 0.0) / PI;
        let h = surface_hit(o, next_dir);
        if !h.found {
            var w = 1.0;
            if params.sky_table != 0u {
                w = power_heuristic(pdf_bsdf, sky_pdf(next_dir));
            }
            total += throughput * sky_radiance(next_dir) * w;
            break;
        }
        if h.back_face {
            break;
        }
        if any(h.emission != vec3<f32>(0.0)) {
            let pdf_light = emitter_pdf(h.triangle, h.t, next_dir, h.n);
            total += throughput * h.emission * power_heuristic(pdf_bsdf, pdf_light);
        }
        at = h;
    }
    if !all_finite(total) {
        total = vec3<f32>(0.0);
    }
    result[params.first_ray + k] = RayResult(total, back_distance, traced, 0u, 0u, 0u);
}
