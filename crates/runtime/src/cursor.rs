//! [`Cursor`]: an object's last leaf and its direct-path verdict, so that while the
//! object stays inside, a query skips the descent.

use irv_format::layout::{NO_CHILD, Node};
use irv_sh::ShRgb;
use irv_sh::glam::Vec3;

use crate::Mode;
#[cfg(all(feature = "std", target_arch = "x86_64"))]
use crate::kernel::Avx2;
use crate::kernel::{Kernel, Portable};
use crate::locate::{Leaf, LeafCell};
use crate::volume::Volume;

/// The leaf of an object's last query: [`Volume::sample_at_cursor`] reuses it while the
/// object stays inside, skipping the octree descent (a walking character stays in one
/// leaf for many frames). One per object; `Cursor::default()` starts empty. A cursor
/// belongs to one volume: using it with another is safe (it is checked) but useless.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Cursor {
    pub(crate) leaf: Option<CursorLeaf>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct CursorLeaf {
    pub(crate) cell: LeafCell,
    /// The leaf takes the direct path (`Volume::direct`), kept so that a step inside it
    /// does not look the bit up again (a measurable share of a cursor step).
    pub(crate) direct: bool,
    /// Which volume the leaf belongs to ([`Volume`]'s identity).
    pub(crate) volume: usize,
}

impl<'a> Volume<'a> {
    /// [`sample`](Self::sample) through a per-object [`Cursor`]: while `p` stays in the
    /// leaf of the cursor's last query, the descent is skipped. The result equals
    /// `sample(p, mode)` (bit for bit away from cell faces; on a face the two sides'
    /// values agree to rounding, as the modes are continuous).
    #[inline]
    pub fn sample_at_cursor<const N: usize>(
        &self,
        cursor: &mut Cursor,
        p: Vec3,
        mode: Mode,
    ) -> ShRgb<N> {
        let mut out = ShRgb::<N>::ZERO;
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        if let Some(avx2) = self.avx2() {
            // SAFETY: an `Avx2` exists only where the CPU has the features enabled.
            unsafe {
                self.sample_at_cursor_fused::<N>(avx2, cursor, p.x, p.y, p.z, mode, &mut out)
            };
            return out;
        }
        self.sample_at_cursor_portable::<N>(cursor, p, mode, &mut out);
        out
    }

    /// [`sample_at_cursor`](Self::sample_at_cursor) with the portable kernel, out of
    /// line as `Volume::sample_portable` is.
    #[cfg_attr(all(feature = "std", target_arch = "x86_64"), inline(never))]
    pub(crate) fn sample_at_cursor_portable<const N: usize>(
        &self,
        cursor: &mut Cursor,
        p: Vec3,
        mode: Mode,
        out: &mut ShRgb<N>,
    ) {
        self.sample_at_cursor_impl::<_, N>(Portable, cursor, p, mode, out)
    }

    /// [`sample_at_cursor`](Self::sample_at_cursor) compiled for AVX2 + FMA + F16C + POPCNT,
    /// the point in registers as in `Volume::sample_fused`.
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    #[target_feature(enable = "avx2,fma,f16c,popcnt")]
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn sample_at_cursor_fused<const N: usize>(
        &self,
        avx2: Avx2,
        cursor: &mut Cursor,
        x: f32,
        y: f32,
        z: f32,
        mode: Mode,
        out: &mut ShRgb<N>,
    ) {
        self.sample_at_cursor_impl::<_, N>(avx2, cursor, Vec3::new(x, y, z), mode, out)
    }

    #[cfg_attr(not(debug_assertions), inline(always))]
    #[cfg_attr(debug_assertions, inline)]
    pub(crate) fn sample_at_cursor_impl<K: Kernel, const N: usize>(
        &self,
        kernel: K,
        cursor: &mut Cursor,
        p: Vec3,
        mode: Mode,
        out: &mut ShRgb<N>,
    ) {
        if let Some((leaf, node, direct)) = self.cursor_leaf(cursor, p) {
            return self.sample_leaf_into(kernel, &leaf, node, direct, p, mode, out);
        }
        let leaf = self.locate(p);
        let node = &self.file.nodes()[leaf.node as usize];
        let direct = self.direct(leaf.node);
        cursor.leaf = Some(CursorLeaf {
            cell: self.leaf_cell(&leaf, node),
            direct,
            volume: self.id,
        });
        self.sample_leaf_into(kernel, &leaf, node, direct, p, mode, out)
    }

    /// The cursor's leaf with `p`'s position in it, its node and whether it takes the
    /// direct path, if `p` is still inside.
    #[inline(always)]
    pub(crate) fn cursor_leaf(&self, cursor: &Cursor, p: Vec3) -> Option<(Leaf, &'a Node, bool)> {
        // The volume's identity, and a bounds check so that even a forged cursor never
        // indexes out of range.
        let c = cursor.leaf?;
        let node = self.file.nodes().get(c.cell.node as usize)?;
        if c.volume != self.id || node.first_child != NO_CHILD {
            return None;
        }
        Some((self.within(&c.cell, p)?, node, c.direct))
    }
}
