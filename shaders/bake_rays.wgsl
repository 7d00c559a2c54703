// Shared by the probe kernel and the projection kernel (build.rs prepends it to both):
// the primary rays the host generates and the per-ray results the probe kernel writes.
// Their Rust mirrors are `GpuPrimary` and `GpuRayResult` in crates/bake/src/trace/vulkan/layout.rs.

struct PrimaryRay {
    origin: vec3<f32>,
    probe: u32,
    dir: vec3<f32>,
    ray: u32,
}

struct RayResult {
    radiance: vec3<f32>,
    // Distance to the first surface when it was met from its back (by winding,
    // single- or double-sided), else -1.
    back_t: f32,
    // Rays traced for this path, shadow rays included (counted as the CPU counts).
    traced: u32,
    p0: u32,
    p1: u32,
    p2: u32,
}

