//! The raw-sample replay format read by the QEMU board (and written by host tools).
//!
//! A file is a 12-byte header followed by fixed 20-byte records, all little-endian:
//!
//! | offset | header field | |
//! |---|---|---|
//! | 0 | magic `UBKR` | 4 bytes |
//! | 4 | format version, 1 | u16 |
//! | 6 | sample rate, Hz | u16 |
//! | 8 | record count | u32 |
//!
//! | offset | record field | |
//! |---|---|---|
//! | 0 | accelerometer counts x, y, z | 3 × i16 |
//! | 6 | gyro ADC counts x, y, z | 3 × u16 |
//! | 12 | magnetometer counts x, y, z | 3 × i16 |
//! | 18 | flags: bit 0 magnetometer reading present, bit 1 accelerometer fault, bit 2 gyro fault, bit 3 magnetometer fault | u8 |
//! | 19 | reserved, 0 | u8 |
//!
//! The fault bits let a replay exercise the degradation paths (a sensor that stops
//! answering) exactly as the real bus would.

/// Header magic.
pub const MAGIC: [u8; 4] = *b"UBKR";
/// Format version.
pub const VERSION: u16 = 1;
/// Header length in bytes.
pub const HEADER_LEN: usize = 12;
/// Record length in bytes.
pub const RECORD_LEN: usize = 20;

/// Record flag: the magnetometer reading is present.
pub const FLAG_MAG: u8 = 1 << 0;
/// Record flag: the accelerometer does not answer at this sample.
pub const FLAG_ACCEL_FAULT: u8 = 1 << 1;
/// Record flag: the gyro does not answer at this sample.
pub const FLAG_GYRO_FAULT: u8 = 1 << 2;
/// Record flag: the magnetometer does not answer at this sample.
pub const FLAG_MAG_FAULT: u8 = 1 << 3;

/// The file header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    /// Sample rate of the records, Hz.
    pub rate_hz: u16,
    /// Number of records that follow.
    pub count: u32,
}

/// Why a header or record did not parse.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum ReplayError {
    /// Not a replay file (magic) or another format version.
    BadHeader,
    /// Fewer bytes than a header or record.
    Truncated,
}

impl core::fmt::Display for ReplayError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::BadHeader => "not a ubk replay file of version 1",
            Self::Truncated => "replay data truncated",
        })
    }
}

impl core::error::Error for ReplayError {}

impl Header {
    /// The 12 header bytes.
    pub fn encode(&self) -> [u8; HEADER_LEN] {
        let mut b = [0u8; HEADER_LEN];
        b[..4].copy_from_slice(&MAGIC);
        b[4..6].copy_from_slice(&VERSION.to_le_bytes());
        b[6..8].copy_from_slice(&self.rate_hz.to_le_bytes());
        b[8..12].copy_from_slice(&self.count.to_le_bytes());
        b
    }

    /// Parses the first 12 bytes of `bytes`.
    pub fn decode(bytes: &[u8]) -> Result<Self, ReplayError> {
        let b = bytes.get(..HEADER_LEN).ok_or(ReplayError::Truncated)?;
        if b[..4] != MAGIC || u16::from_le_bytes([b[4], b[5]]) != VERSION {
            return Err(ReplayError::BadHeader);
        }
        Ok(Self {
            rate_hz: u16::from_le_bytes([b[6], b[7]]),
            count: u32::from_le_bytes([b[8], b[9], b[10], b[11]]),
        })
    }
}

/// One replayed sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Record {
    /// Accelerometer counts.
    pub accel: [i16; 3],
    /// Gyro ADC counts.
    pub gyro: [u16; 3],
    /// Magnetometer counts (meaningful when `flags & FLAG_MAG`).
    pub mag: [i16; 3],
    /// `FLAG_*` bits.
    pub flags: u8,
}

impl Record {
    /// The 20 record bytes.
    pub fn encode(&self) -> [u8; RECORD_LEN] {
        let mut b = [0u8; RECORD_LEN];
        for i in 0..3 {
            b[2 * i..2 * i + 2].copy_from_slice(&self.accel[i].to_le_bytes());
            b[6 + 2 * i..8 + 2 * i].copy_from_slice(&self.gyro[i].to_le_bytes());
            b[12 + 2 * i..14 + 2 * i].copy_from_slice(&self.mag[i].to_le_bytes());
        }
        b[18] = self.flags;
        b
    }

    /// Parses the first 20 bytes of `bytes`.
    pub fn decode(bytes: &[u8]) -> Result<Self, ReplayError> {
        let b = bytes.get(..RECORD_LEN).ok_or(ReplayError::Truncated)?;
        let i16_at = |o: usize| i16::from_le_bytes([b[o], b[o + 1]]);
        let u16_at = |o: usize| u16::from_le_bytes([b[o], b[o + 1]]);
        Ok(Self {
            accel: [i16_at(0), i16_at(2), i16_at(4)],
            gyro: [u16_at(6), u16_at(8), u16_at(10)],
            mag: [i16_at(12), i16_at(14), i16_at(16)],
            flags: b[18],
        })
    }
}

