//! The messages: what each one means, its fields, and its exact payload layout.
//!
//! A payload is one type byte followed by the message body. All integers are little-endian
//! and unaligned. Board → host types are 0x01..=0x7F, host → board (commands) 0x81..=0xFF.
//! Every command's body starts with the host-chosen command id that the board echoes in its
//! [`Ack`] or [`Nack`]. Decoding demands the exact body length listed in `PROTOCOL.md`.
//!
//! Each message's body length is a constant beside its declaration ([`Hello::BODY_LEN`], …,
//! [`Request::BODY_LEN`] for the commands), summed from its fields' encoded sizes;
//! [`body_len`] maps a type code to it. A test encodes a value of every message and
//! compares, and another checks `PROTOCOL.md`'s table against them.

use core::fmt;

use crate::calibration::{SENSOR_CALIBRATION_LEN, SensorCalibration};
use crate::quat::PackedQuaternion;
use crate::request::{self, Request};
use crate::wire::{Cursor, Sink};

/// Largest payload (type byte + body), before the CRC and COBS are added.
pub const MAX_PAYLOAD_LEN: usize = 64;

/// Bytes of the command id that starts every command's body.
pub const COMMAND_ID_LEN: usize = size_of::<u8>();

/// Message type codes (the first payload byte).
pub mod msg_type {
    /// [`super::Hello`].
    pub const HELLO: u8 = 0x01;
    /// [`super::Sample`].
    pub const SAMPLE: u8 = 0x02;
    /// [`super::RawSample`].
    pub const RAW_SAMPLE: u8 = 0x03;
    /// [`super::Status`].
    pub const STATUS: u8 = 0x04;
    /// [`super::Ack`].
    pub const ACK: u8 = 0x05;
    /// [`super::Nack`].
    pub const NACK: u8 = 0x06;
    /// [`super::Message::Calibration`].
    pub const CALIBRATION: u8 = 0x07;
    /// [`super::Action::StartStreaming`].
    pub const START_STREAMING: u8 = 0x81;
    /// [`super::Action::StopStreaming`].
    pub const STOP_STREAMING: u8 = 0x82;
    /// [`super::Action::Identify`].
    pub const IDENTIFY: u8 = 0x83;
    /// [`super::Action::SetName`].
    pub const SET_NAME: u8 = 0x84;
    /// [`super::Action::CalibrateGyroBias`].
    pub const CALIBRATE_GYRO_BIAS: u8 = 0x85;
    /// [`super::Action::SetTime`].
    pub const SET_TIME: u8 = 0x86;
    /// [`super::Action::GetInfo`].
    pub const GET_INFO: u8 = 0x87;
    /// [`super::Action::Reboot`].
    pub const REBOOT: u8 = 0x88;
    /// [`super::Action::ReadCalibration`].
    pub const READ_CALIBRATION: u8 = 0x89;
    /// [`super::Action::WriteCalibration`].
    pub const WRITE_CALIBRATION: u8 = 0x8A;
    /// [`super::Action::ClearCalibration`].
    pub const CLEAR_CALIBRATION: u8 = 0x8B;
    /// [`super::Action::StartCalibrationMotion`].
    pub const START_CALIBRATION_MOTION: u8 = 0x8C;

    /// True for host → board types (top bit set).
    pub const fn is_command(ty: u8) -> bool {
        ty & 0x80 != 0
    }
}

/// Why a payload does not decode into a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum MessageError {
    /// The payload is empty (no type byte).
    Empty,
    /// The type byte is not one this protocol version defines.
    UnknownType(u8),
    /// The body length does not match the type's fixed length.
    BadLength {
        /// The message type.
        msg_type: u8,
        /// The body length received.
        len: u8,
    },
    /// A field holds a value the protocol forbids (e.g. a name that is not UTF-8).
    InvalidField {
        /// The message type.
        msg_type: u8,
    },
}

impl fmt::Display for MessageError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::Empty => f.write_str("empty payload"),
            Self::UnknownType(t) => write!(f, "unknown message type 0x{t:02x}"),
            Self::BadLength { msg_type, len } => {
                write!(
                    f,
                    "message type 0x{msg_type:02x} with wrong body length {len}"
                )
            }
            Self::InvalidField { msg_type } => {
                write!(f, "message type 0x{msg_type:02x} has an invalid field")
            }
        }
    }
}

impl core::error::Error for MessageError {}

/// Why a message or frame could not be encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum EncodeError {
    /// The output buffer is too small; [`crate::MAX_FRAME_LEN`] always suffices for a frame.
    BufferTooSmall,
    /// A payload handed to the framer is empty or longer than [`MAX_PAYLOAD_LEN`].
    BadPayloadLength,
}

impl fmt::Display for EncodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BufferTooSmall => f.write_str("output buffer too small"),
            Self::BadPayloadLength => f.write_str("payload empty or too long"),
        }
    }
}

impl core::error::Error for EncodeError {}

/// Why a board name is not acceptable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum NameError {
    /// Longer than [`Name::MAX_LEN`] bytes of UTF-8.
    TooLong,
    /// Contains a NUL character (NUL pads the field on the wire).
    ContainsNul,
}

impl fmt::Display for NameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::TooLong => write!(f, "name longer than {} bytes", Name::MAX_LEN),
            Self::ContainsNul => f.write_str("name contains a NUL character"),
        }
    }
}

