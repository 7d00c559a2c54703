//! The owned, in-memory volume: what a baker fills in and [`crate::to_bytes`] writes.

use alloc::collections::BTreeMap;
use alloc::string::String;
use alloc::vec::Vec;

use serde::{Deserialize, Serialize};

use crate::encoding::Coefficients;
use crate::layout::{Link, Node};

/// A complete volume.
#[derive(Clone, Debug, PartialEq)]
pub struct VolumeData {
    /// World-space minimum corner (metres, glTF frame).
    pub bounds_min: [f32; 3],
    /// World-space maximum corner.
    pub bounds_max: [f32; 3],
    /// Root cells per axis.
    pub root_dims: [u32; 3],
    /// Shallowest leaf level.
    pub min_level: u8,
    /// Deepest level.
    pub max_level: u8,
    /// SH bands per sample.
    pub bands: u8,
    /// Octree nodes: the `root_dims` product of root cells first (x fastest), children after
    /// their parents in groups of 8.
    pub nodes: Vec<Node>,
    /// Face/edge links the nodes refer to.
    pub links: Vec<Link>,
    /// Sample positions.
    pub positions: Vec<[f32; 3]>,
    /// Radiance SH of every sample (irv convention), encoded.
    pub coefficients: Coefficients,
    /// Sparse translational gradients.
    pub gradients: Option<Gradients>,
    /// One [`crate::layout::validity`] flag byte per sample.
    pub validity: Vec<u8>,
    /// Bake settings and provenance.
    pub metadata: Metadata,
    /// Samples along an animation path.
    pub path: Option<PathSamples>,
    /// Which corners each part of a leaf sees, for the leaves that need it.
    pub visibility: Option<Visibility>,
}

/// Per leaf that contains geometry: a lattice of `(side + 1)³` points over the leaf
/// (x fastest, the leaf's min corner first, its max corner last), each a byte whose bit
/// `k` says the point sees corner `k` (the segment to the corner sample's position
/// crosses no surface). The runtime interpolates the bits trilinearly and scales each
/// corner's weight by the result; leaves not listed see every corner everywhere.
#[derive(Clone, Debug, PartialEq)]
pub struct Visibility {
    /// Lattice intervals per axis, 1..=[`crate::layout::MAX_VISIBILITY_SIDE`].
    pub side: u8,
    /// The leaves and their lattices, each `(side + 1)³` bytes, nodes distinct.
    pub leaves: Vec<(u32, Vec<u8>)>,
}

/// Gradients of the samples that need them.
#[derive(Clone, Debug, PartialEq)]
pub struct Gradients {
    /// Indices of the samples that carry gradients, strictly increasing.
    pub samples: Vec<u32>,
    /// Per listed sample, `9 · bands²` floats: one block per axis (x, y, z) laid out like
    /// the coefficients, so `∂/∂a` of coefficient `i`, channel `c` (per metre) is at
    /// `(a · bands² + i) · 3 + c`.
    pub values: Vec<f32>,
}

/// Lighting sampled along an animation path, parameterised by time (the talk's
/// *Ruby: Dangerous Curves* stored its characters' lighting this way).
#[derive(Clone, Debug, PartialEq)]
pub struct PathSamples {
    /// SH bands per sample.
    pub bands: u32,
    /// Sample times in seconds, strictly increasing.
    pub times: Vec<f32>,
    /// Position on the path at each time.
    pub positions: Vec<[f32; 3]>,
    /// `times.len() · bands² · 3` radiance coefficients (f32).
    pub coefficients: Vec<f32>,
    /// Optional gradients for offsets from the path, laid out as in [`Gradients::values`].
    pub gradients: Option<Vec<f32>>,
}

/// A light a volume leaves to the renderer ([`Metadata::runtime_lights`]), in the
/// scene's units (lux for a directional light's illuminance).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
#[non_exhaustive]
pub enum RuntimeLight {
    /// A sun: parallel light of `illuminance` (RGB) on a surface facing it, travelling
    /// along the unit `direction`.
    Directional {
        /// Unit direction the light travels (from the light into the scene).
        direction: [f32; 3],
        /// Illuminance on a surface facing the light, per channel.
        illuminance: [f32; 3],
    },
}

/// Bake provenance, stored as JSON.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct Metadata {
    /// What wrote the file, e.g. `irv 0.1.0`.
    pub generator: String,
    /// Hash of the scene inputs (hex), so a stale bake can be detected.
    pub scene_hash: String,
    /// Bake settings by name (sorted, so the bytes are deterministic).
    #[serde(default)]
    pub settings: BTreeMap<String, serde_json::Value>,
    /// Lights whose direct light the volume leaves out, for the renderer to draw with its
    /// own shadows (their bounced light is in the samples).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub runtime_lights: Vec<RuntimeLight>,
    /// Fields written by newer versions, kept so a rewrite preserves them.
    #[serde(flatten)]
    pub extra: BTreeMap<String, serde_json::Value>,
}