/// One sample in SI units, as a dataset or a simulator gives it (sensor axes).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SiSample {
    /// Angular rate, rad/s.
    pub gyro_rad_s: [f32; 3],
    /// Specific force, m/s².
    pub accel_m_s2: [f32; 3],
    /// Magnetic field, µT.
    pub mag_ut: [f32; 3],
}

/// ADXL345 full resolution at ±16 g: 13-bit counts.
const ACCEL_RANGE: (i32, i32) = (-4096, 4095);
/// The 12-bit ADC.
const GYRO_RANGE: (i32, i32) = (0, 4095);
/// HMC5843's 12-bit converter (−4096 is reserved for overflow).
const MAG_RANGE: (i32, i32) = (-2048, 2047);

fn to_counts(v: f32, per_count: f32, offset: i32, range: (i32, i32)) -> i32 {
    let x = v / per_count;
    // Round half away from zero without libm; `as` saturates.
    let r = if x >= 0.0 {
        (x + 0.5) as i32
    } else {
        (x - 0.5) as i32
    };
    r.saturating_add(offset).clamp(range.0, range.1)
}

/// The raw counts the board's sensors would report for `s`, quantised with `scales`
/// (the inverse of [`crate::convert::SiScales`], rounded to the nearest count and
/// clamped to each part's range). `with_mag` sets [`FLAG_MAG`].
pub fn record_from_si(s: &SiSample, scales: &crate::convert::SiScales, with_mag: bool) -> Record {
    let zero = i32::from(scales.gyro_zero_counts);
    let accel = s
        .accel_m_s2
        .map(|v| to_counts(v, scales.accel_m_s2_per_lsb, 0, ACCEL_RANGE) as i16);
    let gyro = s
        .gyro_rad_s
        .map(|v| to_counts(v, scales.gyro_rad_s_per_lsb, zero, GYRO_RANGE) as u16);
    let mag = if with_mag && scales.mag_micro_tesla_per_lsb > 0.0 {
        s.mag_ut
            .map(|v| to_counts(v, scales.mag_micro_tesla_per_lsb, 0, MAG_RANGE) as i16)
    } else {
        [0; 3]
    };
    Record {
        accel,
        gyro,
        mag,
        flags: if with_mag { FLAG_MAG } else { 0 },
    }
}

/// `samples` (period `src_period_secs`) linearly interpolated at `t_secs`; `None` past the end.
pub fn interpolate(samples: &[SiSample], src_period_secs: f64, t_secs: f64) -> Option<SiSample> {
    // Also rejects NaN.
    if src_period_secs.partial_cmp(&0.0) != Some(core::cmp::Ordering::Greater)
        || t_secs
            .partial_cmp(&0.0)
            .is_none_or(|o| o == core::cmp::Ordering::Less)
    {
        return None;
    }
    let pos = t_secs / src_period_secs;
    let i = pos as usize;
    let a = samples.get(i)?;
    let Some(b) = samples.get(i + 1) else {
        return (pos - i as f64 == 0.0).then_some(*a);
    };
    let w = (pos - i as f64) as f32;
    let lerp = |x: [f32; 3], y: [f32; 3]| [0, 1, 2].map(|k| x[k] + w * (y[k] - x[k]));
    Some(SiSample {
        gyro_rad_s: lerp(a.gyro_rad_s, b.gyro_rad_s),
        accel_m_s2: lerp(a.accel_m_s2, b.accel_m_s2),
        mag_ut: lerp(a.mag_ut, b.mag_ut),
    })
}

/// A synthetic motion for when no recorded data is at hand: the sensor turns about a slowly
/// wandering axis (up to ~1.5 rad/s per axis), with gravity and a 49 µT field (dip 60°)
/// rotated consistently into the sensor frame, and a small linear acceleration.
#[derive(Debug, Clone)]
pub struct Synthetic {
    /// `world_from_sensor`, w x y z.
    q: [f64; 4],
    t_secs: f64,
    dt_secs: f64,
}

impl Synthetic {
    /// A generator of samples every `1 / rate_hz` seconds.
    pub fn new(rate_hz: u16) -> Self {
        Self {
            q: [1.0, 0.0, 0.0, 0.0],
            t_secs: 0.0,
            dt_secs: 1.0 / f64::from(rate_hz.max(1)),
        }
    }
}

impl Iterator for Synthetic {
    type Item = SiSample;

