//! Appending records to a recording file.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};

use super::error::RecordingError;
use super::format::{EventRecord, FrameRecord, MAGIC, Record, RecordingHeader, frame_record, kind};

/// When the writer asks the OS to put written records on the disk (`fsync`).
///
/// Every record reaches the OS with its own `write` as soon as it is appended, so a killed
/// recorder (`kill -9`, a panic, an OOM kill) loses at most the record being written. The
/// policy only matters if the machine itself dies (power cut, kernel crash).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SyncPolicy {
    /// `fdatasync` after every record: a power cut loses at most one record. Slow on
    /// spinning disks (one sync per frame).
    EveryRecord,
    /// `fdatasync` when this much time has passed since the last one (checked on each
    /// append): a power cut loses at most that long. The default is 1 s.
    Periodic(Duration),
    /// Only on [`RecordingWriter::finish`] and explicit [`RecordingWriter::sync`].
    OnFinish,
}

impl Default for SyncPolicy {
    fn default() -> Self {
        Self::Periodic(Duration::from_secs(1))
    }
}

/// Writes a recording: magic, header, then records, append-only.
#[derive(Debug)]
pub struct RecordingWriter {
    file: File,
    policy: SyncPolicy,
    last_sync: Instant,
    scratch: Vec<u8>,
    records: u64,
}

impl RecordingWriter {
    /// Creates a new recording at `path` (never overwrites an existing file), writes the
    /// magic and `header`, and syncs them.
    pub fn create(
        path: &Path,
        header: &RecordingHeader,
        policy: SyncPolicy,
    ) -> Result<Self, RecordingError> {
        let file = OpenOptions::new().write(true).create_new(true).open(path)?;
        Self::start(file, header, policy)
    }

    /// Starts a recording in an already open, empty `file`.
    pub fn start(
        mut file: File,
        header: &RecordingHeader,
        policy: SyncPolicy,
    ) -> Result<Self, RecordingError> {
        let mut start = MAGIC.to_vec();
        frame_record(&mut start, kind::HEADER, &header.encode()?)?;
        file.write_all(&start)?;
        file.sync_data()?;
        Ok(Self {
            file,
            policy,
            last_sync: Instant::now(),
            scratch: Vec::new(),
            records: 0,
        })
    }

    /// Appends a frame received on `port` at host time `t_micros`.
    pub fn write_frame(
        &mut self,
        port: u8,
        t_micros: u64,
        bytes: &[u8],
    ) -> Result<(), RecordingError> {
        // Built in place rather than through `Record` to avoid copying the bytes twice.
        let mut body = Vec::with_capacity(9 + bytes.len());
        body.push(port);
        body.extend_from_slice(&t_micros.to_le_bytes());
        body.extend_from_slice(bytes);
        self.scratch.clear();
        frame_record(&mut self.scratch, kind::FRAME, &body)?;
        self.append()
    }

    /// Appends an event on `port` at host time `t_micros`.
    pub fn write_event(
        &mut self,
        port: u8,
        t_micros: u64,
        text: &str,
    ) -> Result<(), RecordingError> {
        self.write_record(&Record::Event(EventRecord {
            port,
            t_micros,
            text: text.to_owned(),
        }))
    }

    /// Appends any record.
    pub fn write_record(&mut self, record: &Record) -> Result<(), RecordingError> {
        self.scratch.clear();
        record.encode(&mut self.scratch)?;
        self.append()
    }

    /// Appends a [`FrameRecord`].
    pub fn write_frame_record(&mut self, frame: &FrameRecord) -> Result<(), RecordingError> {
        self.write_frame(frame.port, frame.t_micros, &frame.bytes)
    }

    /// Records appended so far (header not counted).
    pub fn records(&self) -> u64 {
        self.records
    }

    /// Forces written records to the disk now.
    pub fn sync(&mut self) -> Result<(), RecordingError> {
        self.file.sync_data()?;
        self.last_sync = Instant::now();
        Ok(())
    }

    /// Syncs and closes the recording.
    pub fn finish(mut self) -> Result<(), RecordingError> {
        self.file.flush()?;
        self.file.sync_all()?;
        Ok(())
    }

    fn append(&mut self) -> Result<(), RecordingError> {
        // One write per record: the OS gets the whole record or (if we are killed inside
        // the call) a prefix of it, which the reader reports as a truncated tail.
        self.file.write_all(&self.scratch)?;
        self.records += 1;
        match self.policy {
            SyncPolicy::EveryRecord => self.sync()?,
            SyncPolicy::Periodic(every) if self.last_sync.elapsed() >= every => self.sync()?,
            SyncPolicy::Periodic(_) | SyncPolicy::OnFinish => {}
        }
        Ok(())
    }
}
