//! The offline baker.
//!
//! Today: [`Scene`], glTF import into world-space triangles, Lambertian materials,
//! punctual lights and a bake box, with the units and bad-input rules documented in
//! [`scene`]; [`Bvh`], the flattened BVH with watertight closest- and any-hit queries and
//! self-intersection-free ray offsets; [`probe`], what a probe sees directly projected to
//! SH; [`grid`], a uniform grid of such probes written as an `irv-format` volume. To
//! come (issues 5-7): bounces, the path-traced probe integrator on the CPU
//! and in Vulkan compute (ash), adaptive octree subdivision with SH gradients.

pub mod bvh;
pub mod config;
mod error;
pub mod grid;
pub mod integrator;
pub mod probe;
pub mod scene;
pub mod sky;
pub mod vulkan;

pub use bvh::{Bvh, BvhNode, BvhTriangle, Hit, offset_ray_origin};
pub use config::BakeConfig;
pub use error::BakeError;
pub use scene::{
    Aabb, Alpha, ImportReport, Light, Material, Scene, Texture, TextureRef, Triangle, Wrap,
};
pub use sky::Sky;
