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

/// A 64-bit integer for [`report!`]'s `{}`, printed in decimal like `u64`/`i64` but without
/// core's 64-bit `Display`, which divides through the 64-bit division routine (1.1 KB of
/// flash together): the digits come from 32-bit divisions (the Cortex-M4's `UDIV`) of the
/// number's 16-bit limbs. Under `defmt` it is sent as a sign (`{=str}`) and the magnitude
/// (`{=u64}`), which decode to the same text.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Wide {
    negative: bool,
    magnitude: u64,
}

impl From<u64> for Wide {
    fn from(v: u64) -> Self {
        Wide {
            negative: false,
            magnitude: v,
        }
    }
}

impl From<i64> for Wide {
    fn from(v: i64) -> Self {
        Wide {
            negative: v < 0,
            magnitude: v.unsigned_abs(),
        }
    }
}

/// The decimal digits of `v` into the end of `buf`; returns where they start.
#[cfg(not(feature = "defmt"))]
fn decimal(mut v: u64, buf: &mut [u8; 20]) -> usize {
    let mut at = buf.len();
    loop {
        // One digit: `v / 10` and `v % 10` by long division of the four 16-bit limbs (each
        // step's dividend stays below 10 * 2^16).
        let mut rem = 0u32;
        let mut q = 0u64;
        for shift in [48u32, 32, 16, 0] {
            let cur = (rem << 16) | ((v >> shift) as u32 & 0xFFFF);
            q |= u64::from(cur / 10) << shift;
            rem = cur % 10;
        }
        at -= 1;
        if let Some(d) = buf.get_mut(at) {
            *d = b'0' + rem as u8;
        }
        v = q;
        if v == 0 || at == 0 {
            return at;
        }
    }
}

#[cfg(not(feature = "defmt"))]
impl core::fmt::Display for Wide {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let mut buf = [0u8; 20];
        let at = decimal(self.magnitude, &mut buf);
        if self.negative {
            f.write_str("-")?;
        }
        let digits = buf.get(at..).unwrap_or(&[]);
        f.write_str(core::str::from_utf8(digits).unwrap_or("?"))
    }
}

/// A string for [`report!`]'s `{}`, written as it is: core's `str` `Display` honours width
/// and precision (600 bytes of flash the lines never use).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Text<'a>(pub &'a str);

#[cfg(not(feature = "defmt"))]
impl core::fmt::Display for Text<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.0)
    }
}

#[cfg(feature = "defmt")]
impl defmt::Format for Text<'_> {
    fn format(&self, f: defmt::Formatter<'_>) {
        defmt::write!(f, "{=str}", self.0);
    }
}

#[cfg(feature = "defmt")]
impl defmt::Format for Wide {
    fn format(&self, f: defmt::Formatter<'_>) {
        let sign = if self.negative { "-" } else { "" };
        defmt::write!(f, "{=str}{=u64}", sign, self.magnitude);
    }
}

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
