//! Raw counts to the units the fusion takes.
//!
//! The firmware converts with [`ubk_proto::si`], from the integer scales it announces in its
//! hello ([`RawScales`]); a host that re-fuses a raw recording with the same functions gets
//! the same bits (every step is a correctly rounded `f32` operation).

use ubk_drivers::{adxl345, hmc5843};
use ubk_proto::{RawSample, RawScales};

/// The conversion is the protocol crate's, so that the host's re-fusion shares it.
pub use ubk_proto::SiScales;

/// The ADXL345 format the board configures and reads in; [`board_scales`] announces its
/// scale, so the two cannot disagree.
pub const ACCEL_FORMAT: adxl345::DataFormat = adxl345::DataFormat::FULL_RES_16G;

/// The HMC5843 gain the board configures and reads at (±1.0 Ga); [`board_scales`]
/// announces it, so the two cannot disagree.
pub const MAG_GAIN: hmc5843::Gain = hmc5843::Gain::Ga1_0;

/// The scales of this board's sensors as configured by the firmware: ADXL345 at
/// [`ACCEL_FORMAT`], LPY5150AL 4× outputs on a 12-bit 3.3 V ADC, HMC5843 at [`MAG_GAIN`].
pub fn board_scales() -> RawScales {
    RawScales {
        accel_ug_per_lsb: ACCEL_FORMAT.ug_per_lsb(),
        // 3300 mV / 4095 / 0.67 mV/(°/s) in µrad/s, rounded: 20 992.4 (a literal: the
        // driver's float computation is not `const`; a test checks they agree).
        gyro_urad_s_per_lsb: 20_992,
        gyro_zero_counts: 1526,
        mag_counts_per_gauss: MAG_GAIN.counts_per_gauss(),
    }
}

/// Whether a magnetometer reading is unusable (a channel at the HMC5843 overflow value).
/// The raw stream also uses `[-4096; 3]` for "no new magnetometer reading at this sample".
pub fn mag_is_overflow(raw: &[i16; 3]) -> bool {
    hmc5843::is_overflow(raw)
}

/// The raw stream's marker for "no magnetometer reading at this sample".
pub const MAG_NONE: [i16; 3] = RawSample::MAG_NONE;

#[cfg(test)]
mod tests {
    use super::*;

    use ubk_drivers::adc::AdcSpec;
    use ubk_drivers::lpy5150al;

    #[test]
    fn board_scales_match_the_drivers() {
        let scales = board_scales();
        // The figures the hello has always announced (the firmware's fusion input and its
        // bit-exact QEMU test depend on them).
        assert_eq!(scales.accel_ug_per_lsb, 3900);
        assert_eq!(scales.mag_counts_per_gauss, 1300);
        assert_eq!(
            scales.gyro_urad_s_per_lsb,
            lpy5150al::urad_s_per_count(AdcSpec::STM32F103_3V3)
        );
        let s = SiScales::new(&scales);
        let drv = lpy5150al::rad_s_per_count(AdcSpec::STM32F103_3V3);
        // The hello rounds the scale to whole µrad/s.
        assert!((s.gyro_rad_s_per_lsb - drv).abs() < 1e-4 * drv);
        let [x, y, z] = s.gyro_rad_s([1526, 1527, 1525]);
        assert_eq!(x, 0.0);
        assert_eq!(y, -z);
        assert!((s.mag_micro_tesla([13, 0, 0])[0] - 1.0).abs() < 1e-6);
        assert_eq!(MAG_NONE, [hmc5843::OVERFLOW; 3]);
    }

    #[test]
    fn readings_at_the_board_configuration_convert_as_the_fusion_input() {
        let s = SiScales::new(&board_scales());
        let counts = [256, -31, 4000];
        let accel = adxl345::AccelCounts::new(counts, ACCEL_FORMAT).m_s2();
        assert_eq!(
            accel.map(f32::to_bits),
            s.accel_m_s2(counts).map(f32::to_bits)
        );
        let mag = hmc5843::MagCounts::new(counts, MAG_GAIN).micro_tesla();
        assert_eq!(
            mag.map(|m| m.map(f32::to_bits)),
            Some(s.mag_micro_tesla(counts).map(f32::to_bits))
        );
    }
}
