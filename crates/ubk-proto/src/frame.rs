//! Framing: `COBS(payload ‖ CRC-16 little-endian) ‖ 0x00`, and the byte-stream splitter.
//!
//! The 0x00 delimiter makes the stream self-synchronising: whatever garbage arrives, the
//! next 0x00 ends it and the frame after it decodes. The receiver bounds a frame at
//! [`MAX_ENCODED_LEN`] bytes and discards anything longer up to the next 0x00.

use core::fmt;

use crate::cobs::{self, CobsError};
use crate::crc::crc16;
use crate::message::{EncodeError, MAX_PAYLOAD_LEN, Message};

/// Largest payload plus its CRC: what COBS wraps.
pub const MAX_RAW_LEN: usize = MAX_PAYLOAD_LEN + 2;
/// Largest COBS-encoded frame, without the delimiter.
pub const MAX_ENCODED_LEN: usize = cobs::max_encoded_len(MAX_RAW_LEN);
/// Largest frame on the wire, delimiter included: a buffer of this size fits any message.
pub const MAX_FRAME_LEN: usize = MAX_ENCODED_LEN + 1;
/// The frame delimiter.
pub const DELIMITER: u8 = 0x00;

/// Why a received frame was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum FrameError {
    /// More than [`MAX_ENCODED_LEN`] bytes arrived before a delimiter.
    Oversize,
    /// The bytes are not valid COBS (a block runs past the end of the frame).
    Cobs,
    /// Fewer than 3 decoded bytes (type byte + CRC).
    TooShort,
    /// The CRC does not match.
    Crc,
}

impl fmt::Display for FrameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Oversize => write!(f, "frame longer than {MAX_ENCODED_LEN} bytes"),
            Self::Cobs => f.write_str("invalid COBS in frame"),
            Self::TooShort => f.write_str("frame too short"),
            Self::Crc => f.write_str("frame CRC mismatch"),
        }
    }
}

impl core::error::Error for FrameError {}

/// Frames a payload (type byte + body) into `out`, delimiter included; returns the length.
pub fn encode_payload_frame(payload: &[u8], out: &mut [u8]) -> Result<usize, EncodeError> {
    if payload.is_empty() || payload.len() > MAX_PAYLOAD_LEN {
        return Err(EncodeError::BadPayloadLength);
    }
    let mut raw = [0u8; MAX_RAW_LEN];
    raw[..payload.len()].copy_from_slice(payload);
    let crc = crc16(payload).to_le_bytes();
    raw[payload.len()..payload.len() + 2].copy_from_slice(&crc);
    let raw = &raw[..payload.len() + 2];
    let encoded = cobs::encode(raw, out).map_err(|_| EncodeError::BufferTooSmall)?;
    *out.get_mut(encoded).ok_or(EncodeError::BufferTooSmall)? = DELIMITER;
    Ok(encoded + 1)
}

/// Frames `message` into `out`, delimiter included; returns the length written.
///
/// `out` of [`MAX_FRAME_LEN`] bytes always suffices.
///
/// ```
/// use ubk_proto::{encode_frame, Message, Sample, SampleFlags, PackedQuaternion, MAX_FRAME_LEN};
/// let sample = Sample { seq: 1, t_micros: 5000, world_from_sensor: PackedQuaternion::IDENTITY,
///                       flags: SampleFlags::REST };
/// let mut buf = [0u8; MAX_FRAME_LEN];
/// let n = encode_frame(&Message::Sample(sample), &mut buf).unwrap();
/// assert_eq!(n, 16);
/// assert_eq!(buf[n - 1], 0);
/// ```
pub fn encode_frame(message: &Message, out: &mut [u8]) -> Result<usize, EncodeError> {
    let mut payload = [0u8; MAX_PAYLOAD_LEN];
    let len = message.encode_payload(&mut payload)?;
    encode_payload_frame(&payload[..len], out)
}

/// The length of `message`'s frame on the wire, delimiter included.
pub fn frame_len(message: &Message) -> usize {
    frame_len_of_body(message.payload_len() - 1)
}

/// The frame length of a message with a body of `body_len` bytes: type byte, body and CRC,
/// COBS-encoded, then the delimiter.
pub(crate) const fn frame_len_of_body(body_len: usize) -> usize {
    cobs::max_encoded_len(1 + body_len + 2) + 1
}

/// A completed, CRC-checked frame, borrowed from the [`FrameDecoder`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Frame<'a> {
    /// The frame as received: COBS bytes without the delimiter (what a recording stores).
    pub encoded: &'a [u8],
    /// The payload: type byte + body, CRC removed.
    pub payload: &'a [u8],
}

