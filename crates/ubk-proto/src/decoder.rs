//! The streaming message decoder: frames → messages, with link-quality counters.

use core::fmt;

use crate::frame::{FrameDecoder, FrameError};
use crate::message::{Message, MessageError};

/// Why bytes from the link did not yield a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum DecodeError {
    /// The frame was damaged (CRC, COBS, length bound).
    Frame(FrameError),
    /// The frame was intact but its payload is not a message of this protocol version.
    Message(MessageError),
}

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Frame(e) => e.fmt(f),
            Self::Message(e) => e.fmt(f),
        }
    }
}

impl core::error::Error for DecodeError {
    fn source(&self) -> Option<&(dyn core::error::Error + 'static)> {
        match self {
            Self::Frame(e) => Some(e),
            Self::Message(e) => Some(e),
        }
    }
}

impl From<FrameError> for DecodeError {
    fn from(e: FrameError) -> Self {
        Self::Frame(e)
    }
}

impl From<MessageError> for DecodeError {
    fn from(e: MessageError) -> Self {
        Self::Message(e)
    }
}

/// Counters of what the decoder saw since it was made or [`Decoder::reset_stats`].
/// All counters saturate instead of wrapping.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct DecoderStats {
    /// Bytes fed in.
    pub bytes: u64,
    /// Messages decoded.
    pub messages: u32,
    /// Frames with a bad CRC.
    pub crc_errors: u32,
    /// Frames longer than the bound, dropped.
    pub oversize_frames: u32,
    /// Frames with invalid COBS or too short to hold a type byte and CRC.
    pub malformed_frames: u32,
    /// Intact frames whose payload is not a known message (unknown type, bad length,
    /// invalid field).
    pub bad_messages: u32,
    /// Orientation samples missing, judged from gaps in [`crate::Sample::seq`].
    pub missed_samples: u32,
    /// Raw samples missing, judged from gaps in [`crate::RawSample::seq`].
    pub missed_raw_samples: u32,
    /// Orientation or raw samples repeating the previous sequence number.
    pub duplicate_samples: u32,
}

impl DecoderStats {
    /// Frames lost to damage of any kind.
    pub fn damaged_frames(&self) -> u32 {
        self.crc_errors
            .saturating_add(self.oversize_frames)
            .saturating_add(self.malformed_frames)
    }
}

/// Tracks one sequence-number stream and counts gaps and duplicates.
#[derive(Debug, Clone, Copy, Default)]
struct SeqTracker {
    last: Option<u8>,
}

impl SeqTracker {
    /// Returns (missing, duplicate) for the next number `seq`.
    fn observe(&mut self, seq: u8) -> (u32, bool) {
        let previous = self.last.replace(seq);
        match previous {
            None => (0, false),
            Some(last) if last == seq => (0, true),
            Some(last) => (u32::from(seq.wrapping_sub(last).wrapping_sub(1)), false),
        }
    }
}

/// Turns a byte stream from one link into messages. No allocation, any chunking, never
/// panics; damaged frames cost only themselves and are counted in [`DecoderStats`].
///
/// ```
/// use ubk_proto::{encode_frame, Decoder, Message, Status, MAX_FRAME_LEN};
/// let mut buf = [0u8; MAX_FRAME_LEN];
/// let n = encode_frame(&Message::Status(Status::default()), &mut buf).unwrap();
/// let mut decoder = Decoder::new();
/// let mut input = &buf[..n];
/// let mut got = None;
/// while let Some(result) = decoder.feed(&mut input) {
///     got = Some(result.unwrap());
/// }
/// assert_eq!(got, Some(Message::Status(Status::default())));
/// ```
#[derive(Debug, Clone, Default)]
pub struct Decoder {
    frames: FrameDecoder,
    stats: DecoderStats,
    samples: SeqTracker,
    raw_samples: SeqTracker,
}

