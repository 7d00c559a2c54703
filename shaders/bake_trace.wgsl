// Closest hits for a batch of rays (build.rs prepends bake_bvh.wgsl): the traversal
// on its own, which tests compare with `Bvh::closest_hit` ray by ray.

struct Ray {
    origin: vec3<f32>,
    t_max: f32,
    dir: vec3<f32>,
    pad: u32,
}

struct Params {
    ray_count: u32,
    first_ray: u32,
    node_count: u32,
    triangle_count: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(3) var<storage, read> rays: array<Ray>;
@group(0) @binding(4) var<storage, read_write> hits: array<RayHit>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= params.ray_count {
        return;
    }
    let r = rays[params.first_ray + i];
    hits[params.first_ray + i] = closest_hit(r.origin, r.dir, r.t_max);
}
