//! LPY5150AL analog rate gyroscope (STMicroelectronics datasheet), read through the MCU's ADC.
//!
//! The LPY5150AL is a dual-axis part (pitch X and yaw Z). Each axis has two outputs around
//! the zero-rate level of 1.23 V (typical, = its VREF pin): `4xOUT`, ±1500 °/s at 0.67 mV/(°/s),
//! and `OUT`, ±6000 °/s at a quarter of that. The board's three axes come from two parts
//! mounted at right angles, as on other boards built around this family; this driver sees
//! three axes of identical electrical characteristics on six (or seven) ADC channels.
//!
//! Per axis, the driver reads `4xOUT` (four times the resolution) and falls back to `OUT`
//! when `4xOUT` is within [`RAIL_MARGIN_COUNTS`] of an ADC rail. Both are expressed in
//! `4xOUT` counts relative to the zero-rate level, so one scale covers the whole range. A
//! reading ([`GyroCounts`]) carries the zero it was taken against and the ADC's scale, so
//! its conversions (back to the raw stream's absolute counts, to SI) cannot use others.
//!
//! Offsets: the zero-rate level is either measured on the part's VREF output every sample
//! (which tracks supply and, to first order, temperature) or taken from a calibration; the
//! fusion's bias estimator removes what is left.

use ubk_proto::{RawScales, SiScales};

use crate::Error;
use crate::adc::{AdcChannels, AdcSpec};

/// Zero-rate level, mV (datasheet, typical).
pub const ZERO_RATE_MV: u16 = 1230;
/// `4xOUT` sensitivity, mV per °/s (datasheet, typical).
pub const SENSITIVITY_4X_MV_PER_DPS: f32 = 0.67;
/// `4xOUT` full scale, °/s.
pub const FULL_SCALE_4X_DPS: u16 = 1500;
/// Ratio of the `4xOUT` gain to the `OUT` gain.
pub const GAIN_RATIO: i32 = 4;
/// How close to an ADC rail `4xOUT` may come before the driver uses `OUT` instead.
pub const RAIL_MARGIN_COUNTS: u16 = 32;

/// Which ADC channel carries which output.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct GyroChannels {
    /// `OUT` (1×) channels for sensor axes x, y, z.
    pub out: [u8; 3],
    /// `4xOUT` channels for sensor axes x, y, z.
    pub out_4x: [u8; 3],
    /// The part's VREF output, measured as the zero-rate level; `None` uses the calibration.
    pub vref: Option<u8>,
}

/// One reading: per axis, the rate in `4xOUT` counts relative to the zero-rate level it was
/// taken against, whether the axis had to fall back to `OUT`, and the ADC's scale.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct GyroCounts {
    rate_counts: [i16; 3],
    zero_counts: [u16; 3],
    used_1x: [bool; 3],
    adc: AdcSpec,
}

impl GyroCounts {
    /// The rate in `4xOUT` counts relative to the zero-rate level, sensor axes (a 1× value
    /// already multiplied by [`GAIN_RATIO`]).
    pub const fn rate_counts(&self) -> [i16; 3] {
        self.rate_counts
    }

    /// The zero-rate level, in ADC counts, each axis was read against.
    pub const fn zero_counts(&self) -> [u16; 3] {
        self.zero_counts
    }

    /// Per axis, whether the value came from the 1× output (coarser, wider range).
    pub const fn used_1x(&self) -> [bool; 3] {
        self.used_1x
    }

    /// The ADC the counts are from.
    pub const fn adc(&self) -> AdcSpec {
        self.adc
    }

    /// Absolute `4xOUT`-equivalent ADC counts, sensor axes (what the raw stream carries):
    /// each axis's rate plus its own zero, saturated to `0..=u16::MAX` (a 1× rate beyond
    /// the `4xOUT` range below zero reads 0).
    pub fn counts_4x(&self) -> [u16; 3] {
        let mut out = [0u16; 3];
        for ((o, &rate), &zero) in out.iter_mut().zip(&self.rate_counts).zip(&self.zero_counts) {
            // In range after the clamp.
            *o = (i32::from(rate) + i32::from(zero)).clamp(0, i32::from(u16::MAX)) as u16;
        }
        out
    }

