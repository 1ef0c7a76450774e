//! Starting a file's writeback early: a writer that asks the kernel to begin writing each
//! block to the disk as soon as the block is written, so that the final `fsync` has little
//! left to wait for.
//!
//! Without it, a large export's pages stay dirty in the page cache until the `fsync` before
//! the rename, which then waits for all of them at once: about 10 ms for a 22 MB CSV here,
//! a third of a microsecond per frame of the solve. `sync_file_range(SYNC_FILE_RANGE_WRITE)`
//! only queues the range for writing and returns; it promises nothing about durability, so
//! the `fsync` stays where it was. Other systems get the plain file.

use std::fs::File;
use std::io::{self, Write};

/// How many bytes are written before their writeback is started.
const KICK_BYTES: u64 = 1 << 20;

/// A file whose writeback is started every [`KICK_BYTES`] (see the module docs).
pub(super) struct Early {
    file: File,
    /// Bytes written so far.
    written: u64,
    /// Bytes whose writeback has been started.
    kicked: u64,
}

impl Early {
    /// Wraps `file`, written from its start.
    pub(super) fn new(file: File) -> Self {
        Self {
            file,
            written: 0,
            kicked: 0,
        }
    }

    /// The file.
    pub(super) fn into_inner(self) -> File {
        self.file
    }

    /// Starts the writeback of what was written since the last start, once that is a block.
    fn kick(&mut self) {
        if self.written - self.kicked >= KICK_BYTES {
            start_writeback(&self.file, self.kicked, self.written - self.kicked);
            self.kicked = self.written;
        }
    }
}

impl Write for Early {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.file.write(buf)?;
        self.written += n as u64;
        self.kick();
        Ok(n)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.file.flush()
    }
}

/// Queues `len` bytes of `file` from `offset` for writing to the disk, without waiting.
/// Best effort: a file system that cannot does nothing, and the `fsync` writes them anyway.
#[cfg(target_os = "linux")]
fn start_writeback(file: &File, offset: u64, len: u64) {
    use std::os::fd::AsRawFd;
    let (Ok(offset), Ok(len)) = (i64::try_from(offset), i64::try_from(len)) else {
        return;
    };
    // SAFETY: the descriptor is the open file's, borrowed for the call; the call takes no
    // pointers and only reads its integer arguments.
    let _ = unsafe {
        libc::sync_file_range(file.as_raw_fd(), offset, len, libc::SYNC_FILE_RANGE_WRITE)
    };
}

/// No early writeback here: the `fsync` writes everything.
#[cfg(not(target_os = "linux"))]
fn start_writeback(_file: &File, _offset: u64, _len: u64) {}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Read;

    /// Everything written arrives, in order, across many blocks and odd sizes.
    #[test]
    fn writes_every_byte_in_order() {
        let dir = std::env::temp_dir().join(format!("ubk-writeback-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("out.bin");
        let mut early = Early::new(File::create(&path).unwrap());
        let mut expected = Vec::new();
        // Chunk sizes from a Lehmer sequence (prime modulus: never 0).
        let mut k: u64 = 1;
        while expected.len() < 3 * KICK_BYTES as usize + 12_345 {
            let chunk: Vec<u8> = (0..(k % 70_001)).map(|i| (i ^ k) as u8).collect();
            early.write_all(&chunk).unwrap();
            expected.extend_from_slice(&chunk);
            k = k * 48_271 % 2_147_483_647;
        }
        // Started block by block: never a block or more behind what was written.
        assert!(early.kicked >= 2 * KICK_BYTES);
        assert!(early.written - early.kicked < KICK_BYTES);
        early.flush().unwrap();
        early.into_inner().sync_all().unwrap();
        let mut got = Vec::new();
        File::open(&path).unwrap().read_to_end(&mut got).unwrap();
        assert_eq!(got, expected);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