impl core::error::Error for NameError {}

/// A user-given board name: up to 16 bytes of UTF-8, NUL-padded on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Name {
    bytes: [u8; Name::MAX_LEN],
    len: u8,
}

impl Name {
    /// Longest name in bytes.
    pub const MAX_LEN: usize = 16;

    /// Checks and stores `name`.
    pub fn new(name: &str) -> Result<Self, NameError> {
        if name.len() > Self::MAX_LEN {
            return Err(NameError::TooLong);
        }
        if name.as_bytes().contains(&0) {
            return Err(NameError::ContainsNul);
        }
        let mut bytes = [0u8; Self::MAX_LEN];
        bytes[..name.len()].copy_from_slice(name.as_bytes());
        Ok(Self {
            bytes,
            len: name.len() as u8,
        })
    }

    /// The name.
    pub fn as_str(&self) -> &str {
        // Only valid UTF-8 is ever stored (checked in `new` and `from_wire`).
        core::str::from_utf8(&self.bytes[..usize::from(self.len)]).unwrap_or("")
    }

    /// The 16-byte NUL-padded field.
    pub const fn to_wire(&self) -> [u8; Self::MAX_LEN] {
        self.bytes
    }

    /// From the 16-byte field: UTF-8 up to the first NUL, then only NULs.
    pub fn from_wire(field: [u8; Self::MAX_LEN]) -> Option<Self> {
        let len = field.iter().position(|&b| b == 0).unwrap_or(Self::MAX_LEN);
        if field[len..].iter().any(|&b| b != 0) {
            return None;
        }
        core::str::from_utf8(&field[..len]).ok()?;
        Some(Self {
            bytes: field,
            len: len as u8,
        })
    }
}

/// Declares a transparent bit-set newtype over `u8` with named flags.
macro_rules! bit_set {
    ($(#[$meta:meta])* $name:ident { $($(#[$fmeta:meta])* $flag:ident = $bit:expr;)* }) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
        #[cfg_attr(feature = "defmt", derive(defmt::Format))]
        pub struct $name(pub u8);

        impl $name {
            $($(#[$fmeta])* pub const $flag: Self = Self(1 << $bit);)*
            /// No flag set.
            pub const EMPTY: Self = Self(0);

            /// True if every flag of `other` is set in `self`.
            pub const fn contains(self, other: Self) -> bool {
                self.0 & other.0 == other.0
            }

            /// `self` with the flags of `other` set (`on`) or cleared.
            #[must_use]
            pub const fn with(self, other: Self, on: bool) -> Self {
                if on { Self(self.0 | other.0) } else { Self(self.0 & !other.0) }
            }
        }

        impl core::ops::BitOr for $name {
            type Output = Self;
            fn bitor(self, rhs: Self) -> Self {
                Self(self.0 | rhs.0)
            }
        }
    };
}

bit_set! {
    /// State flags of an orientation [`Sample`]. Only the low 4 bits exist on the wire.
    SampleFlags {
        /// The fusion filter detects the board at rest.
        REST = 0;
        /// The magnetic field deviates from the reference (norm or dip): heading is held.
        MAG_DISTURBED = 1;
        /// The gyro bias estimate has converged.
        BIAS_CONVERGED = 2;
    }
}

bit_set! {
    /// Which sensors answered at start-up, and the state of the board's calibration
    /// ([`Hello::sensors`]; bits 3–7 since protocol version 2).
    Sensors {
        /// ADXL345 accelerometer.
        ACCEL = 0;
        /// LPY5150AL gyroscope (through the ADC).
        GYRO = 1;
        /// HMC5843 magnetometer.
        MAG = 2;
        /// The board applies an accelerometer calibration.
        ACCEL_CALIBRATED = 3;
        /// The board applies a gyro calibration.
        GYRO_CALIBRATED = 4;
        /// The board applies a magnetometer calibration.
        MAG_CALIBRATED = 5;
        /// The calibration record stored on the board was refused at boot (wrong CRC,
        /// magic or version, or invalid values): the board runs uncalibrated.
        CALIBRATION_REFUSED = 6;
        /// The board keeps its calibration in RAM only (no persistent storage, or it
        /// failed): it is lost at power-off.
        CALIBRATION_VOLATILE = 7;
    }
}

impl Sensors {
    /// The sensor bits alone (0–2).
    pub const PRESENT: Self = Self(0b111);

    /// The sensors that answered (bits 0–2).
    pub const fn present(self) -> Self {
        Self(self.0 & Self::PRESENT.0)
    }

    /// The calibrated parts (bits 3–5).
    pub const fn calibrated(self) -> CalibrationParts {
        CalibrationParts((self.0 >> 3) & CalibrationParts::ALL.0)
    }

    /// `self` with the calibrated-parts bits (3–5) set to `parts`.
    #[must_use]
    pub const fn with_calibrated(self, parts: CalibrationParts) -> Self {
        Self(
            (self.0 & !(CalibrationParts::ALL.0 << 3)) | ((parts.0 & CalibrationParts::ALL.0) << 3),
        )
    }
}

bit_set! {
    /// Which parts of a [`SensorCalibration`] are valid (same bit order as [`Sensors`]).
    CalibrationParts {
        /// Accelerometer offset and scale.
        ACCEL = 0;
        /// Gyro zero rate.
        GYRO = 1;
        /// Magnetometer hard and soft iron.
        MAG = 2;
    }
}

impl CalibrationParts {
    /// Every part this protocol version defines.
    pub const ALL: Self = Self(0b111);
}

bit_set! {
    /// Which message streams the board sends ([`Action::StartStreaming`]).
    Streams {
        /// Orientation [`Sample`]s at the stream rate.
        ORIENTATION = 0;
        /// [`RawSample`]s at the stream rate.
        RAW = 1;
        /// [`Status`] once per second.
        STATUS = 2;
    }
}

/// Firmware version, semantic-versioning style.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct FirmwareVersion {
    /// Major version.
    pub major: u8,
    /// Minor version.
    pub minor: u8,
    /// Patch version.
    pub patch: u8,
}

impl FirmwareVersion {
    /// Bytes on the wire: major, minor, patch.
    pub const WIRE_LEN: usize = 3 * size_of::<u8>();
}

/// A board's unique id: the MCU's factory id (96 bits on an STM32F1), zero-padded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, PartialOrd, Ord)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct BoardId(pub [u8; 12]);

impl BoardId {
    /// Bytes on the wire.
    pub const WIRE_LEN: usize = size_of::<[u8; 12]>();
}

/// How to turn raw counts into physical units (sent in the [`Hello`]).
///
/// Defaults describe the paper's board: ADXL345 full resolution (3.9 mg/LSB), LPY5150AL
/// (0.67 mV/(°/s) at its ±1500 °/s outputs) through a 12-bit ADC on 3.3 V
/// (0.806 mV/LSB → 1.203 °/s/LSB = 20 996 µrad/s/LSB, zero rate at 1.23 V = 1526 counts),
/// HMC5843 at gain 1300 counts/gauss (±1.0 Ga range).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct RawScales {
    /// Accelerometer: micro-g per count (ADXL345 full resolution: 3900).
    pub accel_ug_per_lsb: u16,
    /// Gyroscope: micro-radians per second per ADC count.
    pub gyro_urad_s_per_lsb: u32,
    /// Gyroscope: nominal ADC count at zero rate (the host calibrates the exact bias).
    pub gyro_zero_counts: u16,
    /// Magnetometer: counts per gauss at the configured gain (HMC5843 default: 1300).
    pub mag_counts_per_gauss: u16,
}

impl RawScales {
    /// Bytes on the wire: accel (u16), gyro scale (u32), gyro zero (u16), mag (u16).
    pub const WIRE_LEN: usize = 3 * size_of::<u16>() + size_of::<u32>();
}

impl Default for RawScales {
    fn default() -> Self {
        Self {
            accel_ug_per_lsb: 3900,
            gyro_urad_s_per_lsb: 20_996,
            gyro_zero_counts: 1526,
            mag_counts_per_gauss: 1300,
        }
    }
}

/// Board → host, type 0x01: who the board is. Sent at boot, on connect and after
/// [`Action::GetInfo`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Hello {
    /// The board's [`crate::PROTOCOL_VERSION`].
    pub protocol_version: u16,
    /// Firmware version.
    pub firmware: FirmwareVersion,
    /// Unique board id.
    pub board_id: BoardId,
    /// Sensors that answered at start-up.
    pub sensors: Sensors,
    /// Current stream rate in Hz (0 when not streaming).
    pub rate_hz: u16,
    /// Highest stream rate the board supports, in Hz.
    pub max_rate_hz: u16,
    /// Streams currently enabled.
    pub streams: Streams,
    /// Raw-count scales.
    pub scales: RawScales,
    /// User-given name.
    pub name: Name,
}

