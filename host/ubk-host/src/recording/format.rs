//! The recording's on-disk layout: magic, record framing, and the typed records.
//! `RECORDING.md` (next to this crate's Cargo.toml) is the specification.

use super::crc32::Crc32;
use super::error::RecordingError;

/// The first 8 bytes of every recording. The high-bit first byte and the line feed catch
/// 7-bit and text-mode transfers, as PNG's signature does.
pub const MAGIC: [u8; 8] = *b"\x89UBKREC\n";
/// The format version written in the header record.
pub const FORMAT_VERSION: u16 = 1;
/// Longest header record (`kind ‖ body`), bytes.
pub const MAX_HEADER_LEN: u32 = 16 << 20;
/// Longest record after the header (`kind ‖ body`), bytes.
pub const MAX_RECORD_LEN: u32 = 1 << 20;
/// Bytes of framing around each record: length (4) and CRC (4).
pub const RECORD_OVERHEAD: usize = 8;

/// Record kind codes.
pub(crate) mod kind {
    pub(crate) const HEADER: u8 = 1;
    pub(crate) const FRAME: u8 = 2;
    pub(crate) const EVENT: u8 = 3;
}

/// Which serial port carries which board, and which body segment that board is on.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct PortAssignment {
    /// The port index used in frame and event records.
    pub port_index: u8,
    /// The port's name on the recording host (e.g. `/dev/rfcomm0`).
    pub port_name: String,
    /// The board's unique id from its Hello, if known (all zeros if not).
    pub board_id: [u8; 12],
    /// The segment the board is strapped to, as text (e.g. `ForearmL`).
    pub segment: String,
}

/// The self-describing start of a recording.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct RecordingHeader {
    /// Wall-clock time (µs since the Unix epoch) of `t_micros = 0` in the records.
    pub start_unix_micros: u64,
    /// The `ubk_proto::PROTOCOL_VERSION` the recorder spoke.
    pub protocol_version: u16,
    /// The body model, as text supplied by the caller (e.g. TOML).
    pub body_model: String,
    /// The calibration, as text supplied by the caller (e.g. TOML).
    pub calibration: String,
    /// Port ↔ board ↔ segment assignment.
    pub ports: Vec<PortAssignment>,
}

/// Bytes received on one port: one frame as received.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FrameRecord {
    /// Port index (see [`PortAssignment::port_index`]).
    pub port: u8,
    /// Host receive time, µs since the header's `start_unix_micros` (monotonic clock).
    pub t_micros: u64,
    /// The frame's bytes as received: COBS-encoded, without its 0x00 delimiter. Frames the
    /// decoder rejected are recorded too, so nothing that arrived is lost.
    pub bytes: Vec<u8>,
}

/// Something that happened on a port (connected, disconnected, an error).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EventRecord {
    /// Port index.
    pub port: u8,
    /// Host time, µs since the header's `start_unix_micros`.
    pub t_micros: u64,
    /// Free text, UTF-8.
    pub text: String,
}

/// One record after the header.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum Record {
    /// Kind 2.
    Frame(FrameRecord),
    /// Kind 3.
    Event(EventRecord),
    /// A kind this reader does not know (written by a newer version); skipped safely.
    Unknown {
        /// The kind code.
        kind: u8,
        /// The raw body.
        body: Vec<u8>,
    },
}

/// Appends one framed record (`len ‖ kind ‖ body ‖ crc`) to `out`.
pub(crate) fn frame_record(out: &mut Vec<u8>, kind: u8, body: &[u8]) -> Result<(), RecordingError> {
    let len = u32::try_from(body.len() + 1).map_err(|_| RecordingError::RecordTooLong)?;
    let max = if kind == kind::HEADER {
        MAX_HEADER_LEN
    } else {
        MAX_RECORD_LEN
    };
    if len > max {
        return Err(RecordingError::RecordTooLong);
    }
    let len_bytes = len.to_le_bytes();
    let crc = Crc32::new()
        .update(&len_bytes)
        .update(&[kind])
        .update(body)
        .finish();
    out.extend_from_slice(&len_bytes);
    out.push(kind);
    out.extend_from_slice(body);
    out.extend_from_slice(&crc.to_le_bytes());
    Ok(())
}

fn put_text32(out: &mut Vec<u8>, text: &str) -> Result<(), RecordingError> {
    let len = u32::try_from(text.len()).map_err(|_| RecordingError::RecordTooLong)?;
    out.extend_from_slice(&len.to_le_bytes());
    out.extend_from_slice(text.as_bytes());
    Ok(())
}

fn put_text16(out: &mut Vec<u8>, text: &str) -> Result<(), RecordingError> {
    let len = u16::try_from(text.len()).map_err(|_| RecordingError::RecordTooLong)?;
    out.extend_from_slice(&len.to_le_bytes());
    out.extend_from_slice(text.as_bytes());
    Ok(())
}

