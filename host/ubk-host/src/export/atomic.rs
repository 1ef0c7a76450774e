//! Replacing a file without ever destroying it: write a temporary file next to it, sync it,
//! rename it over the destination.
//!
//! The temporary file is in the destination's directory (a rename is atomic only within one
//! file system) under a hidden name with the process id and a per-process counter
//! (`.take.csv.1234-0.tmp`), created exclusively so that it never clobbers anything. On any
//! error it is removed and the destination, if it existed, is left byte for byte as it was.
//! The new file gets the default permissions of a new file, not the old file's.
//!
//! The sync before the rename waits for every byte to reach the disk. On Linux the
//! writeback of each block starts as soon as the block is written ([`writeback`]), so the
//! disk writes while the export formats the next rows and the final sync waits only for the
//! last block; the sync itself, and so the guarantee, is unchanged.

use super::ExportError;
use std::fs::OpenOptions;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Distinguishes the temporary files of concurrent writes within this process.
static NEXT_TEMP: AtomicU64 = AtomicU64::new(0);

/// The temporary file for `dest`.
fn temp_path(dest: &Path) -> Result<PathBuf, ExportError> {
    let Some(name) = dest.file_name() else {
        return Err(ExportError::Io {
            path: dest.to_path_buf(),
            source: std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a file name"),
        });
    };
    let n = NEXT_TEMP.fetch_add(1, Ordering::Relaxed);
    let temp = format!(".{}.{}-{n}.tmp", name.to_string_lossy(), std::process::id());
    Ok(dest.with_file_name(temp))
}

/// Writes `dest` with `body` atomically (see the module docs). I/O errors, `body`'s
/// included, come back as [`ExportError::Io`] naming `dest`.
pub(super) fn write_atomically(
    dest: &Path,
    body: impl FnOnce(&mut dyn Write) -> Result<(), ExportError>,
) -> Result<(), ExportError> {
    let mut file = AtomicFile::create(dest)?;
    body(&mut file).map_err(|e| with_path(dest, e))?;
    file.commit()
}

/// A file written in place of a destination (see the module docs): a temporary file until
/// [`AtomicFile::commit`] renames it over the destination; dropped before that (an error, a
/// refusal), the temporary file is removed and the destination is untouched.
pub(super) struct AtomicFile {
    dest: PathBuf,
    temp: PathBuf,
    /// The temporary file; `None` once committed.
    out: Option<BufWriter<writeback::Early>>,
}

impl AtomicFile {
    /// Creates the temporary file for `dest` (exclusively: it never clobbers anything).
    pub(super) fn create(dest: &Path) -> Result<Self, ExportError> {
        let temp = temp_path(dest)?;
        let file = OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&temp)
            .map_err(|e| with_path(dest, e.into()))?;
        Ok(Self {
            dest: dest.to_path_buf(),
            temp,
            out: Some(BufWriter::new(writeback::Early::new(file))),
        })
    }

    /// Syncs the temporary file and renames it over the destination. Errors name the
    /// destination; the temporary file is then removed.
    pub(super) fn commit(mut self) -> Result<(), ExportError> {
        let result = match self.out.take() {
            Some(out) => finish(out, &self.temp, &self.dest),
            None => Ok(()),
        };
        if result.is_err() {
            // Best effort: the error being reported is the write's; a temp file that cannot
            // be removed either is in a directory that is failing anyway.
            let _ = std::fs::remove_file(&self.temp);
        }
        result.map_err(|e| with_path(&self.dest, e))
    }
}

impl AtomicFile {
    /// `e` naming the destination when it is a pathless I/O error.
    pub(super) fn name_error(&self, e: ExportError) -> ExportError {
        with_path(&self.dest, e)
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match &mut self.out {
            Some(out) => out.write(buf),
            None => Err(std::io::Error::other("written after it was committed")),
        }
    }

    fn flush(&mut self) -> std::io::Result<()> {
        match &mut self.out {
            Some(out) => out.flush(),
            None => Ok(()),
        }
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.out.take().is_some() {
            // Never committed: what was written is not the destination's.
            let _ = std::fs::remove_file(&self.temp);
        }
    }
}

fn finish(out: BufWriter<writeback::Early>, temp: &Path, dest: &Path) -> Result<(), ExportError> {
    let file = out.into_inner().map_err(|e| e.into_error())?.into_inner();
    // On disk before the rename: a crash must leave the old file or the complete new one.
    file.sync_all()?;
    drop(file);
    std::fs::rename(temp, dest)?;
    Ok(())
}

mod writeback;

/// Names `dest` in a pathless I/O error.
fn with_path(dest: &Path, e: ExportError) -> ExportError {
    match e {
        ExportError::Write(source) => ExportError::Io {
            path: dest.to_path_buf(),
            source,
        },
        other => other,
    }
}
