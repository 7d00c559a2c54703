//! The interpolation modes: what each is, its name and its number in the WGSL module.
//!
//! A new mode is a variant here (with its arm in [`Mode::name`] and
//! [`Mode::wgsl_index`] and its place in [`Mode::ALL`]), its weights in the stencil
//! (`stencil.rs`), its branch in `shaders/irv_sample.wgsl`, and an agreement case in
//! `irv-render`'s `tests/wgsl_agreement.rs`. The CLI and the renderer take modes from
//! here (names, parsing, shader numbers) and have no list of their own.

use core::fmt;
use core::str::FromStr;

use crate::RuntimeError;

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

impl Mode {
    /// Every mode, in the order of their [`name`](Self::name)s in `irv query --mode`.
    pub const ALL: [Mode; 5] = [
        Mode::Nearest,
        Mode::Trilinear,
        Mode::InverseDistance,
        Mode::Taylor,
        Mode::Tricubic,
    ];

    /// Every mode's [`name`](Self::name), in [`ALL`](Self::ALL)'s order.
    pub const NAMES: [&'static str; 5] = ["nearest", "trilinear", "idw", "taylor", "tricubic"];

    /// The mode's short name: `nearest`, `trilinear`, `idw`, `taylor`, `tricubic`; what
    /// [`FromStr`] reads and [`Display`](fmt::Display) writes.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Nearest => "nearest",
            Mode::Trilinear => "trilinear",
            Mode::InverseDistance => "idw",
            Mode::Taylor => "taylor",
            Mode::Tricubic => "tricubic",
        }
    }

    /// The mode's number in `shaders/irv_sample.wgsl` (its `IRV_MODE_*` constants; a test
    /// reads them from the shader).
    pub fn wgsl_index(self) -> u32 {
        match self {
            Mode::Nearest => 0,
            Mode::Trilinear => 1,
            Mode::InverseDistance => 2,
            Mode::Taylor => 3,
            Mode::Tricubic => 4,
        }
    }
}

impl fmt::Display for Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Mode {
    type Err = RuntimeError;

    /// A mode by its [`name`](Mode::name); anything else is
    /// [`RuntimeError::UnknownMode`].
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Mode::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| RuntimeError::UnknownMode {
                name: s.into(),
                known: &Mode::NAMES,
            })
    }
}
