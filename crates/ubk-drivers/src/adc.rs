//! The ADC abstraction the analog gyroscope is read through.
//!
//! embedded-hal 1.0 has no ADC trait, so the board implements this one over its HAL (one
//! blocking single conversion per call; the STM32F103's 12-bit ADC takes ~1.2 µs at
//! 14 MHz with the 1.5-cycle sample time plus 12.5 conversion cycles).

/// An ADC with numbered input channels, read one conversion at a time.
pub trait AdcChannels {
    /// The error a conversion can fail with.
    type Error: core::fmt::Debug;

    /// Converts `channel` once, returning raw counts in `0..=spec().full_scale_counts`.
    /// Must not block forever.
    fn read_counts(&mut self, channel: u8) -> Result<u16, Self::Error>;

    /// The converter's scale.
    fn spec(&self) -> AdcSpec;
}

/// What a count means: `full_scale_counts` is `vref_mv`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct AdcSpec {
    /// The largest reading (4095 for 12 bits).
    pub full_scale_counts: u16,
    /// The reference voltage in millivolts (VREF+ = VDDA = 3300 on the blue pill).
    pub vref_mv: u16,
}

impl AdcSpec {
    /// The STM32F103's 12-bit ADC with VREF+ tied to the 3.3 V supply.
    pub const STM32F103_3V3: AdcSpec = AdcSpec {
        full_scale_counts: 4095,
        vref_mv: 3300,
    };

    /// Millivolts per count.
    pub fn mv_per_count(self) -> f32 {
        f32::from(self.vref_mv) / f32::from(self.full_scale_counts)
    }

    /// The count nearest to `mv` (saturating at the ends of the range).
    pub fn counts_at_mv(self, mv: u16) -> u16 {
        let fs = u32::from(self.full_scale_counts);
        let c = (u32::from(mv) * fs + u32::from(self.vref_mv) / 2) / u32::from(self.vref_mv).max(1);
        c.min(fs) as u16
    }
}
