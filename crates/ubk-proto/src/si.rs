//! Raw counts ([`RawSample`]) to the SI units the fusion takes, exactly as the firmware
//! converts them.
//!
//! The firmware fuses what these functions compute from the scales it announces in its
//! [`Hello`](crate::Hello) ([`RawScales`]). Every step is one correctly rounded `f32`
//! operation, so a host that re-fuses a raw recording with them, at the period of
//! [`sample_period_secs`], gets the board's bits.

use crate::calibration::{GYRO_ZERO_FRAC_BITS, OFFSET_FRAC_BITS, SCALE_FRAC_BITS};
use crate::{CalibrationParts, RawSample, RawScales, SensorCalibration};

/// Standard gravity (m/s²), the unit of the accelerometer's micro-g scale.
pub const STANDARD_GRAVITY_M_S2: f32 = 9.806_65;

/// The HMC5843's overflow value; a channel holding it makes the reading unusable.
const MAG_OVERFLOW: i16 = -4096;

/// The period (s) the board's fusion runs with at `rate_hz`: one sample per tick.
pub fn sample_period_secs(rate_hz: u16) -> f32 {
    1.0 / f32::from(rate_hz)
}

/// [`RawScales`] as `f32` factors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SiScales {
    /// m/s² per accelerometer count.
    pub accel_m_s2_per_lsb: f32,
    /// rad/s per gyro ADC count.
    pub gyro_rad_s_per_lsb: f32,
    /// Gyro ADC count at zero rate.
    pub gyro_zero_counts: u16,
    /// µT per magnetometer count.
    pub mag_micro_tesla_per_lsb: f32,
}

impl SiScales {
    /// The factors for `scales`. A zero `mag_counts_per_gauss` gives a zero factor.
    pub fn new(scales: &RawScales) -> Self {
        let mag = if scales.mag_counts_per_gauss == 0 {
            0.0
        } else {
            100.0 / f32::from(scales.mag_counts_per_gauss)
        };
        Self {
            accel_m_s2_per_lsb: f32::from(scales.accel_ug_per_lsb) * 1e-6 * STANDARD_GRAVITY_M_S2,
            gyro_rad_s_per_lsb: scales.gyro_urad_s_per_lsb as f32 * 1e-6,
            gyro_zero_counts: scales.gyro_zero_counts,
            mag_micro_tesla_per_lsb: mag,
        }
    }

    /// Accelerometer counts → specific force, m/s², sensor axes.
    pub fn accel_m_s2(&self, raw: [i16; 3]) -> [f32; 3] {
        raw.map(|c| f32::from(c) * self.accel_m_s2_per_lsb)
    }

    /// Gyro ADC counts → angular rate, rad/s, sensor axes.
    pub fn gyro_rad_s(&self, raw: [u16; 3]) -> [f32; 3] {
        let zero = i32::from(self.gyro_zero_counts);
        // |count − zero| < 2^16: exact in f32.
        raw.map(|c| (i32::from(c) - zero) as f32 * self.gyro_rad_s_per_lsb)
    }

    /// Magnetometer counts → µT, sensor axes.
    pub fn mag_micro_tesla(&self, raw: [i16; 3]) -> [f32; 3] {
        raw.map(|c| f32::from(c) * self.mag_micro_tesla_per_lsb)
    }
}

/// Raw counts → SI with a board's [`SensorCalibration`] applied, exactly as the firmware
/// converts them before fusion (the host's re-fusion uses the same to get the same bits).
///
/// A part the calibration does not mark valid converts as [`SiScales`] does, bit for bit.
/// For the valid parts, the difference from the calibration's offset is formed exactly in
/// integers (the counts scaled to the offset's fixed point), converted to `f32` once, then:
///
/// * gyro: `d · (gyro_rad_s_per_lsb · 2⁻⁸)`, `d = 256 · (count − nominal zero) − zero_q8`;
/// * accelerometer: `d · k`, `d = 16 · count − offset_q4`,
///   `k = ((1 + scale_q14 · 2⁻¹⁴) · accel_m_s2_per_lsb) · 2⁻⁴` per axis;
/// * magnetometer: `(K₀ · d₀ + K₁ · d₁) + K₂ · d₂` per row, `d = 16 · count − offset_q4`,
///   `K = (M · mag_micro_tesla_per_lsb) · 2⁻⁴` entry by entry;
///
/// every operation one correctly rounded `f32` multiplication or addition (no fused
/// multiply-add), the factors computed once in [`Converter::new`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Converter {
    si: SiScales,
    calibration: SensorCalibration,
    gyro_rad_s_per_q8: f32,
    accel_factor: [f32; 3],
    mag_matrix: [[f32; 3]; 3],
}

