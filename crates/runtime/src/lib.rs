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
//! Status (issue 4, in progress): not yet `ObjectLighting`, the batch API and the WGSL
//! module. `irv query` samples files from the command line.
//!
//! # Conventions
//! Points are world-space metres in the glTF frame; results are radiance SH in irv's
//! convention (see `irv-sh`); `irradiance` convolves with the clamped cosine.

#![cfg_attr(not(feature = "std"), no_std)]

use core::fmt;

mod hermite;
mod stencil;

pub use stencil::{MAX_LINKS, MAX_STENCIL, Stencil, StencilOf};

use irv_format::layout::NO_CHILD;
use irv_sh::ShRgb;
use irv_sh::glam::{Vec3, Vec3A};

/// How samples are combined at a point.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
#[non_exhaustive]
pub enum Mode {
    /// The nearest of the samples the point is interpolated from (piecewise constant,
    /// so it jumps between cells by design).
    Nearest,
    /// Trilinear interpolation of the leaf's eight corners (seven lerps), corrected by the
    /// samples finer neighbours put on its faces and edges.
    #[default]
    Trilinear,
    /// The samples weighted by inverse squared distance, windowed by their trilinear
    /// weight so the result is continuous (plain Shepard weighting over a cell's corners
    /// jumps at every face).
    InverseDistance,
    /// Trilinear, with each sample first extrapolated to the point by its stored gradient
    /// (first-order Taylor); samples without gradients are used as they are.
    Taylor,
    /// Tricubic Hermite from the corners' values and gradients (the secant along an edge
    /// where a corner has none), blended to [`Mode::Taylor`] towards level junctions so it
    /// stays continuous. Exact for cubics along the axes away from level changes.
    Tricubic,
}

/// Errors of the runtime crate.
#[derive(Debug)]
#[non_exhaustive]
pub enum RuntimeError {
    /// The file is not a valid volume.
    Format(irv_format::FormatError),
}

impl fmt::Display for RuntimeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RuntimeError::Format(e) => write!(f, "invalid volume file: {e}"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for RuntimeError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            RuntimeError::Format(e) => Some(e),
        }
    }
}

/// The leaf cell holding a point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Leaf {
    /// Node index in the octree.
    pub node: u32,
    /// World-space minimum corner of the cell.
    pub min: Vec3,
    /// Cell size.
    pub size: Vec3,
    /// Position of the (clamped) point inside the cell, each component in [0, 1].
    pub local: Vec3,
}

/// Radiance used outside the volume's bounds, blended in over a distance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fallback<const N: usize> {
    /// The lighting far outside, e.g. the sky's SH.
    pub sh: ShRgb<N>,
    /// Distance outside the bounds (metres) over which the clamped boundary sample blends
    /// linearly into `sh`; at the boundary the volume's value is used unchanged.
    pub blend_distance: f32,
}

/// A validated volume, read in place.
#[derive(Clone, Debug)]
pub struct Volume<'a> {
    file: irv_format::Volume<'a>,
    min: Vec3,
    max: Vec3,
    root_cell: Vec3,
    dims: [u32; 3],
}

const _: () = {
    const fn send_sync<T: Send + Sync>() {}
    send_sync::<Volume<'static>>();
};

impl<'a> Volume<'a> {
    /// Validates `bytes` (16-byte aligned; see `irv_format::AlignedBytes`) and wraps them.
    pub fn from_bytes(bytes: &'a [u8]) -> Result<Self, RuntimeError> {
        irv_format::Volume::from_bytes(bytes)
            .map(Self::new)
            .map_err(RuntimeError::Format)
    }

    /// Wraps an already validated file.
    pub fn new(file: irv_format::Volume<'a>) -> Self {
        let r = file.record();
        let min = Vec3::from_array(r.bounds_min);
        let max = Vec3::from_array(r.bounds_max);
        let dims = r.root_dims;
        let root_cell = (max - min) / Vec3::new(dims[0] as f32, dims[1] as f32, dims[2] as f32);
        Self {
            file,
            min,
            max,
            root_cell,
            dims,
        }
    }

