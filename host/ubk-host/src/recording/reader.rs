//! Reading a recording back, reporting damage instead of failing on it.
//!
//! Policy: **skip and resync**. A record whose length is out of bounds or whose CRC does
//! not match is skipped; the reader then scans forward byte by byte for the next offset
//! where a whole record with a matching CRC starts, and reports the skipped bytes. A
//! damaged or incomplete end of file is reported as the tail, and reading stops there.

use std::fs::File;
use std::io::{self, BufReader, Read};
use std::path::Path;

use super::crc32::Crc32;
use super::error::RecordingError;
use super::format::{
    MAGIC, MAX_HEADER_LEN, MAX_RECORD_LEN, RECORD_OVERHEAD, Record, RecordingHeader, kind,
};

/// A run of bytes the reader skipped because no valid record started in it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SkippedRegion {
    /// File offset of the first skipped byte.
    pub offset: u64,
    /// Bytes skipped.
    pub len: u64,
}

/// How the file ends after its last valid record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tail {
    /// The file ends right after a record.
    Clean,
    /// The file ends inside a record whose length is plausible: a write cut short (the
    /// recorder was killed or the machine lost power). `len` bytes at `offset` are ignored.
    Truncated {
        /// File offset of the incomplete record.
        offset: u64,
        /// Bytes of it present.
        len: u64,
    },
    /// The file ends in bytes that are no record at all.
    Corrupt {
        /// File offset of the first bad byte.
        offset: u64,
        /// Bytes ignored.
        len: u64,
    },
}

/// What the reader found, beyond the records themselves.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReadReport {
    /// Records returned (header not counted).
    pub records: u64,
    /// Damaged regions skipped between valid records.
    pub skipped: Vec<SkippedRegion>,
    /// The end of the file; `None` until the reader has reached it.
    pub tail: Option<Tail>,
}

impl ReadReport {
    /// True if the reader saw no damage (so far).
    pub fn is_clean(&self) -> bool {
        self.skipped.is_empty() && matches!(self.tail, None | Some(Tail::Clean))
    }
}

/// What is at a candidate offset.
enum Probe {
    /// A whole record with a matching CRC, this many bytes long (framing included).
    Valid(usize),
    /// A plausible length, but the file ends before the record does.
    Incomplete,
    /// Not a record.
    Invalid,
}

/// Reads records from a recording. Iterate it, or call [`RecordingReader::next_record`].
#[derive(Debug)]
pub struct RecordingReader<R> {
    source: R,
    buf: Vec<u8>,
    pos: usize,
    /// File offset of `buf[0]`.
    base: u64,
    eof: bool,
    header: RecordingHeader,
    report: ReadReport,
}

impl RecordingReader<BufReader<File>> {
    /// Opens the recording at `path` and reads its header.
    pub fn open(path: &Path) -> Result<Self, RecordingError> {
        Self::new(BufReader::new(File::open(path)?))
    }
}

impl<R: Read> RecordingReader<R> {
    /// Reads the magic and the header from `source`.
    pub fn new(source: R) -> Result<Self, RecordingError> {
        let mut reader = Self {
            source,
            buf: Vec::new(),
            pos: 0,
            base: 0,
            eof: false,
            header: RecordingHeader::default(),
            report: ReadReport {
                records: 0,
                skipped: Vec::new(),
                tail: None,
            },
        };
        if !reader.fill(MAGIC.len())? || reader.buf[..MAGIC.len()] != MAGIC {
            return Err(RecordingError::NotARecording);
        }
        reader.pos = MAGIC.len();
        match reader.probe(MAX_HEADER_LEN)? {
            Probe::Valid(total) => {
                let rec = &reader.buf[reader.pos + 4..reader.pos + total - 4];
                if rec.first() != Some(&kind::HEADER) {
                    return Err(RecordingError::BadHeader);
                }
                reader.header = RecordingHeader::decode(&rec[1..])?;
                reader.pos += total;
                Ok(reader)
            }
            Probe::Incomplete | Probe::Invalid => Err(RecordingError::BadHeader),
        }
    }

    /// The header.
    pub fn header(&self) -> &RecordingHeader {
        &self.header
    }

    /// What was found so far; complete once [`Self::next_record`] returned `Ok(None)`.
    pub fn report(&self) -> &ReadReport {
        &self.report
    }

