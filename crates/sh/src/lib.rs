//! Spherical-harmonic math for irradiance volumes.
//!
//! `irv-sh` is the numeric foundation of irv and usable on its own: the real SH basis for
//! any band count, RGB coefficient vectors, projection of environment maps and samples,
//! convolution with the clamped cosine (irradiance), windowing against ringing, rotation,
//! zonal harmonics, Valve's ambient cube, and saturating half-float packing.
//!
//! # Conventions
//! - **Basis**: real, orthonormal (`∫ Y_i Y_j dω = δ_ij` over the unit sphere), *without*
//!   the Condon–Shortley phase: `Y_1^{-1} = c y`, `Y_1^0 = c z`, `Y_1^1 = c x` with
//!   `c = √(3/4π)`. For `m > 0`, `Y_l^m = √2 K_l^m P_l^m(z) Re (x+iy)^m / sin^m θ`
//!   and `Y_l^{-m}` uses `Im`, where `P_l^m` carries no `(-1)^m` factor.
//! - **Index order**: coefficient `i = l(l+1) + m` ([`basis::index`]); an expansion with
//!   `B` bands (`l < B`) has `B²` coefficients. "L2" means bands `l <= 2` (9 coefficients).
//! - **Frame**: directions are unit vectors in the glTF frame (right-handed, +Y up, -Z
//!   forward). The polynomials are Cartesian, so the zonal (`m = 0`) axis is +Z; nothing
//!   depends on which axis is "up" except the image layouts in [`project`].
//! - **Quantities**: expansions hold *radiance* unless a name says irradiance;
//!   [`ShRgb::irradiance`] returns `E(n) = ∫ L(ω) max(0, n·ω) dω`, and a Lambertian
//!   surface of albedo ρ reflects `ρ E / π`. Colour channels are the lanes of a
//!   [`glam::Vec3`] (r, g, b).
//! - **Other tools**: [`Convention`] converts to and from DirectXMath / D3DX and
//!   Ramamoorthi–Hanrahan coefficients; [`rotate::reflect`] changes handedness.
//!
//! # Accuracy
//! Bands `l <= 4` evaluate closed-form polynomials; higher bands use the fully normalised
//! associated-Legendre recurrence. Against an mpmath reference (`tests/data`), the f32
//! basis stays within 1e-5 (relative to the band's peak value) up to `l = 40` and the f64
//! basis within 1e-12 up to `l = 100`.
//!
//! # Features
//! - `std` (default): std math and the file loaders' error variants. Without it the crate
//!   is `no_std` (math through `libm`).
//! - `libm`: math for `no_std` builds (which need `std` or `libm`).
//! - `alloc` (default, implied by `std`): run-time band counts ([`ShRgbVec`],
//!   [`ShRotator`], [`ShAccumulator`], [`window::auto_window`]).
//! - `image` (default): loaders for `.hdr`, `.exr`, PNG face images, DDS and KTX2 cube
//!   maps ([`env`](mod@env)).
//!
//! # Speed
//! Fixed-band functions ([`basis::eval_basis_fixed`], [`rotate::rotate_l2`], [`ShRotationL2`]) are
//! the fast paths; run-time band counts allocate once and reuse ([`ShRotator`] with
//! prepared band matrices for many expansions, [`ShRotator::rotate_direct`] for one).
//! What each costs: `cargo xtask bench sh`, tabled in `docs/BENCHMARKS.md`.

#![cfg_attr(not(feature = "std"), no_std)]

#[cfg(not(any(feature = "std", feature = "libm")))]
compile_error!("irv-sh needs the `std` feature or, for no_std builds, the `libm` feature");

#[cfg(feature = "alloc")]
extern crate alloc;

pub mod ambient_cube;
pub mod basis;
mod coeffs;
pub mod convention;
pub mod convolve;
#[cfg(feature = "image")]
pub mod env;
mod error;
pub mod half;
mod math;
pub mod project;
#[cfg(feature = "alloc")]
pub mod quadrature;
pub mod rotate;
pub mod window;
pub mod zonal;

pub use ambient_cube::AmbientCube;
#[cfg(feature = "alloc")]
pub use coeffs::ShRgbVec;
pub use coeffs::{
    DShRgb, ShRgb, ShRgbL0, ShRgbL1, ShRgbL2, ShRgbL3, ShRgbL4, ShRgbL5, ShRgbL6, ShRgbL7, ShRgbL8,
};
pub use convention::Convention;
pub use convolve::IrradianceConstants;
pub use error::ShError;
#[cfg(feature = "alloc")]
pub use project::ShAccumulator;
pub use rotate::ShRotationL2;
#[cfg(feature = "alloc")]
pub use rotate::ShRotator;
pub use window::Window;

/// Re-exported so users need not name a matching glam version.
pub use glam;