impl Decoder {
    /// A decoder with zeroed counters.
    pub const fn new() -> Self {
        Self {
            frames: FrameDecoder::new(),
            stats: DecoderStats {
                bytes: 0,
                messages: 0,
                crc_errors: 0,
                oversize_frames: 0,
                malformed_frames: 0,
                bad_messages: 0,
                missed_samples: 0,
                missed_raw_samples: 0,
                duplicate_samples: 0,
            },
            samples: SeqTracker { last: None },
            raw_samples: SeqTracker { last: None },
        }
    }

    /// The counters.
    pub fn stats(&self) -> &DecoderStats {
        &self.stats
    }

    /// Zeroes the counters.
    pub fn reset_stats(&mut self) {
        self.stats = DecoderStats::default();
    }

    /// Drops any partial frame and forgets sequence numbers (call after a reconnect).
    pub fn reset(&mut self) {
        self.frames.reset();
        self.samples = SeqTracker::default();
        self.raw_samples = SeqTracker::default();
    }

    /// The encoded bytes of the frame whose result was returned last (see
    /// [`FrameDecoder::last_encoded`]).
    pub fn last_frame(&self) -> &[u8] {
        self.frames.last_encoded()
    }

    /// The payload of the frame whose result was returned last, if it passed the CRC (see
    /// [`FrameDecoder::last_payload`]).
    pub fn last_payload(&self) -> Option<&[u8]> {
        self.frames.last_payload()
    }

    /// Feeds one byte; returns a result when it completes a frame.
    pub fn push(&mut self, byte: u8) -> Option<Result<Message, DecodeError>> {
        self.stats.bytes = self.stats.bytes.saturating_add(1);
        let result = self
            .frames
            .push(byte)?
            .map_err(DecodeError::from)
            .and_then(|f| Message::decode_payload(f.payload).map_err(DecodeError::from));
        Some(self.account(result))
    }

    /// Consumes `input` up to and including the next frame delimiter and returns that
    /// frame's result; `None` once `input` is used up. Call it in a loop:
    /// `while let Some(r) = decoder.feed(&mut chunk) { … }`.
    pub fn feed(&mut self, input: &mut &[u8]) -> Option<Result<Message, DecodeError>> {
        let before = input.len();
        let frame = self.frames.feed(input);
        let consumed = (before - input.len()) as u64;
        self.stats.bytes = self.stats.bytes.saturating_add(consumed);
        let result = frame?
            .map_err(DecodeError::from)
            .and_then(|f| Message::decode_payload(f.payload).map_err(DecodeError::from));
        Some(self.account(result))
    }

    fn account(&mut self, result: Result<Message, DecodeError>) -> Result<Message, DecodeError> {
        let s = &mut self.stats;
        let bump = |c: &mut u32, n: u32| *c = c.saturating_add(n);
        match &result {
            Ok(message) => {
                bump(&mut s.messages, 1);
                let (missed, dup, counter) = match message {
                    Message::Sample(m) => {
                        let (missed, dup) = self.samples.observe(m.seq);
                        (missed, dup, &mut s.missed_samples)
                    }
                    Message::RawSample(m) => {
                        let (missed, dup) = self.raw_samples.observe(m.seq);
                        (missed, dup, &mut s.missed_raw_samples)
                    }
                    Message::Hello(_) => {
                        // A hello means the board (re)started: its counters restart too.
                        self.samples = SeqTracker::default();
                        self.raw_samples = SeqTracker::default();
                        (0, false, &mut s.missed_samples)
                    }
                    _ => (0, false, &mut s.missed_samples),
                };
                bump(counter, missed);
                if dup {
                    bump(&mut s.duplicate_samples, 1);
                }
            }
            Err(DecodeError::Frame(FrameError::Crc)) => bump(&mut s.crc_errors, 1),
            Err(DecodeError::Frame(FrameError::Oversize)) => bump(&mut s.oversize_frames, 1),
            Err(DecodeError::Frame(_)) => bump(&mut s.malformed_frames, 1),
            Err(DecodeError::Message(_)) => bump(&mut s.bad_messages, 1),
        }
        result
    }
}
