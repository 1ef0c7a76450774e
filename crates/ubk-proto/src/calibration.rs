//! A board's own sensor calibration ([`SensorCalibration`]): fixed point, one message body.
//!
//! The board applies it before fusion (the conversion is [`crate::si::Converter`]); the raw
//! stream keeps the sensors' counts as read, so a host can fit a new calibration from it
//! and re-fuse a recording with the calibration the board had (the board sends it in a
//! [`Message::Calibration`](crate::Message::Calibration) on
//! [`Action::ReadCalibration`](crate::Action::ReadCalibration)).
//!
//! Resolutions (every field an `i16`):
//!
//! | field | value |
//! |---|---|
//! | `gyro_zero_q8` | zero-rate count − [`RawScales::gyro_zero_counts`](crate::RawScales), in 1/256 ADC count |
//! | `accel_offset_q4`, `mag_offset_q4` | offset in counts, 1/16 count |
//! | `accel_scale_q14` | scale − 1, in 2⁻¹⁴ |
//! | `mag_soft_iron_q14` | symmetric `M − I` (xx, yy, zz, xy, xz, yz), in 2⁻¹⁴ |
//!
//! All zeros is the identity, so the fields of a part that is not marked valid are zeros.

use core::fmt;

use crate::message::CalibrationParts;

/// Bytes of a [`SensorCalibration`] on the wire (and in a board's stored record): the
/// `parts` byte, then 18 `i16` fields (gyro zero, accel offset, accel scale and mag offset
/// with 3 each, soft iron with 6). Derived from the fields, so the decoder's length check
/// (`PROTOCOL.md` §3.7: 37) cannot drift from the encoder.
pub const SENSOR_CALIBRATION_LEN: usize = size_of::<u8>() + (4 * 3 + 6) * size_of::<i16>();

/// Fractional bits of the gyro zero rate (1/256 ADC count).
pub const GYRO_ZERO_FRAC_BITS: u32 = 8;
/// Fractional bits of the accelerometer and magnetometer offsets (1/16 count).
pub const OFFSET_FRAC_BITS: u32 = 4;
/// Fractional bits of the scale and soft-iron entries (2⁻¹⁴).
pub const SCALE_FRAC_BITS: u32 = 14;

/// Smallest and largest accepted accelerometer scale and soft-iron diagonal.
pub const SCALE_RANGE: (f32, f32) = (0.5, 2.0);
/// Largest accepted magnitude of a soft-iron off-diagonal entry.
pub const MAX_SOFT_IRON_OFF_DIAGONAL: f32 = 0.5;

const ONE_Q14: i64 = 1 << SCALE_FRAC_BITS;

/// A board's sensor calibration, as the protocol carries it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SensorCalibration {
    /// Which parts the board applies; the fields of the others are ignored (and sent as 0).
    pub parts: CalibrationParts,
    /// Gyro zero-rate count per axis minus the nominal zero of the [`crate::RawScales`],
    /// 1/256 ADC count.
    pub gyro_zero_q8: [i16; 3],
    /// Accelerometer offset per axis, 1/16 count (subtracted from the counts).
    pub accel_offset_q4: [i16; 3],
    /// Accelerometer scale per axis minus 1, 2⁻¹⁴.
    pub accel_scale_q14: [i16; 3],
    /// Magnetometer hard-iron offset per axis, 1/16 count (subtracted from the counts).
    pub mag_offset_q4: [i16; 3],
    /// Magnetometer soft-iron matrix minus identity, symmetric: xx, yy, zz, xy, xz, yz, 2⁻¹⁴.
    pub mag_soft_iron_q14: [i16; 6],
}

/// Why a calibration is refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum CalibrationError {
    /// A parts bit this protocol version does not define is set.
    UnknownParts,
    /// A value handed to [`SensorCalibration::from_values`] is NaN or infinite.
    NotFinite,
    /// A value does not fit its fixed-point field.
    OutOfRange,
    /// An accelerometer scale or soft-iron diagonal outside [`SCALE_RANGE`], or a soft-iron
    /// off-diagonal entry larger than [`MAX_SOFT_IRON_OFF_DIAGONAL`].
    BadScale,
    /// The soft-iron matrix is not positive definite (it would mirror or flatten the field).
    NotPositiveDefinite,
}

