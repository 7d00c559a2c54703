//! Which box and triangle-block tests a traversal is compiled with: [`Portable`]
//! everywhere, [`Avx`] where the CPU has it. The traversals are generic over
//! [`Tests`] and instantiated once per kind inside a function compiled for its
//! instructions, so the tests inline into the loop; both give the same bits.

use super::packet::{self, PACKET, PacketRays};
use super::triangle::{BlockTest, PacketShear, Shear};
use super::wide::{self, BoxRay, WIDTH, WideNode};
use super::{BvhTriangle, LANES, TriangleBlock};

/// The box and block tests of one instruction set.
pub(crate) trait Tests: Copy {
    /// [`wide::children_portable`].
    fn children(self, ray: &BoxRay, node: &WideNode, t_max: f32) -> (u32, [f32; WIDTH]);
    /// The first `lanes` (at most [`LANES`]) triangles of `block` against the ray.
    fn block(self, shear: &Shear, block: &TriangleBlock, lanes: usize, t_max: f32) -> BlockTest;
    /// [`packet::packet_children_portable`].
    fn packet_children(
        self,
        rays: &PacketRays,
        node: &WideNode,
        t_max: &[f32; PACKET],
        active: u32,
    ) -> ([u32; WIDTH], [f32; WIDTH]);
    /// One triangle against the rays of `lanes`, each up to its `t_max`.
    fn packet_triangle(
        self,
        shears: &PacketShear,
        tri: &BvhTriangle,
        lanes: u32,
        t_max: &[f32; PACKET],
    ) -> BlockTest;
}

/// One lane at a time.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Portable;

impl Tests for Portable {
    #[inline(always)]
    fn children(self, ray: &BoxRay, node: &WideNode, t_max: f32) -> (u32, [f32; WIDTH]) {
        wide::children_portable(ray, node, t_max)
    }

    #[inline(always)]
    fn block(self, _: &Shear, _: &TriangleBlock, lanes: usize, _: f32) -> BlockTest {
        debug_assert!(lanes <= LANES);
        Shear::block_portable(lanes)
    }

    #[inline(always)]
    fn packet_children(
        self,
        rays: &PacketRays,
        node: &WideNode,
        t_max: &[f32; PACKET],
        active: u32,
    ) -> ([u32; WIDTH], [f32; WIDTH]) {
        packet::packet_children_portable(rays, node, t_max, active)
    }

    #[inline(always)]
    fn packet_triangle(
        self,
        _: &PacketShear,
        _: &BvhTriangle,
        lanes: u32,
        _: &[f32; PACKET],
    ) -> BlockTest {
        BlockTest::undecided(lanes)
    }
}

/// Eight lanes at once; only [`Avx::detect`] makes one, on a CPU with AVX. `SITE`
/// gives each traversal its own copy of the AVX tests: a function with one caller is
/// always inlined, and a test that is not inlined slows the traversal markedly.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy, Debug)]
pub(crate) struct Avx<const SITE: u8>(());

#[cfg(target_arch = "x86_64")]
impl<const SITE: u8> Avx<SITE> {
    #[inline]
    pub(crate) fn detect() -> Option<Self> {
        std::arch::is_x86_feature_detected!("avx").then_some(Self(()))
    }
}

#[cfg(target_arch = "x86_64")]
impl<const SITE: u8> Tests for Avx<SITE> {
    #[inline(always)]
    fn children(self, ray: &BoxRay, node: &WideNode, t_max: f32) -> (u32, [f32; WIDTH]) {
        // SAFETY: an `Avx` exists only where the CPU has AVX.
        unsafe { wide::children_avx::<SITE>(ray, node, t_max) }
    }

    #[inline(always)]
    fn block(self, shear: &Shear, block: &TriangleBlock, lanes: usize, t_max: f32) -> BlockTest {
        debug_assert!(lanes <= LANES);
        // SAFETY: as above.
        unsafe { shear.block_avx::<SITE>(block, lanes, t_max) }
    }

    #[inline(always)]
    fn packet_children(
        self,
        rays: &PacketRays,
        node: &WideNode,
        t_max: &[f32; PACKET],
        active: u32,
    ) -> ([u32; WIDTH], [f32; WIDTH]) {
        // SAFETY: as above.
        unsafe { packet::packet_children_avx::<SITE>(rays, node, t_max, active) }
    }

    #[inline(always)]
    fn packet_triangle(
        self,
        shears: &PacketShear,
        tri: &BvhTriangle,
        lanes: u32,
        t_max: &[f32; PACKET],
    ) -> BlockTest {
        // SAFETY: as above.
        unsafe { shears.triangle_avx::<SITE>(tri, lanes, t_max) }
    }
}
