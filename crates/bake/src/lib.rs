//! The offline baker.
//!
//! Planned (issues 5-7): glTF import, a BVH, a path-traced probe integrator on the CPU and
//! in Vulkan compute (ash), adaptive octree subdivision with SH gradients. No code yet.
