//! The `defmt` global logger of the `defmt` variant: rzcobs frames over semihosting stdout.
//!
//! The image's own, rather than `defmt-semihosting`'s, because that one panics (on a
//! re-entrant acquire and on a failed write), which the panic-never release build refuses
//! to link. Here a nested acquire and a failed write drop the frame instead, and each frame
//! is buffered and sent with one `SYS_WRITE` (`FRAME_BUF` bytes at a time).
//!
//! Single core, no interrupt handler logs: the state needs no critical section, only the
//! `TAKEN` flag against nesting.
#![allow(unsafe_code)]

use core::cell::UnsafeCell;
use core::sync::atomic::{AtomicBool, Ordering};

use crate::host::{self, Handle};

/// Bytes buffered before a semihosting write (a report line's frame fits in one).
const FRAME_BUF: usize = 128;

#[defmt::global_logger]
struct Logger;

struct State {
    encoder: defmt::Encoder,
    out: Option<Handle>,
    buf: [u8; FRAME_BUF],
    len: usize,
    /// The current frame belongs to a nested acquire and is dropped.
    nested: bool,
}

struct Shared(UnsafeCell<State>);

// SAFETY: single core, and only the logger touches the state, between `acquire` and
// `release` (guarded by `TAKEN`).
unsafe impl Sync for Shared {}

static TAKEN: AtomicBool = AtomicBool::new(false);
static STATE: Shared = Shared(UnsafeCell::new(State {
    encoder: defmt::Encoder::new(),
    out: None,
    buf: [0; FRAME_BUF],
    len: 0,
    nested: false,
}));

impl State {
    fn push(&mut self, bytes: &[u8]) {
        for &b in bytes {
            if self.len == FRAME_BUF {
                self.send();
            }
            if let Some(slot) = self.buf.get_mut(self.len) {
                *slot = b;
                self.len += 1;
            }
        }
    }

    fn send(&mut self) {
        if self.out.is_none() {
            self.out = host::stdout();
        }
        if let Some(out) = self.out.as_mut() {
            out.write(self.buf.get(..self.len).unwrap_or(&[]));
        }
        self.len = 0;
    }
}

/// # Safety
/// Only between `acquire` and `release` of the one logger, on one core.
#[allow(clippy::mut_from_ref)]
unsafe fn state() -> &'static mut State {
    // SAFETY: see the function's contract.
    unsafe { &mut *STATE.0.get() }
}

// SAFETY: `acquire` / `release` bracket every use of the state; a nested acquire is
// detected and its frame dropped, so no two `&mut State` are live at once in a way that
// writes.
unsafe impl defmt::Logger for Logger {
    fn acquire() {
        if TAKEN.swap(true, Ordering::Acquire) {
            // SAFETY: single core; the outer frame is suspended while we are here.
            unsafe { state().nested = true };
            return;
        }
        // SAFETY: we hold TAKEN.
        let s = unsafe { state() };
        s.nested = false;
        let State { encoder, .. } = s;
        let mut sink = FrameSink::new();
        encoder.start_frame(|b| sink.add(b));
        sink.flush_into(s);
    }

    unsafe fn flush() {}

    unsafe fn release() {
        // SAFETY: called after `acquire`, TAKEN held.
        let s = unsafe { state() };
        if s.nested {
            s.nested = false;
            return;
        }
        let mut sink = FrameSink::new();
        s.encoder.end_frame(|b| sink.add(b));
        sink.flush_into(s);
        s.send();
        TAKEN.store(false, Ordering::Release);
    }

    unsafe fn write(bytes: &[u8]) {
        // SAFETY: called after `acquire`, TAKEN held.
        let s = unsafe { state() };
        if s.nested {
            return;
        }
        for chunk in bytes.chunks(16) {
            let mut sink = FrameSink::new();
            s.encoder.write(chunk, |b| sink.add(b));
            sink.flush_into(s);
        }
    }
}

/// The encoder's output for one call, collected first so the encoder and the buffer are
/// not borrowed at once (rzcobs emits at most a few bytes more than it is given).
struct FrameSink {
    bytes: [u8; 48],
    len: usize,
}

impl FrameSink {
    const fn new() -> Self {
        FrameSink {
            bytes: [0; 48],
            len: 0,
        }
    }

    fn add(&mut self, data: &[u8]) {
        for &b in data {
            if let Some(slot) = self.bytes.get_mut(self.len) {
                *slot = b;
                self.len += 1;
            }
        }
    }

    fn flush_into(&self, s: &mut State) {
        s.push(self.bytes.get(..self.len).unwrap_or(&[]));
    }
}
