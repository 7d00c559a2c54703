// Shared by the baker's compute kernels (build.rs prepends it to each): the 8-wide
// BVH irv-bake's `Bvh` builds (`Bvh::wide` and `Bvh::triangles`, layouts documented in
// crates/bake/src/accel/; these structs have the same offsets and strides) at bindings
// 1 and 2, watertight triangle tests and closest- and any-hit traversal, ported from
// crates/bake/src/accel/.
//
// Differences from the CPU code, by necessity: no f64 fallback for rays exactly through
// an edge (WGSL has no f64; such rays keep the f32 decision), and zero direction
// components are nudged to ±1e-30 so that slab tests never compute 0 · ∞.

// `WideNode`: per child its box, and its node (count 0), its leaf's triangles (count
// > 0) or nothing (count `EMPTY`).
struct Node {
    lo: array<array<f32, 8>, 3>,
    hi: array<array<f32, 8>, 3>,
    first: array<u32, 8>,
    count: array<u32, 8>,
}

struct Triangle {
    v0: vec3<f32>,
    material: u32,
    v1: vec3<f32>,
    source: u32,
    v2: vec3<f32>,
    pad: u32,
}

@group(0) @binding(1) var<storage, read> nodes: array<Node>;
@group(0) @binding(2) var<storage, read> triangles: array<Triangle>;

// t < 0: no hit.
struct RayHit {
    t: f32,
    triangle: u32,
    b1: f32,
    b2: f32,
}

const STACK: u32 = 96u;
const INF: f32 = 0x1.fffffep+127f;
const EMPTY: u32 = 0xffffffffu;

fn slab(lo_box: vec3<f32>, hi_box: vec3<f32>, origin: vec3<f32>, inv: vec3<f32>, t_max: f32) -> f32 {
    let t0 = (lo_box - origin) * inv;
    let t1 = (hi_box - origin) * inv;
    let lo = min(t0, t1);
    let hi = max(t0, t1);
    let near = max(max(max(lo.x, lo.y), lo.z), 0.0);
    let far = min(min(min(hi.x, hi.y), hi.z), t_max);
    if near <= far * 1.0000002 {
        return near;
    }
    return INF;
}

fn max_dim(v: vec3<f32>) -> u32 {
    let a = abs(v);
    if a.x >= a.y && a.x >= a.z {
        return 0u;
    }
    if a.y >= a.z {
        return 1u;
    }
    return 2u;
}

// Watertight ray–triangle test (Woop, Benthin and Wald 2013), as `bvh::intersect`:
// vec4(t, b1, b2, 1) on a hit with 0 < t <= t_max, w = 0 otherwise.
fn intersect(origin: vec3<f32>, dir: vec3<f32>, tri: Triangle, t_max: f32) -> vec4<f32> {
    let kz = max_dim(dir);
    var kx = (kz + 1u) % 3u;
    var ky = (kx + 1u) % 3u;
    if dir[kz] < 0.0 {
        let k = kx;
        kx = ky;
        ky = k;
    }
    let sx = dir[kx] / dir[kz];
    let sy = dir[ky] / dir[kz];
    let sz = 1.0 / dir[kz];
    let a = tri.v0 - origin;
    let b = tri.v1 - origin;
    let c = tri.v2 - origin;
    let ax = a[kx] - sx * a[kz];
    let ay = a[ky] - sy * a[kz];
    let bx = b[kx] - sx * b[kz];
    let by = b[ky] - sy * b[kz];
    let cx = c[kx] - sx * c[kz];
    let cy = c[ky] - sy * c[kz];
    let u = cx * by - cy * bx;
    let v = ax * cy - ay * cx;
    let w = bx * ay - by * ax;
    if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
        return vec4<f32>(0.0);
    }
    let det = u + v + w;
    if det == 0.0 {
        return vec4<f32>(0.0);
    }
    let t_scaled = u * (sz * a[kz]) + v * (sz * b[kz]) + w * (sz * c[kz]);
    if (det > 0.0 && (t_scaled <= 0.0 || t_scaled > t_max * det))
        || (det < 0.0 && (t_scaled >= 0.0 || t_scaled < t_max * det)) {
        return vec4<f32>(0.0);
    }
    let rcp = 1.0 / det;
    return vec4<f32>(t_scaled * rcp, v * rcp, w * rcp, 1.0);
}

