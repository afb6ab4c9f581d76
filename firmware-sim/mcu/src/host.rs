//! The few ARM semihosting calls the image makes (stdout, command line, exit). QEMU's
//! `-semihosting-config enable=on,target=native` answers them; on a board, a debug probe
//! with semihosting support does (without one, a semihosting call faults).
//!
//! This is the only module with `unsafe`: each call hands the host a parameter block of
//! addresses that live for the duration of the call.
#![allow(unsafe_code)]

use cortex_m_semihosting::{debug, nr, syscall, syscall1};

/// A semihosting file handle.
#[derive(Clone, Copy, Debug)]
pub struct Handle(usize);

impl Handle {
    /// The handle with number `fd` (as returned by [`Handle::fd`]).
    #[cfg_attr(feature = "defmt", allow(dead_code))]
    pub const fn from_fd(fd: usize) -> Self {
        Handle(fd)
    }

    /// The handle's number.
    #[cfg_attr(feature = "defmt", allow(dead_code))]
    pub const fn fd(self) -> usize {
        self.0
    }

    /// Writes all of `bytes`; false if the host refused.
    pub fn write(&mut self, mut bytes: &[u8]) -> bool {
        while !bytes.is_empty() {
            // SAFETY: SYS_WRITE reads `bytes.len()` bytes from `bytes` during the call.
            let left = unsafe { syscall!(WRITE, self.0, bytes.as_ptr(), bytes.len()) };
            if left == 0 {
                return true;
            }
            let done = bytes.len().saturating_sub(left);
            if done == 0 || left > bytes.len() {
                return false;
            }
            bytes = bytes.get(done..).unwrap_or(&[]);
        }
        true
    }
}

/// The host's stdout (`:tt`, opened for writing).
pub fn stdout() -> Option<Handle> {
    const NAME: &[u8] = b":tt\0";
    // SAFETY: SYS_OPEN reads the NUL-terminated name (length without the NUL).
    let fd = unsafe { syscall!(OPEN, NAME.as_ptr(), nr::open::W_TRUNC, NAME.len() - 1) };
    (fd as isize != -1).then_some(Handle(fd))
}

/// The command line the host passed (QEMU: `-append "..."` after the kernel's file name, or
/// the `arg=` items of `-semihosting-config`), NUL excluded; `None` if there is none.
pub fn cmdline(buf: &mut [u8]) -> Option<&[u8]> {
    let mut block = [buf.as_mut_ptr() as usize, buf.len()];
    // SAFETY: SYS_GET_CMDLINE writes at most `block[1]` bytes to `block[0]` and stores the
    // length written in `block[1]`; both outlive the call.
    let r = unsafe { syscall1!(GET_CMDLINE, block.as_mut_ptr() as usize) };
    if r != 0 {
        return None;
    }
    let len = block[1].min(buf.len());
    let line = buf.get(..len)?;
    let end = line.iter().position(|&b| b == 0).unwrap_or(len);
    line.get(..end)
}

/// Ends the program: exit status 0 if `ok`, else 1.
pub fn exit(ok: bool) -> ! {
    debug::exit(if ok {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    // Not reached under QEMU; on a probe without semihosting exit, stop here.
    loop {
        cortex_m::asm::bkpt();
    }
}