    /// Angular rate in rad/s, sensor axes, at the reading's own ADC scale: the scale the
    /// board announces ([`urad_s_per_count`]) as [`ubk_proto::si`]'s factor, times the rate
    /// counts. For axes read against one zero, that is `si`'s conversion of
    /// [`counts_4x`](Self::counts_4x) at that zero, bit for bit, wherever those did not
    /// saturate (and it keeps the 1× range where they did).
    pub fn rad_s(&self) -> [f32; 3] {
        let scales = RawScales {
            gyro_urad_s_per_lsb: urad_s_per_count(self.adc),
            ..RawScales::default()
        };
        let per_count = SiScales::new(&scales).gyro_rad_s_per_lsb;
        self.rate_counts.map(|c| f32::from(c) * per_count)
    }
}

/// Three LPY5150AL axes on an ADC.
#[derive(Debug)]
pub struct Lpy5150al<A> {
    adc: A,
    channels: GyroChannels,
    zero_counts: [u16; 3],
}

impl<A: AdcChannels> Lpy5150al<A> {
    /// A driver for the axes on `channels`; the zero-rate level starts at its typical value.
    pub fn new(adc: A, channels: GyroChannels) -> Self {
        let zero = adc.spec().counts_at_mv(ZERO_RATE_MV);
        Self {
            adc,
            channels,
            zero_counts: [zero; 3],
        }
    }

    /// Gives the ADC back.
    pub fn release(self) -> A {
        self.adc
    }

    /// Sets the zero-rate level of each axis in counts (from a calibration at rest).
    pub fn set_zero_counts(&mut self, zero_counts: [u16; 3]) {
        self.zero_counts = zero_counts;
    }

    /// The zero-rate levels in use, in counts.
    pub fn zero_counts(&self) -> [u16; 3] {
        self.zero_counts
    }

    /// Measures the zero-rate level: the average of `samples` readings of each `4xOUT` while
    /// the board is still, stored and returned.
    pub fn calibrate_zero(&mut self, samples: u16) -> Result<[u16; 3], Error<A::Error>> {
        if samples == 0 {
            return Err(Error::InvalidArgument);
        }
        let mut sum = [0u32; 3];
        for _ in 0..samples {
            for (axis, s) in sum.iter_mut().enumerate() {
                *s += u32::from(self.adc.read_counts(self.channels.out_4x[axis])?);
            }
        }
        let n = u32::from(samples);
        self.zero_counts = sum.map(|s| ((s + n / 2) / n) as u16);
        Ok(self.zero_counts)
    }

    /// Reads the three axes, tagged with the zero-rate level they were read against and the
    /// ADC's scale.
    pub fn read(&mut self) -> Result<GyroCounts, Error<A::Error>> {
        let spec = self.adc.spec();
        let zero = match self.channels.vref {
            Some(ch) => [self.adc.read_counts(ch)?; 3],
            None => self.zero_counts,
        };
        let mut out = GyroCounts {
            rate_counts: [0; 3],
            zero_counts: zero,
            used_1x: [false; 3],
            adc: spec,
        };
        for (axis, &zero_axis) in zero.iter().enumerate() {
            let c4 = self.adc.read_counts(self.channels.out_4x[axis])?;
            let z = i32::from(zero_axis);
            let value = if near_rail(c4, spec) {
                let c1 = self.adc.read_counts(self.channels.out[axis])?;
                if near_rail(c1, spec) {
                    return Err(Error::Overflow);
                }
                out.used_1x[axis] = true;
                (i32::from(c1) - z) * GAIN_RATIO
            } else {
                i32::from(c4) - z
            };
            out.rate_counts[axis] = value.clamp(i32::from(i16::MIN), i32::from(i16::MAX)) as i16;
        }
        Ok(out)
    }
}

