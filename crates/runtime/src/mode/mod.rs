//! The interpolation modes: one file each, registered in the [`modes!`] list below,
//! which makes [`Mode`] and everything that dispatches on it.
//!
//! A mode's file holds an [`Interpolation`]: its name and WGSL number, how it turns the
//! base stencil (trilinear weights corrected by the links, over the samples that may
//! contribute) into its own weights, and, if it has one, its direct path for leaves
//! whose eight corners are all usable. Adding a mode is its file, its line in
//! [`modes!`], and its branch in `shaders/irv_sample.wgsl` (`irv-render`'s agreement
//! test runs every mode of [`Mode::ALL`] on the GPU and fails until the shader has
//! it). The CLI and the renderer take modes from here and have no list of their own.

mod idw;
mod nearest;
mod taylor;
mod tricubic;
mod trilinear;

use core::fmt;
use core::ops::Range;
use core::str::FromStr;

use irv_format::layout::Node;
use irv_sh::ShRgb;
use irv_sh::glam::Vec3;

use crate::RuntimeError;
use crate::kernel::Kernel;
use crate::locate::{Block, Leaf};
use crate::stencil::{Inputs, Lanes, StencilOf};
use crate::volume::Volume;

/// Where a stencil is finished: the point and its leaf.
pub(crate) struct At<'v, 'a> {
    /// The file the weights read (positions, gradients).
    pub(crate) inputs: &'v Inputs<'a>,
    /// The leaf's node.
    pub(crate) node: &'v Node,
    /// The point in the leaf, each component in `[0, 1]`.
    pub(crate) local: Vec3,
    /// The leaf's size.
    pub(crate) size: Vec3,
    /// The point, clamped to the bounds.
    pub(crate) p: Vec3,
    /// Every sample of the base stencil contributes (none was dropped).
    pub(crate) all_valid: bool,
    /// The least visibility of a corner from the point (1 where the leaf has no
    /// visibility lattice).
    pub(crate) least_visible: f32,
}

/// What one interpolation mode is and does.
pub(crate) trait Interpolation {
    /// Its name in [`Mode::name`].
    const NAME: &'static str;
    /// Its number in `shaders/irv_sample.wgsl`.
    const WGSL_INDEX: u32;
    /// Whether it reads the samples' gradients (a batch prefetches them).
    const USES_GRADIENTS: bool;
    /// Whether [`direct`](Self::direct) blends direct leaves' points.
    const DIRECT: bool = false;
    /// Whether [`direct_lanes`](Self::direct_lanes) blends batch points lane by lane.
    const LANES: bool = false;

    /// Turns a base stencil with some weight into this mode's.
    fn finish<const C: usize>(s: &mut StencilOf<C>, at: &At<'_, '_>);

    /// The direct path: `p` in `leaf`, a direct leaf (`Volume::direct`), blended into
    /// `out` without a stencil; `false` where this mode has none (the point then goes
    /// through [`finish`](Self::finish)).
    #[inline(always)]
    fn direct<K: Kernel, const N: usize>(
        _volume: &Volume<'_>,
        _kernel: K,
        _leaf: &Leaf,
        _node: &Node,
        _p: Vec3,
        _out: &mut ShRgb<N>,
    ) -> bool {
        false
    }

    /// The direct path for a batch's `points` of `block` in the direct leaf `node`,
    /// their local coordinates lane by lane, into `out[j]`; `false` where this mode has
    /// none (each point then takes [`direct`](Self::direct)).
    #[inline(always)]
    fn direct_lanes<K: Kernel, const N: usize>(
        _volume: &Volume<'_>,
        _kernel: K,
        _node: &Node,
        _local: &Lanes<3>,
        _points: Range<usize>,
        _block: Block<'_>,
        _out: &mut [ShRgb<N>],
    ) -> bool {
        false
    }
}

