//! Raw counts to the units the fusion takes.
//!
//! The firmware converts exactly as written here, from the integer scales it announces in
//! its hello ([`RawScales`]); a host that re-fuses a raw recording with the same functions
//! gets the same bits (every step is a correctly rounded `f32` operation).

use ubk_drivers::STANDARD_GRAVITY_M_S2;
use ubk_proto::RawScales;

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

/// The scales of this board's sensors as configured by the firmware: ADXL345 full
/// resolution, LPY5150AL 4× outputs on a 12-bit 3.3 V ADC, HMC5843 at ±1.0 Ga.
pub fn board_scales() -> RawScales {
    RawScales {
        accel_ug_per_lsb: 3900,
        // 3300 mV / 4095 / 0.67 mV/(°/s) in µrad/s, rounded: 20 992.4.
        gyro_urad_s_per_lsb: 20_992,
        gyro_zero_counts: 1526,
        mag_counts_per_gauss: ubk_drivers::hmc5843::Gain::Ga1_0.counts_per_gauss(),
    }
}

/// Whether a magnetometer reading is unusable (a channel at the HMC5843 overflow value).
/// The raw stream also uses `[-4096; 3]` for "no new magnetometer reading at this sample".
pub fn mag_is_overflow(raw: &[i16; 3]) -> bool {
    ubk_drivers::hmc5843::is_overflow(raw)
}

/// The raw stream's marker for "no magnetometer reading at this sample".
pub const MAG_NONE: [i16; 3] = [ubk_drivers::hmc5843::OVERFLOW; 3];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn board_scales_match_the_drivers() {
        let s = SiScales::new(&board_scales());
        let drv = ubk_drivers::lpy5150al::rad_s_per_count(ubk_drivers::adc::AdcSpec::STM32F103_3V3);
        // The hello rounds the scale to whole µrad/s.
        assert!((s.gyro_rad_s_per_lsb - drv).abs() < 1e-4 * drv);
        assert!((s.accel_m_s2_per_lsb - ubk_drivers::adxl345::M_S2_PER_LSB).abs() < 1e-7);
        let [x, y, z] = s.gyro_rad_s([1526, 1527, 1525]);
        assert_eq!(x, 0.0);
        assert_eq!(y, -z);
        assert!((s.mag_micro_tesla([13, 0, 0])[0] - 1.0).abs() < 1e-6);
    }
}