    /// The underlying file view.
    pub fn file(&self) -> &irv_format::Volume<'a> {
        &self.file
    }

    /// World-space bounds.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        (self.min, self.max)
    }

    /// Finds the leaf holding `p` (clamped to the bounds first).
    pub fn locate(&self, p: Vec3) -> Leaf {
        let p = p.clamp(self.min, self.max);
        let g = (p - self.min) / self.root_cell;
        let idx = |a: usize| (g[a].max(0.0) as u32).min(self.dims[a] - 1);
        let (ix, iy, iz) = (idx(0), idx(1), idx(2));
        let mut node = ix + self.dims[0] * (iy + self.dims[1] * iz);
        let mut min = self.min + self.root_cell * Vec3::new(ix as f32, iy as f32, iz as f32);
        let mut size = self.root_cell;
        let nodes = self.file.nodes();
        // Depth is bounded by the validated maximum level (<= 20).
        loop {
            let n = &nodes[node as usize];
            if n.first_child == NO_CHILD {
                break;
            }
            size *= 0.5;
            let mid = min + size;
            let mut octant = 0;
            for a in 0..3 {
                if p[a] >= mid[a] {
                    octant |= 1 << a;
                    min[a] = mid[a];
                }
            }
            node = n.first_child + octant;
        }
        let local = ((p - min) / size).clamp(Vec3::ZERO, Vec3::ONE);
        Leaf {
            node,
            min,
            size,
            local,
        }
    }

    /// The samples `p` is interpolated from under `mode` and their weights: the leaf's
    /// corners and the links whose tents reach `p`. What [`sample`](Self::sample)
    /// applies; also useful for debug views.
    pub fn stencil(&self, p: Vec3, mode: Mode) -> Stencil {
        let leaf = self.locate(p);
        self.build::<MAX_STENCIL>(&leaf, p, mode)
    }

    fn build<const C: usize>(&self, leaf: &Leaf, p: Vec3, mode: Mode) -> StencilOf<C> {
        let node = &self.file.nodes()[leaf.node as usize];
        let file = &self.file;
        let has_gradient = |s: u32| file.gradient(s as usize).is_some();
        let inputs = stencil::Inputs {
            positions: file.positions(),
            validity: file.validity(),
            links: file.links(),
            has_gradient: &has_gradient,
        };
        let p = p.clamp(self.min, self.max);
        StencilOf::<C>::build(&inputs, leaf.node, node, leaf.local, leaf.size, p, mode)
    }

    /// Radiance SH at `p` with `N` coefficients (bands beyond the file's are zero).
    /// Points outside the bounds use the boundary value.
    pub fn sample<const N: usize>(&self, p: Vec3, mode: Mode) -> ShRgb<N> {
        let leaf = self.locate(p);
        // Most leaves have no links: their stencil is the eight corners.
        if self.file.nodes()[leaf.node as usize].link_count == 0 {
            self.apply(&self.build::<8>(&leaf, p, mode))
        } else {
            self.apply(&self.build::<MAX_STENCIL>(&leaf, p, mode))
        }
    }

    /// Applies a stencil: `Σ w·value + Σ g·∇value` per coefficient.
    pub fn apply<const N: usize, const C: usize>(&self, st: &StencilOf<C>) -> ShRgb<N> {
        let count = (self.file.bands() as usize).pow(2).min(N);
        // Per entry: its weights, its coefficients in place (f32 files) and gradient.
        // Then each output coefficient is accumulated over the entries in a register and
        // stored once (accumulating in `out` entry by entry stalls on its own stores).
        let mut w = [0.0f32; C];
        let mut gw = [Vec3::ZERO; C];
        let mut direct: [Option<&[f32]>; C] = [None; C];
        let mut grad: [Option<&[f32]>; C] = [None; C];
        let mut sample = [0usize; C];
        let mut used = 0;
        for j in 0..st.len.min(C) {
            let has_gw = st.gradient_weights[j] != Vec3::ZERO;
            if st.weights[j] == 0.0 && !has_gw {
                continue;
            }
            let s = st.samples[j] as usize;
            w[used] = st.weights[j];
            sample[used] = s;
            direct[used] = self.file.coefficients_f32(s);
            if has_gw {
                gw[used] = st.gradient_weights[j];
                grad[used] = self.file.gradient(s);
            }
            used += 1;
        }
        let mut out = ShRgb::<N>::ZERO;
        for i in 0..count {
            let mut acc = Vec3A::ZERO;
            for k in 0..used {
                // Sample indices were validated against the sample count.
                let c = match direct[k] {
                    Some(v) => Vec3A::new(v[3 * i], v[3 * i + 1], v[3 * i + 2]),
                    None => {
                        Vec3A::from_array(self.file.coefficient(sample[k], i).unwrap_or_default())
                    }
                };
                acc += c * w[k];
                if let Some(g) = grad[k] {
                    let (g, d) = (&g[9 * i..9 * i + 9], gw[k]);
                    acc += Vec3A::new(
                        g[0] * d.x + g[1] * d.y + g[2] * d.z,
                        g[3] * d.x + g[4] * d.y + g[5] * d.z,
                        g[6] * d.x + g[7] * d.y + g[8] * d.z,
                    );
                }
            }
            out.coeffs[i] = Vec3::from(acc);
        }
        out
    }

    /// Like [`sample`](Self::sample), blending into `fallback` outside the bounds.
    pub fn sample_with_fallback<const N: usize>(
        &self,
        p: Vec3,
        mode: Mode,
        fallback: &Fallback<N>,
    ) -> ShRgb<N> {
        let inside = self.sample::<N>(p, mode);
        let outside = (p - p.clamp(self.min, self.max)).length();
        if outside <= 0.0 {
            return inside;
        }
        let t = if fallback.blend_distance > 0.0 {
            (outside / fallback.blend_distance).min(1.0)
        } else {
            1.0
        };
        inside.lerp(&fallback.sh, t)
    }

    /// Irradiance at `p` for a surface with unit normal `n`, from L2 (or fewer) bands.
    pub fn irradiance(&self, p: Vec3, n: Vec3, mode: Mode) -> Vec3 {
        self.sample::<9>(p, mode).irradiance(n)
    }
}
