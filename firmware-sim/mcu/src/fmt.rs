//! The logging shim (embassy's `fmt.rs` habit): the rest of the image calls [`report!`] and
//! never names `defmt::` or semihosting directly.
//!
//! - default: each call formats one text line (`core::fmt`, into a fixed 192-byte buffer)
//!   and writes it to the host's stdout with one semihosting `SYS_WRITE`;
//! - feature `defmt`: each call is a `defmt::println!`, sent as a compact binary frame over
//!   semihosting (the image's logger, [`crate::defmt_logger`]); decode with
//!   `qemu-system-arm ... | defmt-print -e <elf>`.
//!
//! The format strings use the subset both understand (`{}` and `{:x}` on integers and
//! `&str`), so the two variants print the same lines.

/// Writes one report line (no trailing newline in the format string).
#[cfg(not(feature = "defmt"))]
macro_rules! report {
    ($($arg:tt)*) => {
        $crate::fmt::text_line(format_args!($($arg)*))
    };
}

/// Writes one report line (no trailing newline in the format string).
#[cfg(feature = "defmt")]
macro_rules! report {
    ($($arg:tt)*) => {
        defmt::println!($($arg)*)
    };
}

pub(crate) use report;

#[cfg(not(feature = "defmt"))]
mod text {
    use core::fmt::{self, Write};
    use core::sync::atomic::{AtomicUsize, Ordering};

    /// Longest line; longer ones are cut (and end with `~`).
    const LINE_LEN: usize = 192;
    /// Semihosting file handle of the host's stdout, opened on first use (`usize::MAX`: not yet).
    static STDOUT: AtomicUsize = AtomicUsize::new(usize::MAX);

    struct Line {
        buf: [u8; LINE_LEN],
        len: usize,
        cut: bool,
    }

    impl Write for Line {
        fn write_str(&mut self, s: &str) -> fmt::Result {
            for &b in s.as_bytes() {
                // Keep one byte for the newline.
                match self.buf.get_mut(self.len) {
                    Some(slot) if self.len + 1 < LINE_LEN => {
                        *slot = b;
                        self.len += 1;
                    }
                    _ => self.cut = true,
                }
            }
            Ok(())
        }
    }

    /// Formats `args` and writes it, with a newline, to the host's stdout.
    pub fn text_line(args: fmt::Arguments<'_>) {
        let mut line = Line {
            buf: [0; LINE_LEN],
            len: 0,
            cut: false,
        };
        let _ = line.write_fmt(args);
        if line.cut {
            if let Some(last) = line.buf.get_mut(line.len.saturating_sub(1)) {
                *last = b'~';
            }
        }
        if let Some(nl) = line.buf.get_mut(line.len) {
            *nl = b'\n';
            line.len += 1;
        }
        let mut out = match STDOUT.load(Ordering::Relaxed) {
            usize::MAX => match crate::host::stdout() {
                Some(h) => {
                    STDOUT.store(h.fd(), Ordering::Relaxed);
                    h
                }
                None => return,
            },
            fd => crate::host::Handle::from_fd(fd),
        };
        out.write(line.buf.get(..line.len).unwrap_or(&[]));
    }
}

#[cfg(not(feature = "defmt"))]
pub use text::text_line;
