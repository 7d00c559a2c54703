//! The offline baker.
//!
//! Today: [`Scene`], glTF import into world-space triangles, Lambertian materials,
//! punctual lights and a bake box, with the units and bad-input rules documented in
//! [`scene`]. To come (issues 5-7): the BVH, the path-traced probe integrator on the CPU
//! and in Vulkan compute (ash), adaptive octree subdivision with SH gradients.

mod error;
pub mod scene;

pub use error::BakeError;
pub use scene::{
    Aabb, Alpha, ImportReport, Light, Material, Scene, Texture, TextureRef, Triangle, Wrap,
};
