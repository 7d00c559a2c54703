//! Run-time queries of baked irradiance volumes: what games embed.
//!
//! [`Volume`] wraps a validated `.irv` file in place (zero-copy), descends its octree to
//! the leaf holding a point and interpolates the leaf's corner samples. It is `no_std` +
//! `alloc` capable, `Send + Sync`, and allocates nothing per query.
//!
//! Every mode except [`Mode::Nearest`] is continuous everywhere in the volume, across
//! octree levels too: a leaf next to finer leaves interpolates with the samples they put
//! on its faces and edges (the file's links), as the talk prescribes, through a
//! hierarchical tent basis that makes the result exactly the fine side's on every shared
//! face (see [`Stencil`]). Invalid samples never contribute.
//!
//! Moving objects: [`Volume::object_lighting`] samples once at the centroid with the
//! gradient there and packs both into the 29 `vec4` of [`ObjectConstants`] for per-vertex
//! extrapolation, as the talk's demo lit its characters. Self-shadowing and bounce light
//! on rigid moving objects: [`prt`] (precomputed radiance transfer from `irv transfer`'s
//! `.irvt` files). Scripted objects: [`PathLighting`] reads a volume's samples along an
//! animation path by time. Many points:
//! [`Volume::sample_batch`]. On the GPU: `shaders/irv_sample.wgsl` computes the same
//! queries (checked against this crate by `irv-render`'s tests). From the command line:
//! `irv query`.
//!
//! # Performance
//! Where the CPU has AVX2, FMA, F16C and POPCNT (detected per volume) each query runs in
//! one function compiled for them, blending 8-float registers; elsewhere a portable loop
//! computes the same. A batch weights a block of eight points in one leaf lane by lane
//! (in AVX registers where those run) and finds the leaf's corners once per run; points
//! in different leaves (random points) descend the octree together, a level at a time,
//! and their data is prefetched a block ahead. Taylor on a link-free leaf blends its
//! corners in pairs (along each axis a pair's gradient weights are equal and opposite),
//! and a batch run blends two points per pass over a table of them. Use
//! [`sample_batch`](Volume::sample_batch) for many points, a [`Cursor`] for one object
//! moving coherently, and f16 coefficients where memory bandwidth bounds the queries.
//! What each costs, by query, mode and octree depth, and the commands that measure it
//! (`cargo xtask bench runtime`, `cargo xtask bench instructions`): `docs/BENCHMARKS.md`.
//!
//! # Conventions
//! Points are world-space metres in the glTF frame; results are radiance SH in irv's
//! convention (see `irv-sh`); `irradiance` convolves with the clamped cosine.

#![cfg_attr(not(feature = "std"), no_std)]

// The query's layers (descent, weights, corner kernel) are `inline(always)` only where
// debug assertions are off, i.e. in optimised builds: unoptimised, every inlined copy
// keeps its own stack slots (megabyte frames that overflow a thread's stack), and forced
// inlining makes the tests' unoptimised builds very slow to compile.

extern crate alloc;

mod batch;
mod blend;
mod cursor;
mod error;
mod hermite;
mod kernel;
mod locate;
mod mode;
mod object;
mod path;
mod prefetch;
pub mod prt;
mod query;
mod set;
#[cfg(all(feature = "std", target_arch = "x86_64"))]
mod simd;
mod stencil;
mod volume;

pub use blend::VolumeBlend;
pub use cursor::Cursor;
pub use error::RuntimeError;
pub use locate::Leaf;
pub use query::Fallback;
pub use set::{TileRequest, VolumeSet};
pub use volume::Volume;

/// The same queries in WGSL, for wgpu engines: `irv_sample_l2`, `irv_irradiance`,
/// `irv_object_irradiance` and the bindings of group 0, documented at the top of the
/// source (`shaders/irv_sample.wgsl` in the repository). Modes are numbered by
/// [`Mode::wgsl_index`]; `irv-render`'s agreement test holds the two to this crate's
/// results.
pub const WGSL: &str = include_str!("../shaders/irv_sample.wgsl");
pub use mode::Mode;
pub use object::{ObjectConstants, ObjectLighting};
pub use path::PathLighting;
pub use prt::{PrtConstants, PrtLighting, PrtObject};
pub use stencil::{MAX_LINKS, MAX_STENCIL, Stencil, StencilOf};