impl Converter {
    /// The conversion of a board announcing `scales` and applying `calibration`.
    pub fn new(scales: &RawScales, calibration: &SensorCalibration) -> Self {
        let si = SiScales::new(scales);
        let q = |bits: u32| 1.0 / (1u32 << bits) as f32;
        let accel_factor = calibration.accel_scale_q14.map(|s| {
            (1.0 + f32::from(s) * q(SCALE_FRAC_BITS)) * si.accel_m_s2_per_lsb * q(OFFSET_FRAC_BITS)
        });
        let mag_matrix = calibration.soft_iron_q14().map(|row| {
            row.map(|m| {
                (m as f32 * q(SCALE_FRAC_BITS)) * si.mag_micro_tesla_per_lsb * q(OFFSET_FRAC_BITS)
            })
        });
        Self {
            gyro_rad_s_per_q8: si.gyro_rad_s_per_lsb * q(GYRO_ZERO_FRAC_BITS),
            accel_factor,
            mag_matrix,
            si,
            calibration: *calibration,
        }
    }

    /// Without calibration: converts as [`SiScales`].
    pub fn uncalibrated(scales: &RawScales) -> Self {
        Self::new(scales, &SensorCalibration::NONE)
    }

    /// The nominal factors.
    pub fn scales(&self) -> &SiScales {
        &self.si
    }

    /// The calibration applied.
    pub fn calibration(&self) -> &SensorCalibration {
        &self.calibration
    }

    fn applies(&self, part: CalibrationParts) -> bool {
        self.calibration.parts.contains(part)
    }

    /// Gyro ADC counts → angular rate, rad/s, sensor axes.
    pub fn gyro_rad_s(&self, raw: [u16; 3]) -> [f32; 3] {
        if !self.applies(CalibrationParts::GYRO) {
            return self.si.gyro_rad_s(raw);
        }
        let zero = i32::from(self.si.gyro_zero_counts);
        let mut out = [0.0; 3];
        for ((o, &c), &z) in out.iter_mut().zip(&raw).zip(&self.calibration.gyro_zero_q8) {
            let d = ((i32::from(c) - zero) << GYRO_ZERO_FRAC_BITS) - i32::from(z);
            *o = d as f32 * self.gyro_rad_s_per_q8;
        }
        out
    }

    /// Accelerometer counts → specific force, m/s², sensor axes.
    pub fn accel_m_s2(&self, raw: [i16; 3]) -> [f32; 3] {
        if !self.applies(CalibrationParts::ACCEL) {
            return self.si.accel_m_s2(raw);
        }
        let d = offset_diff(raw, self.calibration.accel_offset_q4);
        [0, 1, 2].map(|i| d[i] * self.accel_factor[i])
    }

    /// Magnetometer counts → µT, sensor axes.
    pub fn mag_micro_tesla(&self, raw: [i16; 3]) -> [f32; 3] {
        if !self.applies(CalibrationParts::MAG) {
            return self.si.mag_micro_tesla(raw);
        }
        let d = offset_diff(raw, self.calibration.mag_offset_q4);
        self.mag_matrix
            .map(|k| (k[0] * d[0] + k[1] * d[1]) + k[2] * d[2])
    }
}

/// `16 · count − offset_q4` per axis, exact (|·| < 2^20), as `f32`.
fn offset_diff(raw: [i16; 3], offset_q4: [i16; 3]) -> [f32; 3] {
    [0, 1, 2].map(|i| ((i32::from(raw[i]) << OFFSET_FRAC_BITS) - i32::from(offset_q4[i])) as f32)
}

impl RawSample {
    /// The magnetometer field of a sample without a (usable) magnetometer reading: the
    /// firmware reads the HMC5843 slower than it samples, and marks the others with this.
    pub const MAG_NONE: [i16; 3] = [MAG_OVERFLOW; 3];

    /// The accelerometer counts, or `None` where the board had no reading (it sends zeros
    /// then; a real reading is never exactly zero on every axis under gravity, and the
    /// fusion rejects a zero vector anyway).
    pub fn accel_counts(&self) -> Option<[i16; 3]> {
        (self.accel != [0; 3]).then_some(self.accel)
    }

