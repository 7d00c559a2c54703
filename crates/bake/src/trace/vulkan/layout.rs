//! The `#[repr(C)]` mirrors of the kernels' WGSL structs, held to naga's layout of the
//! shaders at compile time (`build.rs` writes the sizes and offsets): a struct changed
//! on one side only fails the build here, naming it, instead of corrupting a dispatch.
//!
//! Each entry lists the Rust fields that carry data, by their WGSL member names (which
//! must all be listed), then the padding fields with the WGSL member they start at.

use core::mem::{offset_of, size_of};

use crate::accel::{BvhNode, BvhTriangle};

use super::probes::{
    GpuEmitter, GpuLight, GpuMaterial, GpuPrimary, GpuRayResult, GpuTexInfo, ProbeParams,
    ProjectParams,
};
use super::tracer::{GpuHit, GpuRay, TraceParams};

mod wgsl {
    include!(concat!(env!("OUT_DIR"), "/wgsl_layouts.rs"));
}

macro_rules! mirrors {
    ($($rust:ty = $kernel:ident :: $wgsl:ident { $($field:ident),* ; $($pad:ident = $at:ident),* };)*) => {$(
        const _: () = {
            use wgsl::$kernel::$wgsl as w;
            assert!(
                size_of::<$rust>() == w::SIZE,
                concat!(stringify!($rust), ": not the size of ", stringify!($kernel), "::", stringify!($wgsl))
            );
            assert!(
                [$(stringify!($field)),*].len() == w::DATA_MEMBERS,
                concat!(stringify!($rust), ": not every member of ", stringify!($wgsl), " is listed")
            );
            $(assert!(
                offset_of!($rust, $field) == w::$field,
                concat!(stringify!($rust), ".", stringify!($field), ": offset differs from the WGSL")
            );)*
            $(assert!(
                offset_of!($rust, $pad) == w::$at,
                concat!(stringify!($rust), ".", stringify!($pad), ": padding differs from the WGSL")
            );)*
        };
    )*};
}

mirrors! {
    BvhNode = bake_trace::Node { min, count, max, first; };
    BvhTriangle = bake_trace::Triangle { v0, material, v1, source, v2; pad = pad };
    GpuRay = bake_trace::Ray { origin, t_max, dir; pad = pad };
    GpuHit = bake_trace::RayHit { t, triangle, b1, b2; };
    TraceParams = bake_trace::Params { ray_count, first_ray, node_count, triangle_count; };
    ProbeParams = bake_probe::Params {
        ray_count, first_ray, bounces, rr_from, seed32, light_count, emitter_count, sky_kind,
        sky_width, sky_height, sky_offset, sky_table, sky_color, probe_lights, probe_rays,
        sky_at_probe, cache; pad = pad
    };
    GpuMaterial = bake_probe::Material {
        base, emissive, flags, cutoff, base_tex, emissive_tex; pad = pad
    };
    GpuTexInfo = bake_probe::TexInfo { offset, width, height, wrap; };
    GpuLight = bake_probe::Light {
        kind, range, cos_inner, cos_outer, position, direction, intensity;
        p0 = p0, p1 = p1, p2 = p2
    };
    GpuEmitter = bake_probe::Emitter { triangle, cdf, pick; pad = pad };
    GpuPrimary = bake_probe::PrimaryRay { origin, probe, dir, ray; };
    GpuRayResult = bake_probe::RayResult { radiance, back_t, traced; pad = p0 };
    ProjectParams = bake_project::Params { probe_count, rays, coeffs, clamp, first_probe; pad = p0 };
}