impl Hello {
    /// Body bytes (`PROTOCOL.md` §3.1): version, firmware, board id, sensors, rate, max
    /// rate, streams, scales, name.
    pub const BODY_LEN: usize = size_of::<u16>()
        + FirmwareVersion::WIRE_LEN
        + BoardId::WIRE_LEN
        + size_of::<u8>()
        + 2 * size_of::<u16>()
        + size_of::<u8>()
        + RawScales::WIRE_LEN
        + Name::MAX_LEN;
}

/// Bytes of a [`Sample`]'s packed field: the 44-bit quaternion and 4 flag bits.
pub const PACKED_ORIENTATION_LEN: usize =
    (crate::quat::PACKED_QUATERNION_BITS as usize + SAMPLE_FLAG_BITS).div_ceil(8);
/// Flag bits of a [`Sample`] on the wire.
const SAMPLE_FLAG_BITS: usize = 4;

/// Board → host, type 0x02: one fused orientation. 16 bytes on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Sample {
    /// Sample counter, wrapping at 256; consecutive samples differ by 1.
    pub seq: u8,
    /// Board time of the sensor reading, µs, wrapping at 2³² (71.6 min).
    pub t_micros: u32,
    /// `world_from_sensor`, packed.
    pub world_from_sensor: PackedQuaternion,
    /// Filter state flags (4 bits on the wire; bit 3 is reserved and must be 0).
    pub flags: SampleFlags,
}

impl Sample {
    /// Body bytes (`PROTOCOL.md` §3.2): seq, t_micros, packed orientation and flags.
    pub const BODY_LEN: usize = size_of::<u8>() + size_of::<u32>() + PACKED_ORIENTATION_LEN;
}