    /// The magnetometer counts, or `None` where the sample has no usable reading (a channel
    /// at the HMC5843's overflow value, which [`RawSample::MAG_NONE`] also is).
    pub fn mag_counts(&self) -> Option<[i16; 3]> {
        (!self.mag.contains(&MAG_OVERFLOW)).then_some(self.mag)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conversions_use_the_announced_scales() {
        let s = SiScales::new(&RawScales::default());
        let [x, y, z] = s.gyro_rad_s([1526, 1527, 1525]);
        assert_eq!(x, 0.0);
        assert_eq!(y, -z);
        assert!((y - 0.020_996).abs() < 1e-7);
        assert!((s.accel_m_s2([256, 0, 0])[0] - 256.0 * 0.0039 * 9.806_65).abs() < 1e-5);
        assert!((s.mag_micro_tesla([13, 0, 0])[0] - 1.0).abs() < 1e-6);
        let no_mag = RawScales {
            mag_counts_per_gauss: 0,
            ..RawScales::default()
        };
        assert_eq!(
            SiScales::new(&no_mag).mag_micro_tesla([100, 0, 0]),
            [0.0; 3]
        );
        assert_eq!(sample_period_secs(200), 0.005);
    }

    #[test]
    fn an_empty_calibration_converts_as_the_nominal_scales() {
        let scales = RawScales::default();
        let si = SiScales::new(&scales);
        // Every part's fields set, but no part marked valid.
        let ignored = SensorCalibration {
            gyro_zero_q8: [300, -20, 5],
            accel_offset_q4: [16, 0, -40],
            accel_scale_q14: [100, 0, 0],
            mag_offset_q4: [800, 0, 0],
            mag_soft_iron_q14: [1000, 0, 0, 50, 0, 0],
            ..SensorCalibration::NONE
        };
        for conv in [
            Converter::uncalibrated(&scales),
            Converter::new(&scales, &ignored),
        ] {
            for (g, a, m) in [
                ([1526, 1600, 0], [0, -5, 256], [13, -400, 2047]),
                ([0, 4095, 1525], [-300, 17, -256], [-2048, 1, 0]),
            ] {
                assert_eq!(
                    conv.gyro_rad_s(g).map(f32::to_bits),
                    si.gyro_rad_s(g).map(f32::to_bits)
                );
                assert_eq!(
                    conv.accel_m_s2(a).map(f32::to_bits),
                    si.accel_m_s2(a).map(f32::to_bits)
                );
                assert_eq!(
                    conv.mag_micro_tesla(m).map(f32::to_bits),
                    si.mag_micro_tesla(m).map(f32::to_bits)
                );
            }
        }
    }

    #[test]
    fn a_calibration_is_applied_part_by_part() {
        let scales = RawScales::default();
        let si = SiScales::new(&scales);
        let cal = SensorCalibration {
            parts: CalibrationParts::ALL,
            // Zero rate 1526.5, 1525.75, 1526.
            gyro_zero_q8: [128, -64, 0],
            // Offset 1 count on x; scale 1.5 on z.
            accel_offset_q4: [16, 0, 0],
            accel_scale_q14: [0, 0, 8192],
            // Hard iron (10, 0, 0) counts; soft iron: xx 2, xy 0.25.
            mag_offset_q4: [160, 0, 0],
            mag_soft_iron_q14: [16384, 0, 0, 4096, 0, 0],
        };
        let conv = Converter::new(&scales, &cal);
        let lsb = si.gyro_rad_s_per_lsb;
        let g = conv.gyro_rad_s([1527, 1526, 1526]);
        assert_eq!(g, [0.5 * lsb, 0.25 * lsb, 0.0]);
        let a = conv.accel_m_s2([11, 0, 256]);
        assert!((a[0] - 10.0 * si.accel_m_s2_per_lsb).abs() < 1e-6);
        assert!((a[2] - 384.0 * si.accel_m_s2_per_lsb).abs() < 1e-5);
        let m = conv.mag_micro_tesla([20, 40, 0]);
        let k = si.mag_micro_tesla_per_lsb;
        // M · (10, 40, 0) = (2·10 + 0.25·40, 0.25·10 + 40, 0).
        assert!((m[0] - 30.0 * k).abs() < 1e-5, "{m:?}");
        assert!((m[1] - 42.5 * k).abs() < 1e-5, "{m:?}");
        assert_eq!(m[2], 0.0);
    }

    #[test]
    fn missing_readings_are_recognised() {
        let mut r = RawSample {
            seq: 0,
            t_micros: 0,
            accel: [0; 3],
            gyro: [1526; 3],
            mag: RawSample::MAG_NONE,
        };
        assert_eq!(r.accel_counts(), None);
        assert_eq!(r.mag_counts(), None);
        r.accel = [0, 0, 256];
        r.mag = [10, -4096, 3];
        assert_eq!(r.accel_counts(), Some([0, 0, 256]));
        assert_eq!(r.mag_counts(), None);
        r.mag = [10, -20, 3];
        assert_eq!(r.mag_counts(), Some([10, -20, 3]));
    }
}