impl fmt::Display for CalibrationError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::UnknownParts => "unknown calibration part bits",
            Self::NotFinite => "a calibration value is not finite",
            Self::OutOfRange => "a calibration value does not fit its fixed-point field",
            Self::BadScale => "a scale or soft-iron entry is out of range",
            Self::NotPositiveDefinite => "the soft-iron matrix is not positive definite",
        })
    }
}

impl core::error::Error for CalibrationError {}

/// A calibration in physical values (counts and factors), to and from the fixed point.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CalibrationValues {
    /// Gyro zero-rate count per axis (absolute ADC counts), if calibrated.
    pub gyro_zero_counts: Option<[f32; 3]>,
    /// Accelerometer offset (counts) and per-axis scale, if calibrated.
    pub accel: Option<([f32; 3], [f32; 3])>,
    /// Magnetometer hard-iron offset (counts) and the symmetric soft-iron matrix (row major;
    /// the upper triangle is used), if calibrated.
    pub mag: Option<([f32; 3], [[f32; 3]; 3])>,
}

fn quantize(v: f32, frac_bits: u32) -> Result<i16, CalibrationError> {
    if !v.is_finite() {
        return Err(CalibrationError::NotFinite);
    }
    let q = libm::roundf(v * (1u32 << frac_bits) as f32);
    if q < f32::from(i16::MIN) || q > f32::from(i16::MAX) {
        return Err(CalibrationError::OutOfRange);
    }
    Ok(q as i16)
}

fn dequantize(q: i16, frac_bits: u32) -> f32 {
    f32::from(q) / (1u32 << frac_bits) as f32
}

impl SensorCalibration {
    /// No part calibrated: the board converts with its nominal scales alone.
    pub const NONE: Self = Self {
        parts: CalibrationParts::EMPTY,
        gyro_zero_q8: [0; 3],
        accel_offset_q4: [0; 3],
        accel_scale_q14: [0; 3],
        mag_offset_q4: [0; 3],
        mag_soft_iron_q14: [0; 6],
    };

    /// Quantises `values` (`gyro_zero_counts` is the nominal zero of the board's
    /// [`crate::RawScales`]) and checks the result as a board does.
    pub fn from_values(
        values: &CalibrationValues,
        gyro_zero_counts: u16,
    ) -> Result<Self, CalibrationError> {
        let mut cal = Self::NONE;
        if let Some(zero) = values.gyro_zero_counts {
            for (q, z) in cal.gyro_zero_q8.iter_mut().zip(zero) {
                *q = quantize(z - f32::from(gyro_zero_counts), GYRO_ZERO_FRAC_BITS)?;
            }
            cal.parts = cal.parts | CalibrationParts::GYRO;
        }
        if let Some((offset, scale)) = values.accel {
            for axis in 0..3 {
                cal.accel_offset_q4[axis] = quantize(offset[axis], OFFSET_FRAC_BITS)?;
                cal.accel_scale_q14[axis] = quantize(scale[axis] - 1.0, SCALE_FRAC_BITS)?;
            }
            cal.parts = cal.parts | CalibrationParts::ACCEL;
        }
        if let Some((offset, m)) = values.mag {
            for (q, o) in cal.mag_offset_q4.iter_mut().zip(offset) {
                *q = quantize(o, OFFSET_FRAC_BITS)?;
            }
            let entries = [
                m[0][0] - 1.0,
                m[1][1] - 1.0,
                m[2][2] - 1.0,
                m[0][1],
                m[0][2],
                m[1][2],
            ];
            for (q, v) in cal.mag_soft_iron_q14.iter_mut().zip(entries) {
                *q = quantize(v, SCALE_FRAC_BITS)?;
            }
            cal.parts = cal.parts | CalibrationParts::MAG;
        }
        cal.check()?;
        Ok(cal)
    }