/// The registered modes: `Variant => its Interpolation`, with the variant's docs. Makes
/// [`Mode`], [`Mode::ALL`] (in this order), [`Mode::NAMES`] and the dispatches.
macro_rules! modes {
    ($($(#[$attr:meta])* $variant:ident => $rule:ty,)*) => {
        /// How samples are combined at a point.
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
        #[non_exhaustive]
        pub enum Mode {
            $($(#[$attr])* $variant,)*
        }

        impl Mode {
            /// Every mode, in the order of their [`name`](Self::name)s in `irv query --mode`.
            pub const ALL: [Mode; [$(stringify!($variant)),*].len()] = [$(Mode::$variant),*];

            /// Every mode's [`name`](Self::name), in [`ALL`](Self::ALL)'s order.
            pub const NAMES: [&'static str; Mode::ALL.len()] =
                [$(<$rule as Interpolation>::NAME),*];

            /// The mode's short name (`nearest`, `trilinear`, `idw`, `taylor`,
            /// `tricubic`): what [`FromStr`] reads and [`Display`](fmt::Display) writes.
            pub fn name(self) -> &'static str {
                match self {
                    $(Mode::$variant => <$rule as Interpolation>::NAME,)*
                }
            }

            /// The mode's number in `shaders/irv_sample.wgsl` (its `IRV_MODE_*`
            /// constants; a test reads them from the shader).
            pub fn wgsl_index(self) -> u32 {
                match self {
                    $(Mode::$variant => <$rule as Interpolation>::WGSL_INDEX,)*
                }
            }

            /// Whether queries read the samples' gradients.
            #[inline(always)]
            pub(crate) fn uses_gradients(self) -> bool {
                match self {
                    $(Mode::$variant => <$rule as Interpolation>::USES_GRADIENTS,)*
                }
            }

            /// Whether batches blend direct leaves' points lane by lane.
            #[inline(always)]
            pub(crate) fn blends_lanes(self) -> bool {
                match self {
                    $(Mode::$variant => <$rule as Interpolation>::LANES,)*
                }
            }

            /// [`Interpolation::finish`].
            pub(crate) fn finish<const C: usize>(self, s: &mut StencilOf<C>, at: &At<'_, '_>) {
                match self {
                    $(Mode::$variant => <$rule as Interpolation>::finish(s, at),)*
                }
            }

            /// [`Interpolation::direct`]. A chain of compares over the modes that have
            /// a direct path rather than a `match`, which compiles to a jump table: its
            /// indirect branch costs the hot path more than the compares do.
            #[cfg_attr(not(debug_assertions), inline(always))]
            #[cfg_attr(debug_assertions, inline)]
            pub(crate) fn direct<K: Kernel, const N: usize>(
                self,
                volume: &Volume<'_>,
                kernel: K,
                leaf: &Leaf,
                node: &Node,
                p: Vec3,
                out: &mut ShRgb<N>,
            ) -> bool {
                $(if <$rule as Interpolation>::DIRECT && self == Mode::$variant {
                    return <$rule as Interpolation>::direct(volume, kernel, leaf, node, p, out);
                })*
                false
            }

            /// [`Interpolation::direct_lanes`], by compares as in [`direct`](Self::direct).
            #[cfg_attr(not(debug_assertions), inline(always))]
            #[cfg_attr(debug_assertions, inline)]
            #[allow(clippy::too_many_arguments)]
            pub(crate) fn direct_lanes<K: Kernel, const N: usize>(
                self,
                volume: &Volume<'_>,
                kernel: K,
                node: &Node,
                local: &Lanes<3>,
                points: Range<usize>,
                block: Block<'_>,
                out: &mut [ShRgb<N>],
            ) -> bool {
                $(if <$rule as Interpolation>::LANES && self == Mode::$variant {
                    return <$rule as Interpolation>::direct_lanes(
                        volume, kernel, node, local, points, block, out,
                    );
                })*
                false
            }
        }
    };
}

modes! {
    /// The nearest of the samples the point is interpolated from (piecewise constant,
    /// so it jumps between cells by design).
    Nearest => nearest::Nearest,
    /// Trilinear interpolation of the leaf's eight corners (seven lerps), corrected by the
    /// samples finer neighbours put on its faces and edges.
    #[default]
    Trilinear => trilinear::Trilinear,
    /// The samples weighted by inverse squared distance, windowed by their trilinear
    /// weight so the result is continuous (plain Shepard weighting over a cell's corners
    /// jumps at every face).
    InverseDistance => idw::InverseDistance,
    /// Trilinear, with each sample first extrapolated to the point by its stored gradient
    /// (first-order Taylor); samples without gradients are used as they are.
    Taylor => taylor::Taylor,
    /// Tricubic Hermite from the corners' values and gradients (the secant along an edge
    /// where a corner has none), blended to [`Mode::Taylor`] towards level junctions so it
    /// stays continuous. Exact for cubics along the axes away from level changes.
    Tricubic => tricubic::Tricubic,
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
