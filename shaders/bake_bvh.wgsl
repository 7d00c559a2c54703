// Shared by the baker's compute kernels (build.rs prepends it to each): the binary BVH
// irv-bake's `Bvh` builds (`Bvh::nodes` and `Bvh::triangles`, layout documented in
// crates/bake/src/accel/mod.rs; these structs have the same offsets and strides) at
// bindings 1 and 2, watertight triangle tests and closest- and any-hit traversal,
// ported from crates/bake/src/accel/. (The CPU walks the 8-wide form of the same tree;
// this traversal of it made llvmpipe's compile of the probe kernel, four inlined
// copies, outlast the dispatch timeout.)
//
// Differences from the CPU code, by necessity: no f64 fallback for rays exactly through
// an edge (WGSL has no f64; such rays keep the f32 decision), and zero direction
// components are nudged to ±1e-30 so that slab tests never compute 0 · ∞.

struct Node {
    min: vec3<f32>,
    count: u32,
    max: vec3<f32>,
    first: u32,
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

const STACK: u32 = 64u;
const INF: f32 = 0x1.fffffep+127f;

fn slab(n: Node, origin: vec3<f32>, inv: vec3<f32>, t_max: f32) -> f32 {
    let t0 = (n.min - origin) * inv;
    let t1 = (n.max - origin) * inv;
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
    var stack: array<u32, 64>;
    var sp = 1u;
    stack[0] = 0u;
    while sp > 0u {
        sp -= 1u;
        let node = nodes[stack[sp]];
        if node.count > 0u {
            for (var i = node.first; i < node.first + node.count; i++) {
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
        let a = node.first;
        let ta = slab(nodes[a], origin, inv, t_look);
        let tb = slab(nodes[a + 1u], origin, inv, t_look);
        var near = a;
        var far = a + 1u;
        var tn = ta;
        var tf = tb;
        if tb < ta {
            near = a + 1u;
            far = a;
            tn = tb;
            tf = ta;
        }
        // Push far first so near is popped first; a full stack skips the far subtree.
        if tf < INF && sp < STACK {
            stack[sp] = far;
            sp += 1u;
        }
        if tn < INF && sp < STACK {
            stack[sp] = near;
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
