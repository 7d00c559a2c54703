//! Prefetching the data a coming query reads: a leaf's node, corners and coefficients,
//! and the root nodes of points ahead (a hint only; never a read).

use irv_format::layout::Node;
use irv_sh::glam::Vec3;

use crate::stencil::LANES;
use crate::volume::Volume;

/// Prefetches every cache line of `data` into L1 (no-op off x86-64).
#[inline(always)]
pub(crate) fn prefetch_slice<T>(data: &[T]) {
    prefetch_bytes(data.as_ptr().cast::<u8>(), core::mem::size_of_val(data));
}

/// Prefetches the cache lines of `bytes` bytes from `start`, which need not be a valid
/// address (a prefetch never faults: the callers compute addresses of validated samples
/// without bounds checks).
#[inline(always)]
pub(crate) fn prefetch_bytes(start: *const u8, bytes: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        use core::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        let start = start.cast::<i8>();
        let mut offset = 0;
        while offset < bytes {
            // SAFETY: a prefetch is a hint that never faults and reads nothing
            // architecturally, whatever the address. SSE is part of the x86-64 baseline.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(start.wrapping_add(offset)) };
            offset += 64;
        }
        if bytes > 0 {
            // The last line, when the range does not start on a line boundary.
            // SAFETY: as above.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(start.wrapping_add(bytes - 1)) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (start, bytes);
}

impl<'a> Volume<'a> {
    /// Asks for the root nodes of the batch's points from `start` (a block, or what is
    /// left), where [`locate`](Self::locate)'s descent starts, without reading a node.
    #[inline(always)]
    pub(crate) fn prefetch_roots(&self, x: &[f32], y: &[f32], z: &[f32], start: usize) {
        let end = (start + LANES).min(x.len()).min(y.len()).min(z.len());
        let nodes = self.file.nodes().as_ptr().cast::<u8>();
        let size = core::mem::size_of::<Node>();
        for i in start..end {
            let node = self.descent_start(Vec3::new(x[i], y[i], z[i])).root_node;
            prefetch_bytes(nodes.wrapping_add(node as usize * size), size);
        }
    }

    /// Asks for the cache lines a query in `node` will read (a hint: it never faults).
    /// The addresses come from the whole arrays and the corner index, without slicing
    /// per sample: a prefetch needs no bounds check, and slicing would cost more than
    /// the prefetches themselves.
    #[inline]
    pub(crate) fn prefetch(&self, node: u32, gradients: bool) {
        let Some(n) = self.file.nodes().get(node as usize) else {
            return;
        };
        let count = self.coefficient_count;
        let values = match (self.coefficients_f32, self.coefficients_f16) {
            (Some(v), _) => Some((v.as_ptr().cast::<u8>(), 3 * count * 4)),
            (None, Some(h)) => Some((h.as_ptr().cast::<u8>(), 3 * count * 2)),
            (None, None) => None,
        };
        // A direct leaf's queries never read its corners' validity.
        let validity = (!self.direct(node)).then(|| self.file.validity().as_ptr());
        let positions = self.file.positions().as_ptr().cast::<u8>();
        let all_gradients = self.all_gradients.map(|g| g.as_ptr().cast::<u8>());
        for &s in &n.corners {
            let s = s as usize;
            if let Some((base, per)) = values {
                prefetch_bytes(base.wrapping_add(s * per), per);
            }
            if let Some(validity) = validity {
                prefetch_bytes(validity.wrapping_add(s), 1);
            }
            if gradients {
                match all_gradients {
                    Some(g) => prefetch_bytes(g.wrapping_add(s * 9 * count * 4), 9 * count * 4),
                    None => {
                        if let Some(g) = self.file.gradient(s) {
                            prefetch_slice(g);
                        }
                    }
                }
                let position = core::mem::size_of::<[f32; 3]>();
                prefetch_bytes(positions.wrapping_add(s * position), position);
            }
        }
    }
}