impl RecordingHeader {
    pub(crate) fn encode(&self) -> Result<Vec<u8>, RecordingError> {
        let mut out = Vec::new();
        out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        out.extend_from_slice(&self.start_unix_micros.to_le_bytes());
        out.extend_from_slice(&self.protocol_version.to_le_bytes());
        put_text32(&mut out, &self.body_model)?;
        put_text32(&mut out, &self.calibration)?;
        let count = u8::try_from(self.ports.len()).map_err(|_| RecordingError::TooManyPorts)?;
        out.push(count);
        for port in &self.ports {
            out.push(port.port_index);
            put_text16(&mut out, &port.port_name)?;
            out.extend_from_slice(&port.board_id);
            put_text16(&mut out, &port.segment)?;
        }
        Ok(out)
    }

    pub(crate) fn decode(body: &[u8]) -> Result<Self, RecordingError> {
        let bad = || RecordingError::BadHeader;
        let mut r = Fields(body);
        let version = r.u16().ok_or_else(bad)?;
        if version != FORMAT_VERSION {
            return Err(RecordingError::UnsupportedVersion(version));
        }
        let start_unix_micros = r.u64().ok_or_else(bad)?;
        let protocol_version = r.u16().ok_or_else(bad)?;
        let body_model = r.text32().ok_or_else(bad)?;
        let calibration = r.text32().ok_or_else(bad)?;
        let count = r.u8().ok_or_else(bad)?;
        let mut ports = Vec::with_capacity(usize::from(count));
        for _ in 0..count {
            ports.push(PortAssignment {
                port_index: r.u8().ok_or_else(bad)?,
                port_name: r.text16().ok_or_else(bad)?,
                board_id: r.take(12).and_then(|b| b.try_into().ok()).ok_or_else(bad)?,
                segment: r.text16().ok_or_else(bad)?,
            });
        }
        // Bytes after the known fields are a later minor extension: ignored.
        Ok(Self {
            start_unix_micros,
            protocol_version,
            body_model,
            calibration,
            ports,
        })
    }
}

impl Record {
    pub(crate) fn encode(&self, out: &mut Vec<u8>) -> Result<(), RecordingError> {
        let mut body = Vec::new();
        let kind = match self {
            Self::Frame(f) => {
                body.push(f.port);
                body.extend_from_slice(&f.t_micros.to_le_bytes());
                body.extend_from_slice(&f.bytes);
                kind::FRAME
            }
            Self::Event(e) => {
                body.push(e.port);
                body.extend_from_slice(&e.t_micros.to_le_bytes());
                body.extend_from_slice(e.text.as_bytes());
                kind::EVENT
            }
            Self::Unknown { kind, body: raw } => {
                body.extend_from_slice(raw);
                *kind
            }
        };
        frame_record(out, kind, &body)
    }

    /// Parses a record whose CRC already matched; `None` if its body is malformed.
    pub(crate) fn decode(kind: u8, body: &[u8]) -> Option<Self> {
        let mut r = Fields(body);
        Some(match kind {
            kind::FRAME => Self::Frame(FrameRecord {
                port: r.u8()?,
                t_micros: r.u64()?,
                bytes: with_spare_byte(r.0),
            }),
            kind::EVENT => Self::Event(EventRecord {
                port: r.u8()?,
                t_micros: r.u64()?,
                text: String::from_utf8(r.0.to_vec()).ok()?,
            }),
            kind::HEADER => return None, // a second header is damage
            other => Self::Unknown {
                kind: other,
                body: body.to_vec(),
            },
        })
    }
}

/// `bytes` in a vector with room for one more: a capture appends each frame's 0x00
/// delimiter (`Capture::read`), which would otherwise reallocate every frame of a recording.
fn with_spare_byte(bytes: &[u8]) -> Vec<u8> {
    let mut v = Vec::with_capacity(bytes.len() + 1);
    v.extend_from_slice(bytes);
    v
}

/// Little-endian field reader that returns `None` past the end.
struct Fields<'a>(&'a [u8]);

impl<'a> Fields<'a> {
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        if self.0.len() < n {
            return None;
        }
        let (head, tail) = self.0.split_at(n);
        self.0 = tail;
        Some(head)
    }

    fn u8(&mut self) -> Option<u8> {
        self.take(1).map(|b| b[0])
    }

    fn u16(&mut self) -> Option<u16> {
        self.take(2)?.try_into().ok().map(u16::from_le_bytes)
    }

    fn u32(&mut self) -> Option<u32> {
        self.take(4)?.try_into().ok().map(u32::from_le_bytes)
    }

    fn u64(&mut self) -> Option<u64> {
        self.take(8)?.try_into().ok().map(u64::from_le_bytes)
    }

    fn text(&mut self, len: usize) -> Option<String> {
        String::from_utf8(self.take(len)?.to_vec()).ok()
    }

    fn text32(&mut self) -> Option<String> {
        let len = usize::try_from(self.u32()?).ok()?;
        self.text(len)
    }

    fn text16(&mut self) -> Option<String> {
        let len = usize::from(self.u16()?);
        self.text(len)
    }
}
