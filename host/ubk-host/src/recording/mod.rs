//! Recordings: every frame that arrived, with its host receive time and port, after a
//! self-describing header — append-only and crash-safe.
//!
//! The format is specified in `RECORDING.md` beside this crate's `Cargo.toml`. Write with
//! [`RecordingWriter`]; read with [`RecordingReader`] (or [`read_recording`]), which reports
//! truncation and corruption in a [`ReadReport`] instead of failing.

mod crc32;
mod error;
mod format;
mod reader;
mod writer;

#[cfg(test)]
mod tests;

pub use error::RecordingError;
pub use format::{
    EventRecord, FORMAT_VERSION, FrameRecord, MAGIC, MAX_HEADER_LEN, MAX_RECORD_LEN,
    PortAssignment, RECORD_OVERHEAD, Record, RecordingHeader,
};
pub use reader::{ReadReport, RecordingReader, SkippedRegion, Tail, read_recording};
pub use writer::{RecordingWriter, SyncPolicy};
