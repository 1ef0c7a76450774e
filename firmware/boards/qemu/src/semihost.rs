//! The few semihosting calls the QEMU board uses: files in QEMU's working directory, the
//! command line, and exit.
#![allow(dead_code)] // each binary uses a different subset
//!
//! Every argument block is passed as a raw pointer to a mutable array, so the compiler
//! cannot assume the host left it (or the buffers it points to) unchanged.

use cortex_m_semihosting::{nr, syscall1};

/// A semihosting file handle.
#[derive(Debug, Clone, Copy)]
pub struct File(usize);

fn call(op: usize, args: &mut [usize]) -> usize {
    // SAFETY: `op` is a semihosting operation and `args` is its argument block, valid for
    // the duration of the call; the debugger (QEMU) implements the call.
    unsafe { syscall1(op, args.as_mut_ptr() as usize) }
}

impl File {
    /// Opens `path` (NUL-terminated) for binary reading, or for writing when `write`.
    pub fn open(path: &[u8], write: bool) -> Option<File> {
        let len = path.len().checked_sub(1)?;
        if path[len] != 0 {
            return None;
        }
        let mode = if write {
            nr::open::W_TRUNC_BINARY
        } else {
            nr::open::R_BINARY
        };
        let fd = call(nr::OPEN, &mut [path.as_ptr() as usize, mode, len]);
        (fd != usize::MAX).then_some(File(fd))
    }

    /// Reads into `buf`; returns how many bytes arrived (0 at end of file).
    pub fn read(&self, buf: &mut [u8]) -> usize {
        let not_read = call(
            nr::READ,
            &mut [self.0, buf.as_mut_ptr() as usize, buf.len()],
        );
        buf.len().saturating_sub(not_read)
    }

    /// Reads until `buf` is full or the file ends; returns the bytes read.
    pub fn read_full(&self, buf: &mut [u8]) -> usize {
        let mut filled = 0;
        while filled < buf.len() {
            let n = self.read(&mut buf[filled..]);
            if n == 0 {
                break;
            }
            filled += n;
        }
        filled
    }

    /// Writes all of `bytes`; false if the host could not.
    pub fn write(&self, bytes: &[u8]) -> bool {
        call(
            nr::WRITE,
            &mut [self.0, bytes.as_ptr() as usize, bytes.len()],
        ) == 0
    }

    /// Closes the file.
    pub fn close(self) {
        call(nr::CLOSE, &mut [self.0]);
    }
}

/// The command line QEMU was given with `-semihosting-config arg=…` (space-separated),
/// written into `buf`; returns its length.
pub fn cmdline(buf: &mut [u8]) -> usize {
    let mut args = [buf.as_mut_ptr() as usize, buf.len()];
    if call(nr::GET_CMDLINE, &mut args) != 0 {
        return 0;
    }
    args[1].min(buf.len())
}

/// Ends the QEMU run with exit status 0 (`ok`) or 1.
pub fn exit(ok: bool) -> ! {
    cortex_m_semihosting::debug::exit(if ok {
        cortex_m_semihosting::debug::EXIT_SUCCESS
    } else {
        cortex_m_semihosting::debug::EXIT_FAILURE
    });
    // Not reached under QEMU; on a debugger that ignores the call, stop here.
    loop {
        cortex_m::asm::wfi();
    }
}

/// Prints `text` on QEMU's standard error (semihosting `:tt`). Only for fatal errors:
/// normal output goes through UART0.
pub fn print(text: &str) {
    if let Ok(mut err) = cortex_m_semihosting::hio::hstderr() {
        let _ = err.write_all(text.as_bytes());
    }
}