// `bvh::COINCIDENT`: hits this close (relative) are one place.
const COINCIDENT: f32 = 9.5367431640625e-7;

fn nudge(d: f32) -> f32 {
    if d == 0.0 {
        return 1e-30;
    }
    return d;
}

// The traversal both queries share: with `any`, the first hit with t < t_limit ends it
// (shadow rays, as `Bvh::any_hit`); otherwise the nearest with t <= t_limit (as
// `Bvh::closest_hit`). t < 0 in the result: no hit.
fn traverse(origin: vec3<f32>, dir_in: vec3<f32>, t_limit: f32, any: bool) -> RayHit {
    var best = RayHit(-1.0, 0u, 0.0, 0.0);
    if arrayLength(&nodes) == 0u {
        return best;
    }
    let dir = vec3<f32>(nudge(dir_in.x), nudge(dir_in.y), nudge(dir_in.z));
    let inv = 1.0 / dir;
    var t_max = t_limit;
    // Closest: whether the best hit faces the ray (coincident surfaces prefer the one
    // that does, as `Bvh::closest_hit`), and how far to look while it does not.
    var best_faces = false;
    var t_look = t_limit;
    // (first, count) as in `Node`, and the entry distance.
    var stack: array<vec2<u32>, 96>;
    var stack_t: array<f32, 96>;
    var sp = 1u;
    stack[0] = vec2<u32>(0u, 0u);
    stack_t[0] = 0.0;
    while sp > 0u {
        sp -= 1u;
        let entry = stack[sp];
        if stack_t[sp] > t_look * 1.0000002 {
            continue;
        }
        if entry.y > 0u {
            for (var i = entry.x; i < entry.x + entry.y; i++) {
                let tri = triangles[i];
                let h = intersect(origin, dir, tri, t_look);
                if h.w != 0.0 {
                    if any {
                        if h.x < t_limit {
                            return RayHit(h.x, i, h.y, h.z);
                        }
                    } else {
                        let faces = dot(cross(tri.v1 - tri.v0, tri.v2 - tri.v0), dir) < 0.0;
                        var take = best.t < 0.0;
                        if !take {
                            if abs(h.x - t_max) <= COINCIDENT * t_max {
                                take = faces && !best_faces;
                            } else {
                                take = h.x < t_max;
                            }
                        }
                        if take {
                            t_max = h.x;
                            best_faces = faces;
                            best = RayHit(h.x, i, h.y, h.z);
                            t_look = t_max;
                            if !faces {
                                t_look = t_max * (1.0 + COINCIDENT);
                            }
                        }
                    }
                }
            }
            continue;
        }
        let node = entry.x;
        // Hit children by entry distance, farthest first (pushed first, popped last).
        var order: array<u32, 8>;
        var near: array<f32, 8>;
        var len = 0u;
        for (var k = 0u; k < 8u; k++) {
            let count = nodes[node].count[k];
            if count == EMPTY {
                continue;
            }
            let lo_box = vec3<f32>(nodes[node].lo[0][k], nodes[node].lo[1][k], nodes[node].lo[2][k]);
            let hi_box = vec3<f32>(nodes[node].hi[0][k], nodes[node].hi[1][k], nodes[node].hi[2][k]);
            let t = slab(lo_box, hi_box, origin, inv, t_look);
            if t >= INF {
                continue;
            }
            var at = len;
            while at > 0u && near[at - 1u] < t {
                order[at] = order[at - 1u];
                near[at] = near[at - 1u];
                at -= 1u;
            }
            order[at] = k;
            near[at] = t;
            len += 1u;
        }
        // A full stack skips the farthest children.
        var skip = 0u;
        if len > STACK - sp {
            skip = len - (STACK - sp);
        }
        for (var j = skip; j < len; j++) {
            let k = order[j];
            stack[sp] = vec2<u32>(nodes[node].first[k], nodes[node].count[k]);
            stack_t[sp] = near[j];
            sp += 1u;
        }
    }
    return best;
}

fn closest_hit(origin: vec3<f32>, dir: vec3<f32>, t_limit: f32) -> RayHit {
    return traverse(origin, dir, t_limit, false);
}

// Whether anything lies on the ray with 0 < t < t_max (shadow rays).
fn any_hit(origin: vec3<f32>, dir: vec3<f32>, t_max: f32) -> bool {
    return traverse(origin, dir, t_max, true).t >= 0.0;
}