    /// The physical values of the valid parts (`gyro_zero_counts`: the nominal zero).
    pub fn values(&self, gyro_zero_counts: u16) -> CalibrationValues {
        let d = dequantize;
        CalibrationValues {
            gyro_zero_counts: self.parts.contains(CalibrationParts::GYRO).then(|| {
                self.gyro_zero_q8
                    .map(|q| f32::from(gyro_zero_counts) + d(q, GYRO_ZERO_FRAC_BITS))
            }),
            accel: self.parts.contains(CalibrationParts::ACCEL).then(|| {
                (
                    self.accel_offset_q4.map(|q| d(q, OFFSET_FRAC_BITS)),
                    self.accel_scale_q14.map(|q| 1.0 + d(q, SCALE_FRAC_BITS)),
                )
            }),
            mag: self.parts.contains(CalibrationParts::MAG).then(|| {
                (
                    self.mag_offset_q4.map(|q| d(q, OFFSET_FRAC_BITS)),
                    self.soft_iron_q14()
                        .map(|row| row.map(|q| q as f32 / ONE_Q14 as f32)),
                )
            }),
        }
    }

    /// The soft-iron matrix `M` (identity added), row major, in 2⁻¹⁴.
    pub fn soft_iron_q14(&self) -> [[i32; 3]; 3] {
        const ONE: i32 = 1 << SCALE_FRAC_BITS;
        let [xx, yy, zz, xy, xz, yz] = self.mag_soft_iron_q14.map(i32::from);
        [[ONE + xx, xy, xz], [xy, ONE + yy, yz], [xz, yz, ONE + zz]]
    }

