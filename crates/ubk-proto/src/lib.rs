//! ubk's wire protocol: the one definition that the IMU board and the host both compile.
//!
//! Read `PROTOCOL.md` beside this crate for the byte-exact specification. In short:
//! every message is a payload (a type byte and a fixed-length little-endian body), followed
//! by its CRC-16/IBM-3740, COBS-encoded and terminated by 0x00. An orientation sample is 16
//! bytes on the wire.
//!
//! * Build messages from the types in [`message`] ([`Message`], [`Sample`], [`Command`], …).
//! * Commands with typed replies: [`request`] ([`request::ReadCalibration`] yields a
//!   [`SensorCalibration`], …), answers collected by a [`request::Exchange`].
//! * Send: [`encode_frame`] writes a whole frame into a caller buffer of [`MAX_FRAME_LEN`].
//! * Receive: [`Decoder`] takes bytes in any chunking and yields messages, counting damage
//!   and sequence gaps in [`DecoderStats`]; [`FrameDecoder`] is the frame layer alone.
//!
//! No allocation, no panics on any input, `no_std`.
#![no_std]
#![forbid(unsafe_code)]

pub mod calibration;
pub mod cobs;
mod crc;
mod decoder;
mod frame;
pub mod message;
mod quat;
pub mod request;
pub mod si;
mod wire;

pub use calibration::{CalibrationError, CalibrationValues, SensorCalibration};
pub use crc::{CRC16_INIT, CRC16_POLY, crc16};
pub use decoder::{DecodeError, Decoder, DecoderStats};
pub use frame::{
    DELIMITER, Frame, FrameDecoder, FrameError, MAX_ENCODED_LEN, MAX_FRAME_LEN, MAX_RAW_LEN,
    encode_frame, encode_payload_frame, frame_len,
};
pub use message::{
    Ack, Action, BoardId, COMMAND_ID_LEN, CalibrationParts, Command, EncodeError, FirmwareVersion,
    Hello, MAX_PAYLOAD_LEN, Message, MessageError, Nack, NackReason, Name, NameError, RawSample,
    RawScales, Sample, SampleFlags, Sensors, Status, Streams, msg_type,
};
pub use quat::{PACKED_QUATERNION_BITS, PackedQuaternion, Quaternion, QuaternionError};
pub use si::{Converter, SiScales};

/// The protocol version this crate speaks, sent in [`Hello::protocol_version`].
///
/// Bumped on every change to the bytes of any existing message (field, order, length, type
/// code, framing). A host must not interpret samples from a board with another version.
pub const PROTOCOL_VERSION: u16 = 2;

/// Bytes of an orientation sample frame on the wire, framing included (16).
pub const SAMPLE_FRAME_LEN: usize = frame::frame_len_of_body(Sample::BODY_LEN);
/// Bytes of a raw sample frame on the wire, framing included (28).
pub const RAW_SAMPLE_FRAME_LEN: usize = frame::frame_len_of_body(RawSample::BODY_LEN);