/// Board → host, type 0x03: one raw sensor reading, the one that produced the [`Sample`]
/// with the same `seq` and `t_micros`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct RawSample {
    /// Sample counter, shared with [`Sample::seq`].
    pub seq: u8,
    /// Board time of the reading, µs, wrapping at 2³².
    pub t_micros: u32,
    /// Accelerometer counts, sensor axes x, y, z (scale: [`RawScales::accel_ug_per_lsb`]).
    pub accel: [i16; 3],
    /// Gyro ADC counts, sensor axes x, y, z (scale and zero: [`RawScales`]).
    pub gyro: [u16; 3],
    /// Magnetometer counts, sensor axes x, y, z (scale: [`RawScales::mag_counts_per_gauss`]).
    pub mag: [i16; 3],
}

impl RawSample {
    /// Body bytes (`PROTOCOL.md` §3.3): seq, t_micros, accel, gyro, mag.
    pub const BODY_LEN: usize = size_of::<u8>()
        + size_of::<u32>()
        + size_of::<[i16; 3]>()
        + size_of::<[u16; 3]>()
        + size_of::<[i16; 3]>();
}

/// Board → host, type 0x04: health, once per second while [`Streams::STATUS`] is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Status {
    /// Board time, µs.
    pub t_micros: u32,
    /// Battery voltage in millivolts (0 = not measured).
    pub battery_mv: u16,
    /// Board temperature in hundredths of a degree Celsius.
    pub temperature_centi_c: i16,
    /// I²C/ADC bus errors since boot (saturating).
    pub bus_errors: u16,
    /// Sample periods whose work overran the period, since boot (saturating).
    pub overruns: u16,
    /// Samples dropped because the UART queue was full, since boot (saturating).
    pub dropped_samples: u16,
    /// Received command frames rejected (CRC, COBS, length), since boot (saturating).
    pub rx_errors: u16,
}

impl Status {
    /// Body bytes (`PROTOCOL.md` §3.4): t_micros, then six 16-bit counters and readings.
    pub const BODY_LEN: usize = size_of::<u32>() + 6 * size_of::<u16>();
}

/// Board → host, type 0x05: a command was accepted (and, for quick commands, done).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Ack {
    /// The command's id.
    pub command_id: u8,
    /// The command's type byte.
    pub command_type: u8,
    /// Board time when the command was handled, µs (for clock sync after [`Action::SetTime`]).
    pub t_micros: u32,
}

impl Ack {
    /// Body bytes (`PROTOCOL.md` §3.5): command id, command type, t_micros.
    pub const BODY_LEN: usize = COMMAND_ID_LEN + size_of::<u8>() + size_of::<u32>();
}

/// Board → host, type 0x06: a command was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Nack {
    /// The command's id (0 if the frame was too short to hold one).
    pub command_id: u8,
    /// The command's type byte, as received (it may be unknown to the board).
    pub command_type: u8,
    /// Why.
    pub reason: NackReason,
}

impl Nack {
    /// Body bytes (`PROTOCOL.md` §3.5): command id, command type, reason.
    pub const BODY_LEN: usize = COMMAND_ID_LEN + 2 * size_of::<u8>();

    /// The Nack a board sends for an intact frame whose payload did not decode: `payload`
    /// is [`crate::Decoder::last_payload`], `error` the decode error. `None` if the payload
    /// is not a command (board → host types are not answered).
    ///
    /// ```
    /// use ubk_proto::{Message, Nack, NackReason};
    /// let payload = [0xC0, 17]; // an unknown command type, id 17
    /// let Err(error) = Message::decode_payload(&payload) else { unreachable!() };
    /// let nack = Nack::for_rejected(&payload, error).unwrap();
    /// assert_eq!((nack.command_id, nack.command_type, nack.reason), (17, 0xC0, NackReason::UnknownCommand));
    /// ```
    pub fn for_rejected(payload: &[u8], error: MessageError) -> Option<Self> {
        let (&command_type, body) = payload.split_first()?;
        if !msg_type::is_command(command_type) {
            return None;
        }
        let reason = match error {
            MessageError::UnknownType(_) => NackReason::UnknownCommand,
            _ => NackReason::Malformed,
        };
        Some(Self {
            command_id: body.first().copied().unwrap_or(0),
            command_type,
            reason,
        })
    }
}

/// Why a command was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum NackReason {
    /// Code 1: the board does not know this command type.
    UnknownCommand,
    /// Code 2: the command's body has the wrong length or an invalid field.
    Malformed,
    /// Code 3: an argument is out of range (e.g. a rate above `max_rate_hz`).
    InvalidArgument,
    /// Code 4: another command is still running (e.g. a calibration).
    Busy,
    /// Code 5: gyro-bias calibration saw motion; hold the board still and retry.
    NotAtRest,
    /// Code 6: a sensor the command needs did not answer.
    SensorMissing,
    /// Code 7: not possible in the current state (e.g. set name while streaming).
    WrongState,
    /// Code 8: the board could not write its non-volatile storage (the calibration it
    /// applies is unchanged).
    StorageFailed,
    /// Any other code, kept as received so newer boards can be reported.
    Other(u8),
}

impl NackReason {
    /// The wire code.
    pub const fn code(self) -> u8 {
        match self {
            Self::UnknownCommand => 1,
            Self::Malformed => 2,
            Self::InvalidArgument => 3,
            Self::Busy => 4,
            Self::NotAtRest => 5,
            Self::SensorMissing => 6,
            Self::WrongState => 7,
            Self::StorageFailed => 8,
            Self::Other(code) => code,
        }
    }