    /// The next valid record, skipping (and reporting) damage; `Ok(None)` at the end.
    /// Errors only on I/O failure.
    pub fn next_record(&mut self) -> Result<Option<Record>, RecordingError> {
        if self.report.tail.is_some() {
            return Ok(None);
        }
        // File offsets (not buffer indices, which compaction moves) of the first damaged
        // byte and of the first plausible-but-incomplete record seen in this scan.
        let mut damage_at: Option<u64> = None;
        let mut first_incomplete: Option<u64> = None;
        loop {
            self.compact();
            if !self.fill(1)? {
                // End of file.
                let end = self.offset_of(self.pos);
                let tail = match (damage_at, first_incomplete) {
                    (None, _) => Tail::Clean,
                    (Some(start), Some(inc)) if inc == start => Tail::Truncated {
                        offset: start,
                        len: end - start,
                    },
                    (Some(start), _) => Tail::Corrupt {
                        offset: start,
                        len: end - start,
                    },
                };
                self.report.tail = Some(tail);
                return Ok(None);
            }
            match self.probe(MAX_RECORD_LEN)? {
                Probe::Valid(total) => {
                    let start = self.pos;
                    let kind = self.buf[start + 4];
                    let record = Record::decode(kind, &self.buf[start + 5..start + total - 4]);
                    match record {
                        Some(record) => {
                            if let Some(bad) = damage_at {
                                let len = self.offset_of(start) - bad;
                                self.report.skipped.push(SkippedRegion { offset: bad, len });
                            }
                            self.pos += total;
                            self.report.records += 1;
                            return Ok(Some(record));
                        }
                        None => {
                            // CRC-valid but malformed (or a second header): damage.
                            damage_at.get_or_insert(self.offset_of(start));
                            self.pos += 1;
                        }
                    }
                }
                Probe::Incomplete => {
                    let here = self.offset_of(self.pos);
                    first_incomplete.get_or_insert(here);
                    damage_at.get_or_insert(here);
                    self.pos += 1;
                }
                Probe::Invalid => {
                    damage_at.get_or_insert(self.offset_of(self.pos));
                    self.pos += 1;
                }
            }
        }
    }

    fn offset_of(&self, index: usize) -> u64 {
        self.base + index as u64
    }

    /// Checks for a record at `self.pos`.
    fn probe(&mut self, max_len: u32) -> io::Result<Probe> {
        if !self.fill(4)? {
            return Ok(Probe::Incomplete);
        }
        let at = self.pos;
        let len = u32::from_le_bytes([
            self.buf[at],
            self.buf[at + 1],
            self.buf[at + 2],
            self.buf[at + 3],
        ]);
        if len == 0 || len > max_len {
            return Ok(Probe::Invalid);
        }
        let total = RECORD_OVERHEAD + len as usize;
        if !self.fill(total)? {
            return Ok(Probe::Incomplete);
        }
        let at = self.pos;
        let body_end = at + 4 + len as usize;
        let crc = Crc32::new().update(&self.buf[at..body_end]).finish();
        let stored = u32::from_le_bytes([
            self.buf[body_end],
            self.buf[body_end + 1],
            self.buf[body_end + 2],
            self.buf[body_end + 3],
        ]);
        Ok(if crc == stored {
            Probe::Valid(total)
        } else {
            Probe::Invalid
        })
    }

    /// Makes `n` bytes available from `self.pos`; false if the file ends first.
    fn fill(&mut self, n: usize) -> io::Result<bool> {
        while self.buf.len() - self.pos < n {
            if self.eof {
                return Ok(false);
            }
            let old = self.buf.len();
            let want = (n - (old - self.pos)).max(64 * 1024);
            self.buf.resize(old + want, 0);
            let got = loop {
                match self.source.read(&mut self.buf[old..]) {
                    Ok(got) => break got,
                    Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                    Err(e) => {
                        self.buf.truncate(old);
                        return Err(e);
                    }
                }
            };
            self.buf.truncate(old + got);
            if got == 0 {
                self.eof = true;
            }
        }
        Ok(true)
    }

    /// Drops consumed bytes once there are many, so memory stays bounded by the longest
    /// record rather than the file.
    fn compact(&mut self) {
        if self.pos >= 256 * 1024 {
            self.buf.drain(..self.pos);
            self.base += self.pos as u64;
            self.pos = 0;
        }
    }
}

impl<R: Read> Iterator for RecordingReader<R> {
    type Item = Result<Record, RecordingError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_record().transpose()
    }
}

/// Reads a whole recording: header, every valid record, and the damage report.
pub fn read_recording(
    path: &Path,
) -> Result<(RecordingHeader, Vec<Record>, ReadReport), RecordingError> {
    let mut reader = RecordingReader::open(path)?;
    let mut records = Vec::new();
    while let Some(record) = reader.next_record()? {
        records.push(record);
    }
    Ok((reader.header.clone(), records, reader.report.clone()))
}
