//! Run-time queries of baked irradiance volumes: what games embed.
//!
//! [`Volume`] wraps a validated `.irv` file in place (zero-copy), descends its octree to
//! the leaf holding a point and interpolates the leaf's corner samples. It is `no_std` +
//! `alloc` capable, `Send + Sync`, and allocates nothing per query.
//!
//! Status (issue 4, in progress): point location, nearest / trilinear / inverse-distance
//! / Taylor-extrapolated trilinear sampling, clamping and a fallback outside the bounds,
//! and exclusion of invalid samples. Not yet: crack-free interpolation across levels via
//! the face/edge links, tricubic Hermite, `ObjectLighting`, the batch API and the WGSL
//! module. `irv query` samples files from the command line.
//!
//! # Conventions
//! Points are world-space metres in the glTF frame; results are radiance SH in irv's
//! convention (see `irv-sh`); `irradiance` convolves with the clamped cosine.

#![cfg_attr(not(feature = "std"), no_std)]

use core::fmt;

use irv_format::layout::{NO_CHILD, validity};
use irv_sh::ShRgb;
use irv_sh::glam::{Vec3, Vec3A};

/// How samples are combined at a point.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
#[non_exhaustive]
pub enum Mode {
    /// The leaf corner nearest to the point.
    Nearest,
    /// Trilinear interpolation of the leaf's eight corners (seven lerps).
    #[default]
    Trilinear,
    /// Corners weighted by inverse squared distance from the point to each sample.
    InverseDistance,
    /// Trilinear, with each corner first extrapolated to the point by its stored gradient
    /// (first-order Taylor); corners without gradients are used as they are.
    Taylor,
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

/// The samples a point is interpolated from (see [`Volume::corner_weights`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CornerWeights {
    /// The leaf node.
    pub node: u32,
    /// Sample index at each corner, in octant order.
    pub samples: [u32; 8],
    /// Normalised weight of each corner (0 for invalid samples).
    pub weights: [f32; 8],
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

    /// The samples `p` is interpolated from and their weights under `mode`: the leaf's
    /// eight corners, with invalid samples at weight 0 and the rest normalised to sum to 1
    /// (all zero when no corner is valid). What [`sample`](Self::sample) blends; also
    /// useful for debug views.
    pub fn corner_weights(&self, p: Vec3, mode: Mode) -> CornerWeights {
        let leaf = self.locate(p);
        let node = &self.file.nodes()[leaf.node as usize];
        let p = p.clamp(self.min, self.max);
        let positions = self.file.positions();
        let flags = self.file.validity();
        let t = leaf.local;
        let mut weights = [0.0f32; 8];
        for (k, w) in weights.iter_mut().enumerate() {
            let pick = |bit: usize, a: usize| {
                if k & (1 << bit) != 0 {
                    t[a]
                } else {
                    1.0 - t[a]
                }
            };
            *w = pick(0, 0) * pick(1, 1) * pick(2, 2);
        }
        match mode {
            Mode::Nearest => {
                let best = (0..8).fold(0, |b, k| if weights[k] > weights[b] { k } else { b });
                weights = [0.0; 8];
                weights[best] = 1.0;
            }
            Mode::InverseDistance => {
                for k in 0..8 {
                    let d2 = (Vec3::from_array(positions[node.corners[k] as usize]) - p)
                        .length_squared();
                    if d2 < 1e-12 {
                        weights = [0.0; 8];
                        weights[k] = 1.0;
                        break;
                    }
                    weights[k] = 1.0 / d2;
                }
            }
            Mode::Trilinear | Mode::Taylor => {}
        }
        // Invalid samples never contribute: drop them and renormalise.
        let mut total = 0.0;
        for k in 0..8 {
            if flags[node.corners[k] as usize] & validity::VALID == 0 {
                weights[k] = 0.0;
            }
            total += weights[k];
        }
        if total > 0.0 {
            for w in &mut weights {
                *w /= total;
            }
        }
        CornerWeights {
            node: leaf.node,
            samples: node.corners,
            weights,
        }
    }

    /// Radiance SH at `p` with `N` coefficients (bands beyond the file's are zero).
    /// Points outside the bounds use the boundary value.
    pub fn sample<const N: usize>(&self, p: Vec3, mode: Mode) -> ShRgb<N> {
        let cw = self.corner_weights(p, mode);
        let p = p.clamp(self.min, self.max);
        let positions = self.file.positions();
        let weights = cw.weights;
        let total: f32 = weights.iter().sum();
        let mut out = ShRgb::<N>::ZERO;
        if total <= 0.0 {
            return out;
        }
        let count = (self.file.bands() as usize).pow(2).min(N);
        // Per corner: normalised weight, its coefficients in place (f32 files), gradient
        // (Taylor) and offset to p. Then each output coefficient is accumulated over the
        // corners in a register and stored once (accumulating in `out` corner by corner
        // stalls on its own stores).
        let mut w = [0.0f32; 8];
        let mut direct: [Option<&[f32]>; 8] = [None; 8];
        let mut grad: [Option<&[f32]>; 8] = [None; 8];
        let mut offset = [Vec3::ZERO; 8];
        let mut used = 0;
        let mut corner = [0usize; 8];
        for k in 0..8 {
            if weights[k] == 0.0 {
                continue;
            }
            let s = cw.samples[k] as usize;
            w[used] = weights[k];
            corner[used] = s;
            direct[used] = self.file.coefficients_f32(s);
            if mode == Mode::Taylor {
                grad[used] = self.file.gradient(s);
                offset[used] = p - Vec3::from_array(positions[s]);
            }
            used += 1;
        }
        for i in 0..count {
            let mut acc = Vec3A::ZERO;
            for k in 0..used {
                // Corner indices were validated against the sample count.
                let mut c = match direct[k] {
                    Some(v) => Vec3A::new(v[3 * i], v[3 * i + 1], v[3 * i + 2]),
                    None => {
                        Vec3A::from_array(self.file.coefficient(corner[k], i).unwrap_or_default())
                    }
                };
                if let Some(g) = grad[k] {
                    let (g, d) = (&g[9 * i..9 * i + 9], offset[k]);
                    c += Vec3A::new(
                        g[0] * d.x + g[1] * d.y + g[2] * d.z,
                        g[3] * d.x + g[4] * d.y + g[5] * d.z,
                        g[6] * d.x + g[7] * d.y + g[8] * d.z,
                    );
                }
                acc += c * w[k];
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
