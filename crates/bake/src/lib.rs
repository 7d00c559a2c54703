//! The offline baker: glTF scenes in, path-traced SH probes out.
//!
//! - [`scene`]: glTF import into world-space triangles, Lambertian materials, punctual
//!   lights and a bake box, with the units and bad-input rules.
//! - [`bvh`]: the flattened BVH (layout documented; the Vulkan backend uploads it
//!   unchanged) with watertight closest- and any-hit queries and ulp ray offsets.
//! - [`integrator`]: the path tracer ([`integrator::Tracer`]): next-event estimation,
//!   MIS, Russian roulette, a firefly clamp, counter-based 32-bit random numbers.
//! - [`grid`]: uniform grid bakes ([`grid::bake_grid`]), parallel and bit-identical for
//!   any thread count, with relocation and dilation of probes inside geometry; and
//!   [`grid::trace_points`] for `irv reference`.
//! - [`config`]: the TOML bake configuration ([`BakeConfig`]).
//! - [`vulkan`]: the same integrator in Vulkan compute (ash; kernels compiled from
//!   `shaders/bake_*.wgsl` by naga at build time).
//! - [`octree`]: adaptive octree bakes ([`octree::bake_octree`]) with SH gradients.
//! - [`sky`]: a constant sky or an environment map.
//! - [`path`]: lighting sampled along an animation path ([`path::bake_path`]).
//! - [`transfer`]: PRT transfer vectors of meshes in object space
//!   ([`transfer::bake_transfer`], meshes from [`load_object_meshes`]).

pub mod bvh;
pub mod config;
mod error;
pub mod grid;
pub mod integrator;
pub mod octree;
pub mod path;
pub mod probe;
pub mod scene;
pub mod sky;
pub mod transfer;
pub mod vulkan;

pub use bvh::{Bvh, BvhNode, BvhTriangle, Hit, offset_ray_origin, triangle_overlaps_box};
pub use config::BakeConfig;
pub use error::BakeError;
pub use scene::{
    Aabb, Alpha, ImportReport, Light, Material, ObjectMesh, Scene, Texture, TextureRef, Triangle,
    Wrap, load_node_path, load_object_meshes,
};
pub use sky::Sky;