    /// From the wire code.
    pub const fn from_code(code: u8) -> Self {
        match code {
            1 => Self::UnknownCommand,
            2 => Self::Malformed,
            3 => Self::InvalidArgument,
            4 => Self::Busy,
            5 => Self::NotAtRest,
            6 => Self::SensorMissing,
            7 => Self::WrongState,
            8 => Self::StorageFailed,
            other => Self::Other(other),
        }
    }
}

impl fmt::Display for NackReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::UnknownCommand => f.write_str("unknown command"),
            Self::Malformed => f.write_str("malformed command"),
            Self::InvalidArgument => f.write_str("argument out of range"),
            Self::Busy => f.write_str("busy with another command"),
            Self::NotAtRest => f.write_str("board moved during calibration"),
            Self::SensorMissing => f.write_str("required sensor missing"),
            Self::WrongState => f.write_str("not possible in the current state"),
            Self::StorageFailed => f.write_str("the board's storage could not be written"),
            Self::Other(code) => write!(f, "reason code {code}"),
        }
    }
}

/// Host → board: a command with its id. The board answers each with one [`Ack`] or [`Nack`]
/// carrying the same id.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Command {
    /// Host-chosen id, echoed in the answer (the host increments it per command).
    pub id: u8,
    /// What to do.
    pub action: Action,
}

/// What a [`Command`] asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Action {
    /// 0x81: stream `streams` at `rate_hz` (samples; status is 1 Hz). Restarts `seq` at 0.
    StartStreaming {
        /// Sample rate in Hz (1..=max_rate_hz).
        rate_hz: u16,
        /// Streams to send.
        streams: Streams,
    },
    /// 0x82: stop all streams.
    StopStreaming,
    /// 0x83: blink the board's LED for `duration_ms` so a person can find it.
    Identify {
        /// Blink time in ms.
        duration_ms: u16,
    },
    /// 0x84: store a new name (kept across reboots).
    SetName(Name),
    /// 0x85: estimate the gyro bias over `duration_ms` with the board at rest. Acked when
    /// done, or nacked with [`NackReason::NotAtRest`].
    CalibrateGyroBias {
        /// Averaging time in ms.
        duration_ms: u16,
    },
    /// 0x86: set the board clock so that now is `t_micros` (clock sync; the [`Ack`] carries
    /// the board time after setting it).
    SetTime {
        /// New board time, µs.
        t_micros: u32,
    },
    /// 0x87: send a [`Hello`] (the board sends it just before the [`Ack`]).
    GetInfo,
    /// 0x88: stop streaming, ack, then reset into the idle (not streaming) state.
    Reboot,
    /// 0x89: send the calibration the board applies (an [`Ack`], then a
    /// [`Message::Calibration`]).
    ReadCalibration,
    /// 0x8A: check, store and apply a calibration; nacked with
    /// [`NackReason::InvalidArgument`] if [`SensorCalibration::check`] refuses it, with
    /// [`NackReason::StorageFailed`] if it could not be stored.
    WriteCalibration(SensorCalibration),
    /// 0x8B: erase the stored calibration and run uncalibrated.
    ClearCalibration,
    /// 0x8C: a calibration motion starts: the board blinks its LED for `duration_ms` while
    /// the person turns it slowly in every direction (the host fits a calibration from the
    /// raw stream). Acked at the start.
    StartCalibrationMotion {
        /// Motion time in ms.
        duration_ms: u16,
    },
}

impl Action {
    /// The action's type byte.
    pub const fn msg_type(&self) -> u8 {
        match self {
            Self::StartStreaming { .. } => msg_type::START_STREAMING,
            Self::StopStreaming => msg_type::STOP_STREAMING,
            Self::Identify { .. } => msg_type::IDENTIFY,
            Self::SetName(_) => msg_type::SET_NAME,
            Self::CalibrateGyroBias { .. } => msg_type::CALIBRATE_GYRO_BIAS,
            Self::SetTime { .. } => msg_type::SET_TIME,
            Self::GetInfo => msg_type::GET_INFO,
            Self::Reboot => msg_type::REBOOT,
            Self::ReadCalibration => msg_type::READ_CALIBRATION,
            Self::WriteCalibration(_) => msg_type::WRITE_CALIBRATION,
            Self::ClearCalibration => msg_type::CLEAR_CALIBRATION,
            Self::StartCalibrationMotion { .. } => msg_type::START_CALIBRATION_MOTION,
        }
    }
}

/// Any message of either direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Message {
    /// Board → host: [`Hello`].
    Hello(Hello),
    /// Board → host: [`Sample`].
    Sample(Sample),
    /// Board → host: [`RawSample`].
    RawSample(RawSample),
    /// Board → host: [`Status`].
    Status(Status),
    /// Board → host: [`Ack`].
    Ack(Ack),
    /// Board → host: [`Nack`].
    Nack(Nack),
    /// Board → host, type 0x07: the calibration the board applies (after
    /// [`Action::ReadCalibration`]'s [`Ack`]).
    Calibration(SensorCalibration),
    /// Host → board: [`Command`].
    Command(Command),
}