/// Splits a byte stream into frames and checks them. No allocation; any chunking.
///
/// Bytes are collected up to each 0x00. An empty frame (two delimiters in a row) is idle
/// fill and ignored. A frame past [`MAX_ENCODED_LEN`] is dropped whole and reported once
/// at its delimiter.
#[derive(Debug, Clone)]
pub struct FrameDecoder {
    encoded: [u8; MAX_ENCODED_LEN],
    len: usize,
    overflowed: bool,
    raw: [u8; MAX_RAW_LEN],
    last_len: usize,
    /// Payload length of the last frame if it passed the CRC.
    last_payload_len: Option<usize>,
}

impl Default for FrameDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl FrameDecoder {
    /// An empty decoder.
    pub const fn new() -> Self {
        Self {
            encoded: [0; MAX_ENCODED_LEN],
            len: 0,
            overflowed: false,
            raw: [0; MAX_RAW_LEN],
            last_len: 0,
            last_payload_len: None,
        }
    }

    /// Forgets a partial frame (e.g. after a reconnect).
    pub fn reset(&mut self) {
        self.len = 0;
        self.last_len = 0;
        self.last_payload_len = None;
        self.overflowed = false;
    }

    /// The bytes of the frame whose result was returned last (without delimiter; for an
    /// oversize frame, only its first [`MAX_ENCODED_LEN`] bytes). Valid until the next
    /// byte is fed: read it right after a result, e.g. to record rejected frames too.
    pub fn last_encoded(&self) -> &[u8] {
        &self.encoded[..self.last_len]
    }

    /// The payload (type byte + body) of the frame whose result was returned last, if that
    /// frame passed the CRC. Lets a board answer an intact but unknown or malformed command
    /// with a [`crate::Nack`] (see [`crate::Nack::for_rejected`]).
    pub fn last_payload(&self) -> Option<&[u8]> {
        self.raw.get(..self.last_payload_len?)
    }

    /// Feeds one byte; returns a result when it completes a frame.
    pub fn push(&mut self, byte: u8) -> Option<Result<Frame<'_>, FrameError>> {
        if byte == DELIMITER {
            return self.finish();
        }
        self.append(&[byte]);
        None
    }

    /// Consumes bytes from the front of `input` up to and including the next delimiter and
    /// returns that frame's result; returns `None` once `input` is used up without one.
    ///
    /// ```
    /// # use ubk_proto::FrameDecoder;
    /// let mut decoder = FrameDecoder::new();
    /// let mut input: &[u8] = &[0x55, 0x00, 0x00];
    /// while let Some(result) = decoder.feed(&mut input) {
    ///     assert!(result.is_err()); // 0x55 alone is not a frame
    /// }
    /// assert!(input.is_empty());
    /// ```
    pub fn feed(&mut self, input: &mut &[u8]) -> Option<Result<Frame<'_>, FrameError>> {
        loop {
            let Some(end) = input.iter().position(|&b| b == DELIMITER) else {
                let chunk = *input;
                *input = &[];
                self.append(chunk);
                return None;
            };
            let chunk = &input[..end];
            *input = &input[end + 1..];
            self.append(chunk);
            if self.len == 0 && !self.overflowed {
                continue; // idle delimiter
            }
            return self.finish();
        }
    }

    fn append(&mut self, chunk: &[u8]) {
        if self.overflowed {
            return;
        }
        match self.encoded.get_mut(self.len..self.len + chunk.len()) {
            Some(dest) => {
                dest.copy_from_slice(chunk);
                self.len += chunk.len();
            }
            None => {
                let room = MAX_ENCODED_LEN - self.len;
                self.encoded[self.len..].copy_from_slice(&chunk[..room]);
                self.len = MAX_ENCODED_LEN;
                self.overflowed = true;
            }
        }
    }

    fn finish(&mut self) -> Option<Result<Frame<'_>, FrameError>> {
        let len = core::mem::take(&mut self.len);
        self.last_len = len;
        self.last_payload_len = None;
        if core::mem::take(&mut self.overflowed) {
            return Some(Err(FrameError::Oversize));
        }
        if len == 0 {
            return None;
        }
        let result = self.check(len);
        Some(result.map(|payload_len| Frame {
            encoded: &self.encoded[..len],
            payload: &self.raw[..payload_len],
        }))
    }

    fn check(&mut self, len: usize) -> Result<usize, FrameError> {
        let raw_len =
            cobs::decode_zero_free(&self.encoded[..len], &mut self.raw).map_err(|e| match e {
                CobsError::BufferTooSmall => FrameError::Oversize,
                _ => FrameError::Cobs,
            })?;
        if raw_len < 3 {
            return Err(FrameError::TooShort);
        }
        let payload_len = raw_len - 2;
        let (payload, crc) = self.raw[..raw_len].split_at(payload_len);
        if crc16(payload).to_le_bytes() != [crc[0], crc[1]] {
            return Err(FrameError::Crc);
        }
        self.last_payload_len = Some(payload_len);
        Ok(payload_len)
    }
}