fn near_rail(counts: u16, spec: AdcSpec) -> bool {
    counts < RAIL_MARGIN_COUNTS
        || counts > spec.full_scale_counts.saturating_sub(RAIL_MARGIN_COUNTS)
}

/// rad/s per `4xOUT` count: (mV per count) / (mV per °/s) × π/180.
pub fn rad_s_per_count(spec: AdcSpec) -> f32 {
    spec.mv_per_count() / SENSITIVITY_4X_MV_PER_DPS * (core::f32::consts::PI / 180.0)
}

/// [`rad_s_per_count`] as the protocol's integer scale
/// ([`RawScales::gyro_urad_s_per_lsb`]): µrad/s per count, rounded to nearest.
pub fn urad_s_per_count(spec: AdcSpec) -> u32 {
    // Positive and far below u32::MAX: adding ½ and truncating rounds to nearest.
    (rad_s_per_count(spec) * 1e6 + 0.5) as u32
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::VecDeque;

    /// A scripted ADC: expects channel reads in order and answers each.
    struct ScriptedAdc {
        script: VecDeque<(u8, u16)>,
    }

    impl AdcChannels for ScriptedAdc {
        type Error = ();
        fn read_counts(&mut self, channel: u8) -> Result<u16, ()> {
            let (ch, counts) = self.script.pop_front().ok_or(())?;
            assert_eq!(ch, channel, "read of an unexpected channel");
            Ok(counts)
        }
        fn spec(&self) -> AdcSpec {
            AdcSpec::STM32F103_3V3
        }
    }

    const CH: GyroChannels = GyroChannels {
        out: [0, 1, 2],
        out_4x: [3, 4, 5],
        vref: None,
    };

    fn adc(script: &[(u8, u16)]) -> ScriptedAdc {
        ScriptedAdc {
            script: script.iter().copied().collect(),
        }
    }

    #[test]
    fn zero_rate_level_is_1_23_v() {
        assert_eq!(AdcSpec::STM32F103_3V3.counts_at_mv(1230), 1526);
    }

    #[test]
    fn reads_4x_outputs_relative_to_zero() {
        let mut g = Lpy5150al::new(adc(&[(3, 1526), (4, 1626), (5, 1426)]), CH);
        let r = g.read();
        assert_eq!(
            r,
            Ok(GyroCounts {
                rate_counts: [0, 100, -100],
                zero_counts: [1526; 3],
                used_1x: [false; 3],
                adc: AdcSpec::STM32F103_3V3,
            })
        );
        assert_eq!(r.map(|r| r.counts_4x()), Ok([1526, 1626, 1426]));
        assert!(g.release().script.is_empty());
    }

    #[test]
    fn falls_back_to_the_1x_output_near_a_rail() {
        // x saturates 4xOUT high: OUT reads 500 counts above zero = 2000 4x counts.
        let mut g = Lpy5150al::new(adc(&[(3, 4095), (0, 2026), (4, 1526), (5, 1526)]), CH);
        let r = g.read();
        assert_eq!(r.map(|r| r.rate_counts()), Ok([2000, 0, 0]));
        assert_eq!(r.map(|r| r.used_1x()), Ok([true, false, false]));
    }

    #[test]
    fn both_outputs_saturated_is_an_overflow() {
        let mut g = Lpy5150al::new(adc(&[(3, 0), (0, 3)]), CH);
        assert_eq!(g.read(), Err(Error::Overflow));
    }

    #[test]
    fn vref_channel_sets_the_zero() {
        let ch = GyroChannels {
            vref: Some(9),
            ..CH
        };
        let mut g = Lpy5150al::new(adc(&[(9, 1500), (3, 1510), (4, 1500), (5, 1490)]), ch);
        let r = g.read();
        assert_eq!(r.map(|r| r.rate_counts()), Ok([10, 0, -10]));
        // Back to absolute counts against the VREF reading, not the stored zero.
        assert_eq!(r.map(|r| r.zero_counts()), Ok([1500; 3]));
        assert_eq!(r.map(|r| r.counts_4x()), Ok([1510, 1500, 1490]));
    }

    #[test]
    fn each_axis_returns_to_counts_against_its_own_zero() {
        let mut g = Lpy5150al::new(adc(&[(3, 1510), (4, 1600), (5, 1400)]), CH);
        g.set_zero_counts([1500, 1610, 1390]);
        let r = g.read();
        assert_eq!(r.map(|r| r.rate_counts()), Ok([10, -10, 10]));
        assert_eq!(r.map(|r| r.counts_4x()), Ok([1510, 1600, 1400]));
    }

    #[test]
    fn a_reading_converts_at_its_own_adc_scale() {
        // The same counts from two ADCs: each converts as ubk_proto::si does at the scale
        // the board would announce for it.
        let reading = |adc| GyroCounts {
            rate_counts: [100, -7, 0],
            zero_counts: [1526; 3],
            used_1x: [false; 3],
            adc,
        };
        let ten_bit = AdcSpec {
            full_scale_counts: 1023,
            vref_mv: 3300,
        };
        for (adc, urad) in [(AdcSpec::STM32F103_3V3, 20_992), (ten_bit, 84_031)] {
            assert_eq!(urad_s_per_count(adc), urad);
            let r = reading(adc);
            let si = SiScales::new(&RawScales {
                gyro_urad_s_per_lsb: urad,
                gyro_zero_counts: 1526,
                ..RawScales::default()
            });
            assert_eq!(
                r.rad_s().map(f32::to_bits),
                si.gyro_rad_s(r.counts_4x()).map(f32::to_bits)
            );
        }
        let fine = reading(AdcSpec::STM32F103_3V3).rad_s()[0];
        let coarse = reading(ten_bit).rad_s()[0];
        assert!((coarse / fine - 4.003).abs() < 1e-3, "{fine} {coarse}");
    }

    #[test]
    fn a_1x_rate_below_the_4x_range_saturates_only_in_absolute_counts() {
        // x at OUT's lower margin: (40 − 1526) · 4 = −5944 counts, below what a u16 holds.
        let mut g = Lpy5150al::new(adc(&[(3, 0), (0, 40), (4, 1526), (5, 1526)]), CH);
        let r = g.read();
        assert_eq!(r.map(|r| r.rate_counts()), Ok([-5944, 0, 0]));
        assert_eq!(r.map(|r| r.counts_4x()), Ok([0, 1526, 1526]));
        let rad_s = r.map(|r| r.rad_s()[0]).unwrap_or(0.0);
        assert!(
            (rad_s.to_degrees() + 5944.0 * 1.2027).abs() < 1.0,
            "{rad_s}"
        );
    }

    #[test]
    fn calibration_averages_each_axis() {
        let mut g = Lpy5150al::new(
            adc(&[
                (3, 1500),
                (4, 1600),
                (5, 1400),
                (3, 1502),
                (4, 1602),
                (5, 1402),
            ]),
            CH,
        );
        assert_eq!(g.calibrate_zero(2), Ok([1501, 1601, 1401]));
        assert_eq!(g.zero_counts(), [1501, 1601, 1401]);
        assert_eq!(g.calibrate_zero(0), Err(Error::InvalidArgument));
    }

    #[test]
    fn scale_is_about_1_2_dps_per_count() {
        let dps = rad_s_per_count(AdcSpec::STM32F103_3V3).to_degrees();
        assert!((dps - 1.2027).abs() < 1e-3, "{dps}");
        // Full scale, 1500 °/s, stays inside i16 even on the 1× path.
        let full = 1500.0 / dps * 4.0;
        assert!(full < f32::from(i16::MAX));
    }
}