/// Body lengths (after the type byte) of every type, `None` for unknown types: each the
/// constant declared with its message.
pub const fn body_len(msg_type: u8) -> Option<usize> {
    Some(match msg_type {
        msg_type::HELLO => Hello::BODY_LEN,
        msg_type::SAMPLE => Sample::BODY_LEN,
        msg_type::RAW_SAMPLE => RawSample::BODY_LEN,
        msg_type::STATUS => Status::BODY_LEN,
        msg_type::ACK => Ack::BODY_LEN,
        msg_type::NACK => Nack::BODY_LEN,
        msg_type::CALIBRATION => SENSOR_CALIBRATION_LEN,
        request::StartStreaming::MSG_TYPE => request::StartStreaming::BODY_LEN,
        request::StopStreaming::MSG_TYPE => request::StopStreaming::BODY_LEN,
        request::Identify::MSG_TYPE => request::Identify::BODY_LEN,
        request::SetName::MSG_TYPE => request::SetName::BODY_LEN,
        request::CalibrateGyroBias::MSG_TYPE => request::CalibrateGyroBias::BODY_LEN,
        request::SetTime::MSG_TYPE => request::SetTime::BODY_LEN,
        request::GetInfo::MSG_TYPE => request::GetInfo::BODY_LEN,
        request::Reboot::MSG_TYPE => request::Reboot::BODY_LEN,
        request::ReadCalibration::MSG_TYPE => request::ReadCalibration::BODY_LEN,
        request::WriteCalibration::MSG_TYPE => request::WriteCalibration::BODY_LEN,
        request::ClearCalibration::MSG_TYPE => request::ClearCalibration::BODY_LEN,
        request::StartCalibrationMotion::MSG_TYPE => request::StartCalibrationMotion::BODY_LEN,
        _ => return None,
    })
}

impl Message {
    /// The type byte.
    pub const fn msg_type(&self) -> u8 {
        match self {
            Self::Hello(_) => msg_type::HELLO,
            Self::Sample(_) => msg_type::SAMPLE,
            Self::RawSample(_) => msg_type::RAW_SAMPLE,
            Self::Status(_) => msg_type::STATUS,
            Self::Ack(_) => msg_type::ACK,
            Self::Nack(_) => msg_type::NACK,
            Self::Calibration(_) => msg_type::CALIBRATION,
            Self::Command(c) => c.action.msg_type(),
        }
    }

    /// The payload length (type byte + body).
    pub const fn payload_len(&self) -> usize {
        match body_len(self.msg_type()) {
            Some(len) => 1 + len,
            None => 1, // unreachable: every variant has a known type
        }
    }

    /// Writes the payload (type byte + body) into `out`; returns its length.
    pub fn encode_payload(&self, out: &mut [u8]) -> Result<usize, EncodeError> {
        let len = self.payload_len();
        let out = out.get_mut(..len).ok_or(EncodeError::BufferTooSmall)?;
        let mut w = Sink::new(out);
        w.u8(self.msg_type());
        self.write_body(&mut w);
        debug_assert_eq!(w.written(), len);
        Ok(len)
    }

    /// The bytes the encoder writes for this message's body, counted by running it into a
    /// sink with no room (which drops every byte and counts it): the length constants are
    /// tested against this, not against themselves.
    #[cfg(test)]
    pub(crate) fn written_body_len(&self) -> usize {
        let mut w = Sink::new(&mut []);
        self.write_body(&mut w);
        w.written()
    }

    fn write_body(&self, w: &mut Sink<'_>) {
        match self {
            Self::Hello(h) => {
                w.u16(h.protocol_version);
                w.u8(h.firmware.major);
                w.u8(h.firmware.minor);
                w.u8(h.firmware.patch);
                w.bytes(&h.board_id.0);
                w.u8(h.sensors.0);
                w.u16(h.rate_hz);
                w.u16(h.max_rate_hz);
                w.u8(h.streams.0);
                w.u16(h.scales.accel_ug_per_lsb);
                w.u32(h.scales.gyro_urad_s_per_lsb);
                w.u16(h.scales.gyro_zero_counts);
                w.u16(h.scales.mag_counts_per_gauss);
                w.bytes(&h.name.to_wire());
            }
            Self::Sample(s) => {
                w.u8(s.seq);
                w.u32(s.t_micros);
                let packed = s.world_from_sensor.bits() | (u64::from(s.flags.0 & 0x0F) << 44);
                w.bytes(&packed.to_le_bytes()[..6]);
            }
            Self::RawSample(r) => {
                w.u8(r.seq);
                w.u32(r.t_micros);
                r.accel.iter().for_each(|&v| w.i16(v));
                r.gyro.iter().for_each(|&v| w.u16(v));
                r.mag.iter().for_each(|&v| w.i16(v));
            }
            Self::Status(s) => {
                w.u32(s.t_micros);
                w.u16(s.battery_mv);
                w.i16(s.temperature_centi_c);
                w.u16(s.bus_errors);
                w.u16(s.overruns);
                w.u16(s.dropped_samples);
                w.u16(s.rx_errors);
            }
            Self::Ack(a) => {
                w.u8(a.command_id);
                w.u8(a.command_type);
                w.u32(a.t_micros);
            }
            Self::Nack(n) => {
                w.u8(n.command_id);
                w.u8(n.command_type);
                w.u8(n.reason.code());
            }
            Self::Calibration(cal) => w.bytes(&cal.to_bytes()),
            Self::Command(c) => {
                w.u8(c.id);
                match c.action {
                    Action::StartStreaming { rate_hz, streams } => {
                        w.u16(rate_hz);
                        w.u8(streams.0);
                    }
                    Action::Identify { duration_ms }
                    | Action::CalibrateGyroBias { duration_ms }
                    | Action::StartCalibrationMotion { duration_ms } => {
                        w.u16(duration_ms);
                    }
                    Action::SetName(name) => w.bytes(&name.to_wire()),
                    Action::SetTime { t_micros } => w.u32(t_micros),
                    Action::WriteCalibration(cal) => w.bytes(&cal.to_bytes()),
                    Action::StopStreaming
                    | Action::GetInfo
                    | Action::Reboot
                    | Action::ReadCalibration
                    | Action::ClearCalibration => {}
                }
            }
        }
    }