    /// Whether a board accepts this calibration: known part bits; for the valid parts,
    /// scales and soft-iron entries in range and a positive definite soft-iron matrix.
    /// Integer arithmetic only, so the board and the host agree.
    pub fn check(&self) -> Result<(), CalibrationError> {
        if self.parts.0 & !CalibrationParts::ALL.0 != 0 {
            return Err(CalibrationError::UnknownParts);
        }
        let lo = (SCALE_RANGE.0 * ONE_Q14 as f32) as i64;
        let hi = (SCALE_RANGE.1 * ONE_Q14 as f32) as i64;
        let in_scale = |v: i64| (lo..=hi).contains(&v);
        if self.parts.contains(CalibrationParts::ACCEL)
            && !self
                .accel_scale_q14
                .iter()
                .all(|&s| in_scale(ONE_Q14 + i64::from(s)))
        {
            return Err(CalibrationError::BadScale);
        }
        if self.parts.contains(CalibrationParts::MAG) {
            let m = self.soft_iron_q14().map(|row| row.map(i64::from));
            let off = (MAX_SOFT_IRON_OFF_DIAGONAL * ONE_Q14 as f32) as i64;
            let diagonal_ok = (0..3).all(|i| in_scale(m[i][i]));
            let off_ok = [m[0][1], m[0][2], m[1][2]].iter().all(|v| v.abs() <= off);
            if !diagonal_ok || !off_ok {
                return Err(CalibrationError::BadScale);
            }
            // Sylvester's criterion: every leading principal minor positive. Entries are
            // below 2^16, so the 3×3 determinant stays below 2^51.
            let minor2 = m[0][0] * m[1][1] - m[0][1] * m[0][1];
            let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[1][2])
                - m[0][1] * (m[0][1] * m[2][2] - m[1][2] * m[0][2])
                + m[0][2] * (m[0][1] * m[1][2] - m[1][1] * m[0][2]);
            if minor2 <= 0 || det <= 0 {
                return Err(CalibrationError::NotPositiveDefinite);
            }
        }
        Ok(())
    }

    /// The wire bytes: parts (u8), then gyro zero, accel offset, accel scale, mag offset
    /// (3 × i16 each), soft iron (6 × i16), all little-endian.
    pub fn to_bytes(&self) -> [u8; SENSOR_CALIBRATION_LEN] {
        let mut out = [0u8; SENSOR_CALIBRATION_LEN];
        out[0] = self.parts.0;
        let fields = self
            .gyro_zero_q8
            .iter()
            .chain(&self.accel_offset_q4)
            .chain(&self.accel_scale_q14)
            .chain(&self.mag_offset_q4)
            .chain(&self.mag_soft_iron_q14);
        for (dest, v) in out[1..].chunks_exact_mut(2).zip(fields) {
            dest.copy_from_slice(&v.to_le_bytes());
        }
        out
    }

    /// From the wire bytes of [`to_bytes`](Self::to_bytes) (any bytes decode; a board
    /// checks the result with [`check`](Self::check)).
    pub fn from_bytes(bytes: &[u8; SENSOR_CALIBRATION_LEN]) -> Self {
        let mut v = [0i16; 18];
        for (out, b) in v.iter_mut().zip(bytes[1..].chunks_exact(2)) {
            *out = i16::from_le_bytes([b[0], b[1]]);
        }
        let three = |at: usize| [v[at], v[at + 1], v[at + 2]];
        Self {
            parts: CalibrationParts(bytes[0]),
            gyro_zero_q8: three(0),
            accel_offset_q4: three(3),
            accel_scale_q14: three(6),
            mag_offset_q4: three(9),
            mag_soft_iron_q14: [v[12], v[13], v[14], v[15], v[16], v[17]],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn values() -> CalibrationValues {
        CalibrationValues {
            gyro_zero_counts: Some([1526.5, 1520.25, 1530.0]),
            accel: Some(([2.5, -3.0, 10.0], [1.01, 0.99, 1.0])),
            mag: Some((
                [120.0, -40.5, 300.0],
                [[1.1, 0.05, -0.02], [0.05, 0.95, 0.01], [-0.02, 0.01, 1.0]],
            )),
        }
    }

    #[test]
    fn values_roundtrip_through_the_fixed_point() {
        let cal = SensorCalibration::from_values(&values(), 1526);
        let Ok(cal) = cal else {
            panic!("{cal:?}");
        };
        assert_eq!(cal.parts, CalibrationParts::ALL);
        assert_eq!(cal.gyro_zero_q8, [128, -1472, 1024]);
        assert_eq!(SensorCalibration::from_bytes(&cal.to_bytes()), cal);
        let back = cal.values(1526);
        assert_eq!(back.gyro_zero_counts, values().gyro_zero_counts);
        let (Some((_, scale)), Some((_, m))) = (back.accel, back.mag) else {
            panic!("parts lost");
        };
        assert!((scale[0] - 1.01).abs() < 1e-4);
        assert!((m[0][1] - 0.05).abs() < 1e-4 && m[1][0] == m[0][1]);
    }

    #[test]
    fn bad_values_are_refused() {
        let with = |f: fn(&mut CalibrationValues)| {
            let mut v = values();
            f(&mut v);
            SensorCalibration::from_values(&v, 1526)
        };
        assert_eq!(
            with(|v| v.gyro_zero_counts = Some([f32::NAN, 0.0, 0.0])),
            Err(CalibrationError::NotFinite)
        );
        assert_eq!(
            with(|v| v.accel = Some(([5000.0, 0.0, 0.0], [1.0; 3]))),
            Err(CalibrationError::OutOfRange)
        );
        assert_eq!(
            with(|v| v.accel = Some(([0.0; 3], [0.3, 1.0, 1.0]))),
            Err(CalibrationError::BadScale)
        );
        // Diagonal and off-diagonal in range, but the matrix is singular (eigenvalues 1.5, 0, 0).
        let indefinite = [[0.5, 0.5, 0.5], [0.5, 0.5, 0.5], [0.5, 0.5, 0.5]];
        let mut v = values();
        v.mag = Some(([0.0; 3], indefinite));
        assert_eq!(
            SensorCalibration::from_values(&v, 1526),
            Err(CalibrationError::NotPositiveDefinite)
        );
        let unknown = SensorCalibration {
            parts: CalibrationParts(0x08),
            ..SensorCalibration::NONE
        };
        assert_eq!(unknown.check(), Err(CalibrationError::UnknownParts));
        assert_eq!(SensorCalibration::NONE.check(), Ok(()));
    }
}
