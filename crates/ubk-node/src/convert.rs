//! Raw counts to the units the fusion takes.
//!
//! The firmware converts with [`ubk_proto::si`], from the integer scales it announces in its
//! hello ([`RawScales`]); a host that re-fuses a raw recording with the same functions gets
//! the same bits (every step is a correctly rounded `f32` operation).

use ubk_proto::{RawSample, RawScales};

/// The conversion is the protocol crate's, so that the host's re-fusion shares it.
pub use ubk_proto::SiScales;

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
pub const MAG_NONE: [i16; 3] = RawSample::MAG_NONE;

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
        assert_eq!(
            ubk_proto::si::STANDARD_GRAVITY_M_S2,
            ubk_drivers::STANDARD_GRAVITY_M_S2
        );
        assert_eq!(MAG_NONE, [ubk_drivers::hmc5843::OVERFLOW; 3]);
    }
}
