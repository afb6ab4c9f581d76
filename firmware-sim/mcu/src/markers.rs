//! Marker functions for instruction counting under QEMU (`tools/qemu-insn-plugin`): the
//! plugin counts the guest instructions executed between an entry of a `*_begin` function and
//! the next entry of its `*_end` function, found by name with `arm-none-eabi-nm`.
//!
//! Each marker makes a distinct volatile store, so the optimiser can neither drop a call
//! (it has a side effect) nor fold two markers into one address; `#[inline(never)]` keeps
//! each a real function entry, `#[no_mangle]` its name.
#![allow(unsafe_code)]

use core::ptr::{addr_of_mut, write_volatile};

/// The last marker passed (1..=4), for a debugger.
static mut LAST_MARKER: u32 = 0;

#[inline(always)]
fn mark(v: u32) {
    // SAFETY: a plain word store to a static that only the markers touch (single core, no
    // interrupt handler uses it).
    unsafe { write_volatile(addr_of_mut!(LAST_MARKER), v) }
}

/// A policy decision starts (just before `Policy::decide`).
#[inline(never)]
#[unsafe(no_mangle)]
pub extern "C" fn decision_begin() {
    mark(1);
}

/// A policy decision ended (just after `Policy::decide` returned).
#[inline(never)]
#[unsafe(no_mangle)]
pub extern "C" fn decision_end() {
    mark(2);
}

/// A whole fleet slot starts (telemetry, decisions, shield, `end_slot`, frames).
#[inline(never)]
#[unsafe(no_mangle)]
pub extern "C" fn slot_begin() {
    mark(3);
}

/// A whole fleet slot ended.
#[inline(never)]
#[unsafe(no_mangle)]
pub extern "C" fn slot_end() {
    mark(4);
}
