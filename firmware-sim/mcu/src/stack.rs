//! Stack high-water mark by painting: cortex-m-rt's `paint-stack` feature fills the whole
//! stack region, `_stack_end` (just above .bss) up to `_stack_start` (the end of RAM), with
//! `0xCCCC_CCCC` in the reset handler, before `main`. [`high_water`] finds the lowest word
//! that no longer holds the paint: everything above it was used at some point.
//!
//! (A word that happened to be written with the paint value itself would read as unused;
//! the mark is exact to within such words at the very bottom of the used region.)
#![allow(unsafe_code)]

use cortex_m_rt::STACK_PAINT_VALUE;

extern "C" {
    /// Lowest stack address (end of statically allocated RAM), from cortex-m-rt's `link.x`.
    static _stack_end: u32;
    /// Initial stack pointer (end of RAM), from cortex-m-rt's `link.x`.
    static _stack_start: u32;
}

/// The stack region and how deep it was used.
#[derive(Clone, Copy, Debug)]
pub struct StackUsage {
    /// Initial stack pointer (top, exclusive).
    pub top: usize,
    /// Lowest address of the region.
    pub bottom: usize,
    /// Lowest address that was written (`top` if none was).
    pub deepest: usize,
}

impl StackUsage {
    /// Bytes of stack used at the deepest point.
    pub fn used(&self) -> usize {
        self.top.saturating_sub(self.deepest)
    }

    /// Size of the whole stack region.
    pub fn size(&self) -> usize {
        self.top.saturating_sub(self.bottom)
    }
}

/// Scans the painted region from the bottom up.
pub fn high_water() -> StackUsage {
    let bottom = core::ptr::addr_of!(_stack_end) as usize;
    let top = core::ptr::addr_of!(_stack_start) as usize;
    let mut p = bottom;
    while p < top {
        // SAFETY: `p` is word-aligned (both symbols are) and inside RAM below the stack top;
        // reading it races with nothing (single core, no interrupts enabled).
        let v = unsafe { core::ptr::read_volatile(p as *const u32) };
        if v != STACK_PAINT_VALUE {
            break;
        }
        p += 4;
    }
    StackUsage {
        top,
        bottom,
        deepest: p,
    }
}