    fn next(&mut self) -> Option<SiSample> {
        let t = self.t_secs;
        let w = [
            1.5 * libm::sin(0.7 * t),
            1.0 * libm::sin(0.45 * t + 1.0),
            0.8 * libm::sin(0.3 * t + 2.0),
        ];
        // Sensor-frame vectors: v_sensor = q⁻¹ v_world q.
        let [qw, qx, qy, qz] = self.q;
        let rot_inv = |v: [f64; 3]| {
            // Rotation matrix of q, transposed.
            let r = [
                [
                    1.0 - 2.0 * (qy * qy + qz * qz),
                    2.0 * (qx * qy - qw * qz),
                    2.0 * (qx * qz + qw * qy),
                ],
                [
                    2.0 * (qx * qy + qw * qz),
                    1.0 - 2.0 * (qx * qx + qz * qz),
                    2.0 * (qy * qz - qw * qx),
                ],
                [
                    2.0 * (qx * qz - qw * qy),
                    2.0 * (qy * qz + qw * qx),
                    1.0 - 2.0 * (qx * qx + qy * qy),
                ],
            ];
            [0, 1, 2].map(|i| r[0][i] * v[0] + r[1][i] * v[1] + r[2][i] * v[2])
        };
        let lin = [
            0.8 * libm::sin(2.1 * t),
            0.5 * libm::cos(1.7 * t),
            0.3 * libm::sin(3.0 * t),
        ];
        let accel = rot_inv([lin[0], lin[1], 9.81 + lin[2]]);
        let mag = rot_inv([0.0, 24.5, -42.4]);
        let sample = SiSample {
            gyro_rad_s: w.map(|v| v as f32),
            accel_m_s2: accel.map(|v| v as f32),
            mag_ut: mag.map(|v| v as f32),
        };
        // q ← q ⊗ exp(½ ω dt), then renormalised (f64, generator only).
        let h = [
            0.5 * w[0] * self.dt_secs,
            0.5 * w[1] * self.dt_secs,
            0.5 * w[2] * self.dt_secs,
        ];
        let dq = [1.0, h[0], h[1], h[2]];
        let n = [
            qw * dq[0] - qx * dq[1] - qy * dq[2] - qz * dq[3],
            qw * dq[1] + qx * dq[0] + qy * dq[3] - qz * dq[2],
            qw * dq[2] - qx * dq[3] + qy * dq[0] + qz * dq[1],
            qw * dq[3] + qx * dq[2] - qy * dq[1] + qz * dq[0],
        ];
        let norm = libm::sqrt(n.iter().map(|v| v * v).sum::<f64>());
        self.q = n.map(|v| v / norm);
        self.t_secs += self.dt_secs;
        Some(sample)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_and_record_round_trip() {
        let h = Header {
            rate_hz: 200,
            count: 1234,
        };
        assert_eq!(Header::decode(&h.encode()), Ok(h));
        let r = Record {
            accel: [1, -2, 256],
            gyro: [1526, 0, 4095],
            mag: [-4096, 7, 300],
            flags: FLAG_MAG | FLAG_GYRO_FAULT,
        };
        assert_eq!(Record::decode(&r.encode()), Ok(r));
        assert_eq!(Header::decode(b"UBKX\x01\x00"), Err(ReplayError::Truncated));
        assert_eq!(Record::decode(&[0; 19]), Err(ReplayError::Truncated));
        assert_eq!(
            Header::decode(b"UBKX\x01\x00\x00\x00\x00\x00\x00\x00"),
            Err(ReplayError::BadHeader)
        );
    }
}

#[cfg(test)]
mod si_tests {
    use super::*;
    use crate::convert::{SiScales, board_scales};

    #[test]
    fn quantisation_inverts_the_conversion_within_half_a_count() {
        let scales = SiScales::new(&board_scales());
        for s in Synthetic::new(200).take(500) {
            let r = record_from_si(&s, &scales, true);
            let back = scales.accel_m_s2(r.accel);
            for (b, a) in back.iter().zip(s.accel_m_s2) {
                assert!((b - a).abs() <= 0.51 * scales.accel_m_s2_per_lsb);
            }
            let g = scales.gyro_rad_s(r.gyro);
            for (b, w) in g.iter().zip(s.gyro_rad_s) {
                assert!((b - w).abs() <= 0.51 * scales.gyro_rad_s_per_lsb);
            }
            let norm: f32 = s.accel_m_s2.iter().map(|v| v * v).sum::<f32>().sqrt();
            assert!((norm - 9.81).abs() < 1.5);
        }
        let no_mag = record_from_si(&SiSample::default(), &scales, false);
        assert_eq!(no_mag.flags & FLAG_MAG, 0);
        assert_eq!(no_mag.gyro, [1526; 3]);
        let huge = SiSample {
            accel_m_s2: [1e6, -1e6, f32::NAN],
            ..SiSample::default()
        };
        assert_eq!(
            record_from_si(&huge, &scales, false).accel,
            [4095, -4096, 0]
        );
    }

    #[test]
    fn interpolation_hits_the_samples_and_the_midpoints() {
        let a = SiSample {
            gyro_rad_s: [0.0, 1.0, 2.0],
            ..SiSample::default()
        };
        let b = SiSample {
            gyro_rad_s: [1.0, 1.0, 0.0],
            ..SiSample::default()
        };
        let s = [a, b];
        assert_eq!(interpolate(&s, 0.5, 0.0), Some(a));
        assert_eq!(
            interpolate(&s, 0.5, 0.25).map(|x| x.gyro_rad_s),
            Some([0.5, 1.0, 1.0])
        );
        assert_eq!(interpolate(&s, 0.5, 0.5), Some(b));
        assert_eq!(interpolate(&s, 0.5, 0.6), None);
    }
}
