//! The calibration record a board keeps in its non-volatile storage (the blue pill's last
//! flash page, the QEMU board's reset-surviving RAM), and the board's storage interface.
//!
//! Record, 46 bytes (even, for the STM32F1's half-word flash programming), little-endian:
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 4 | magic `UBKC` |
//! | 4 | 2 | record version, [`RECORD_VERSION`] |
//! | 6 | 37 | [`SensorCalibration`] in its wire layout (`PROTOCOL.md` §3.7) |
//! | 43 | 1 | reserved, 0 |
//! | 44 | 2 | CRC-16/IBM-3740 of bytes 0..44 (the protocol's CRC) |
//!
//! All 0xFF (erased flash) or all 0x00 (cleared RAM) is an empty store, not a fault.

use ubk_proto::calibration::SENSOR_CALIBRATION_LEN;
use ubk_proto::{SensorCalibration, crc16};

/// Bytes of a stored calibration record.
pub const RECORD_LEN: usize = 46;
/// The record's first four bytes.
pub const RECORD_MAGIC: [u8; 4] = *b"UBKC";
/// The record layout's version; a record of another version is refused at boot.
pub const RECORD_VERSION: u16 = 1;

const BODY_AT: usize = 6;
const CRC_AT: usize = RECORD_LEN - 2;

/// Why the board's storage did not do what was asked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StorageFault {
    /// The board has no non-volatile storage: a calibration lasts until reset.
    NoStorage,
    /// Reading, erasing, programming or verifying failed.
    Failed,
}

/// Why a stored record is refused (the board then runs uncalibrated and says so in its
/// hello).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecordError {
    /// The first bytes are not [`RECORD_MAGIC`].
    BadMagic,
    /// The CRC does not match the contents.
    BadCrc,
    /// The record was written by a firmware with another [`RECORD_VERSION`].
    BadVersion(u16),
    /// The values fail [`SensorCalibration::check`].
    Invalid,
}

/// The record for `calibration`.
pub fn encode_record(calibration: &SensorCalibration) -> [u8; RECORD_LEN] {
    let mut out = [0u8; RECORD_LEN];
    out[..4].copy_from_slice(&RECORD_MAGIC);
    out[4..BODY_AT].copy_from_slice(&RECORD_VERSION.to_le_bytes());
    out[BODY_AT..BODY_AT + SENSOR_CALIBRATION_LEN].copy_from_slice(&calibration.to_bytes());
    let crc = crc16(&out[..CRC_AT]);
    out[CRC_AT..].copy_from_slice(&crc.to_le_bytes());
    out
}

/// The calibration in a stored record: `Ok(None)` for an empty store.
pub fn decode_record(record: &[u8; RECORD_LEN]) -> Result<Option<SensorCalibration>, RecordError> {
    if record.iter().all(|&b| b == 0xFF) || record.iter().all(|&b| b == 0) {
        return Ok(None);
    }
    if record[..4] != RECORD_MAGIC {
        return Err(RecordError::BadMagic);
    }
    if crc16(&record[..CRC_AT]).to_le_bytes() != record[CRC_AT..] {
        return Err(RecordError::BadCrc);
    }
    let version = u16::from_le_bytes([record[4], record[5]]);
    if version != RECORD_VERSION {
        return Err(RecordError::BadVersion(version));
    }
    let mut body = [0u8; SENSOR_CALIBRATION_LEN];
    body.copy_from_slice(&record[BODY_AT..BODY_AT + SENSOR_CALIBRATION_LEN]);
    let calibration = SensorCalibration::from_bytes(&body);
    calibration.check().map_err(|_| RecordError::Invalid)?;
    Ok(Some(calibration))
}

#[cfg(test)]
mod tests {
    use super::*;
    use ubk_proto::CalibrationParts;

    fn calibration() -> SensorCalibration {
        SensorCalibration {
            parts: CalibrationParts::GYRO | CalibrationParts::MAG,
            gyro_zero_q8: [100, -3, 7],
            mag_offset_q4: [800, -16, 0],
            mag_soft_iron_q14: [500, -200, 0, 30, 0, -10],
            ..SensorCalibration::NONE
        }
    }

    #[test]
    fn records_roundtrip_and_empty_stores_are_empty() {
        let record = encode_record(&calibration());
        assert_eq!(decode_record(&record), Ok(Some(calibration())));
        assert_eq!(&record[..4], b"UBKC");
        assert_eq!(decode_record(&[0xFF; RECORD_LEN]), Ok(None));
        assert_eq!(decode_record(&[0; RECORD_LEN]), Ok(None));
    }

    #[test]
    fn damaged_foreign_or_invalid_records_are_refused() {
        let good = encode_record(&calibration());
        // Any single flipped bit: caught (by the magic or the CRC).
        for byte in 0..RECORD_LEN {
            for bit in 0..8 {
                let mut bad = good;
                bad[byte] ^= 1 << bit;
                assert!(decode_record(&bad).is_err(), "byte {byte} bit {bit}");
            }
        }
        let mut magic = good;
        magic[0] = b'X';
        assert_eq!(decode_record(&magic), Err(RecordError::BadMagic));
        // Another layout version with a valid CRC.
        let mut other = good;
        other[4] = 2;
        let crc = crc16(&other[..CRC_AT]).to_le_bytes();
        other[CRC_AT..].copy_from_slice(&crc);
        assert_eq!(decode_record(&other), Err(RecordError::BadVersion(2)));
        // Intact, but values a board must not apply.
        let invalid = SensorCalibration {
            parts: CalibrationParts::ACCEL,
            accel_scale_q14: [-16_000, 0, 0],
            ..SensorCalibration::NONE
        };
        assert_eq!(
            decode_record(&encode_record(&invalid)),
            Err(RecordError::Invalid)
        );
    }
}