    /// Decodes a payload (type byte + body, CRC already checked and removed).
    pub fn decode_payload(payload: &[u8]) -> Result<Self, MessageError> {
        let (&ty, body) = payload.split_first().ok_or(MessageError::Empty)?;
        let expected = body_len(ty).ok_or(MessageError::UnknownType(ty))?;
        if body.len() != expected {
            return Err(MessageError::BadLength {
                msg_type: ty,
                len: body.len().min(255) as u8,
            });
        }
        let invalid = MessageError::InvalidField { msg_type: ty };
        let mut r = Cursor::new(body);
        let message = match ty {
            msg_type::HELLO => Self::Hello(Hello {
                protocol_version: r.u16(),
                firmware: FirmwareVersion {
                    major: r.u8(),
                    minor: r.u8(),
                    patch: r.u8(),
                },
                board_id: BoardId(r.array()),
                sensors: Sensors(r.u8()),
                rate_hz: r.u16(),
                max_rate_hz: r.u16(),
                streams: Streams(r.u8()),
                scales: RawScales {
                    accel_ug_per_lsb: r.u16(),
                    gyro_urad_s_per_lsb: r.u32(),
                    gyro_zero_counts: r.u16(),
                    mag_counts_per_gauss: r.u16(),
                },
                name: Name::from_wire(r.array()).ok_or(invalid)?,
            }),
            msg_type::SAMPLE => {
                let seq = r.u8();
                let t_micros = r.u32();
                let six: [u8; 6] = r.array();
                let mut eight = [0u8; 8];
                eight[..6].copy_from_slice(&six);
                let packed = u64::from_le_bytes(eight);
                Self::Sample(Sample {
                    seq,
                    t_micros,
                    world_from_sensor: PackedQuaternion::from_bits(packed),
                    flags: SampleFlags((packed >> 44) as u8 & 0x0F),
                })
            }
            msg_type::RAW_SAMPLE => Self::RawSample(RawSample {
                seq: r.u8(),
                t_micros: r.u32(),
                accel: [r.i16(), r.i16(), r.i16()],
                gyro: [r.u16(), r.u16(), r.u16()],
                mag: [r.i16(), r.i16(), r.i16()],
            }),
            msg_type::STATUS => Self::Status(Status {
                t_micros: r.u32(),
                battery_mv: r.u16(),
                temperature_centi_c: r.i16(),
                bus_errors: r.u16(),
                overruns: r.u16(),
                dropped_samples: r.u16(),
                rx_errors: r.u16(),
            }),
            msg_type::ACK => Self::Ack(Ack {
                command_id: r.u8(),
                command_type: r.u8(),
                t_micros: r.u32(),
            }),
            msg_type::NACK => Self::Nack(Nack {
                command_id: r.u8(),
                command_type: r.u8(),
                reason: NackReason::from_code(r.u8()),
            }),
            msg_type::CALIBRATION => Self::Calibration(SensorCalibration::from_bytes(&r.array())),
            _ => {
                let id = r.u8();
                let action = match ty {
                    msg_type::START_STREAMING => Action::StartStreaming {
                        rate_hz: r.u16(),
                        streams: Streams(r.u8()),
                    },
                    msg_type::STOP_STREAMING => Action::StopStreaming,
                    msg_type::IDENTIFY => Action::Identify {
                        duration_ms: r.u16(),
                    },
                    msg_type::SET_NAME => {
                        Action::SetName(Name::from_wire(r.array()).ok_or(invalid)?)
                    }
                    msg_type::CALIBRATE_GYRO_BIAS => Action::CalibrateGyroBias {
                        duration_ms: r.u16(),
                    },
                    msg_type::SET_TIME => Action::SetTime { t_micros: r.u32() },
                    msg_type::GET_INFO => Action::GetInfo,
                    msg_type::REBOOT => Action::Reboot,
                    msg_type::READ_CALIBRATION => Action::ReadCalibration,
                    msg_type::WRITE_CALIBRATION => {
                        Action::WriteCalibration(SensorCalibration::from_bytes(&r.array()))
                    }
                    msg_type::CLEAR_CALIBRATION => Action::ClearCalibration,
                    msg_type::START_CALIBRATION_MOTION => Action::StartCalibrationMotion {
                        duration_ms: r.u16(),
                    },
                    other => return Err(MessageError::UnknownType(other)),
                };
                Self::Command(Command { id, action })
            }
        };
        Ok(message)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::request::{self, Request};

    /// One value of every message type, every command included.
    fn one_of_each() -> [Message; 19] {
        let command = |action| Message::Command(Command { id: 3, action });
        let name = Name::new("hand-R").unwrap_or_default();
        let calibration = SensorCalibration {
            parts: CalibrationParts::ALL,
            gyro_zero_q8: [128, -64, 0],
            mag_soft_iron_q14: [1638, -819, 0, 82, -41, 0],
            ..SensorCalibration::NONE
        };
        [
            Message::Hello(Hello {
                protocol_version: crate::PROTOCOL_VERSION,
                firmware: FirmwareVersion::default(),
                board_id: BoardId([7; 12]),
                sensors: Sensors::PRESENT,
                rate_hz: 200,
                max_rate_hz: 400,
                streams: Streams::ORIENTATION,
                scales: RawScales::default(),
                name,
            }),
            Message::Sample(Sample {
                seq: 1,
                t_micros: 2,
                world_from_sensor: PackedQuaternion::IDENTITY,
                flags: SampleFlags::REST,
            }),
            Message::RawSample(RawSample {
                seq: 1,
                t_micros: 2,
                accel: [1, -2, 3],
                gyro: [1526; 3],
                mag: [-4, 5, -6],
            }),
            Message::Status(Status::default()),
            Message::Ack(Ack {
                command_id: 1,
                command_type: msg_type::SET_TIME,
                t_micros: 9,
            }),
            Message::Nack(Nack {
                command_id: 1,
                command_type: msg_type::SET_TIME,
                reason: NackReason::Busy,
            }),
            Message::Calibration(calibration),
            command(Action::StartStreaming {
                rate_hz: 200,
                streams: Streams::RAW,
            }),
            command(Action::StopStreaming),
            command(Action::Identify { duration_ms: 5 }),
            command(Action::SetName(name)),
            command(Action::CalibrateGyroBias { duration_ms: 5 }),
            command(Action::SetTime { t_micros: 5 }),
            command(Action::GetInfo),
            command(Action::Reboot),
            command(Action::ReadCalibration),
            command(Action::WriteCalibration(calibration)),
            command(Action::ClearCalibration),
            command(Action::StartCalibrationMotion { duration_ms: 5 }),
        ]
    }

    /// The constant declared with the message's type (not via [`body_len`]).
    fn declared_len(message: &Message) -> usize {
        match message {
            Message::Hello(_) => Hello::BODY_LEN,
            Message::Sample(_) => Sample::BODY_LEN,
            Message::RawSample(_) => RawSample::BODY_LEN,
            Message::Status(_) => Status::BODY_LEN,
            Message::Ack(_) => Ack::BODY_LEN,
            Message::Nack(_) => Nack::BODY_LEN,
            Message::Calibration(_) => SENSOR_CALIBRATION_LEN,
            Message::Command(c) => match c.action {
                Action::StartStreaming { .. } => request::StartStreaming::BODY_LEN,
                Action::StopStreaming => request::StopStreaming::BODY_LEN,
                Action::Identify { .. } => request::Identify::BODY_LEN,
                Action::SetName(_) => request::SetName::BODY_LEN,
                Action::CalibrateGyroBias { .. } => request::CalibrateGyroBias::BODY_LEN,
                Action::SetTime { .. } => request::SetTime::BODY_LEN,
                Action::GetInfo => request::GetInfo::BODY_LEN,
                Action::Reboot => request::Reboot::BODY_LEN,
                Action::ReadCalibration => request::ReadCalibration::BODY_LEN,
                Action::WriteCalibration(_) => request::WriteCalibration::BODY_LEN,
                Action::ClearCalibration => request::ClearCalibration::BODY_LEN,
                Action::StartCalibrationMotion { .. } => request::StartCalibrationMotion::BODY_LEN,
            },
        }
    }

    #[test]
    fn declared_lengths_are_what_the_encoder_writes() {
        for message in one_of_each() {
            let written = message.written_body_len();
            assert_eq!(declared_len(&message), written, "{message:?}");
            assert_eq!(body_len(message.msg_type()), Some(written), "{message:?}");
            // And the encoded payload decodes back with that length checked.
            let mut payload = [0u8; MAX_PAYLOAD_LEN];
            let n = message.encode_payload(&mut payload).unwrap_or(0);
            assert_eq!(n, 1 + written);
            assert_eq!(Message::decode_payload(&payload[..n]), Ok(message));
        }
    }

    #[test]
    fn every_known_type_has_a_value_in_the_length_test() {
        let tested: [u8; 19] = one_of_each().map(|m| m.msg_type());
        for ty in 0..=u8::MAX {
            assert_eq!(
                body_len(ty).is_some(),
                tested.contains(&ty),
                "type 0x{ty:02x}: a length without a tested value, or a value of an unknown type"
            );
        }
    }

    #[test]
    fn a_body_one_byte_off_its_declared_length_is_refused() {
        let mut payload = [0u8; MAX_PAYLOAD_LEN];
        let hello = one_of_each()[0];
        let n = hello.encode_payload(&mut payload).unwrap_or(0);
        for len in [n - 1, n + 1] {
            assert_eq!(
                Message::decode_payload(&payload[..len]),
                Err(MessageError::BadLength {
                    msg_type: msg_type::HELLO,
                    len: (len - 1) as u8
                })
            );
        }
    }
}
