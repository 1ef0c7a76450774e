//! HMC5843 three-axis magnetometer on I²C (Honeywell datasheet, HMC5843 rev. —, 2009).
//!
//! Continuous-measurement mode at one of its output rates (0.5–50 Hz), one of its eight gains.
//! The data registers are big-endian two's complement in the order X, Y, Z (the later
//! HMC5883L swapped Y and Z; this part did not). A channel that overflowed or underflowed
//! reads −4096 ([`OVERFLOW`]) until the next valid measurement. A reading ([`MagCounts`])
//! carries the gain it was read at, so its conversion to SI cannot use another.

use embedded_hal::i2c::I2c;
use ubk_proto::{RawScales, SiScales};

use crate::Error;
use crate::registers::Registers;

/// The fixed 7-bit I²C address (0x3C write / 0x3D read in 8-bit form).
pub const ADDRESS: u8 = 0x1E;
/// Identification registers A, B, C: ASCII `H`, `4`, `3`.
pub const IDENTIFICATION: [u8; 3] = *b"H43";
/// The value a data register holds after an ADC overflow or underflow.
pub const OVERFLOW: i16 = -4096;

/// Register addresses (datasheet Table 2).
pub mod reg {
    /// Configuration register A: data output rate (bits 4:2) and measurement mode (1:0).
    pub const CONFIG_A: u8 = 0x00;
    /// Configuration register B: gain (bits 7:5).
    pub const CONFIG_B: u8 = 0x01;
    /// Mode register: 00 continuous, 01 single, 10 idle, 11 sleep.
    pub const MODE: u8 = 0x02;
    /// Data output X MSB; X LSB, Y MSB, Y LSB, Z MSB, Z LSB follow.
    pub const DATA_X_MSB: u8 = 0x03;
    /// Status register: `RDY` is bit 0, `LOCK` bit 1.
    pub const STATUS: u8 = 0x09;
    /// Identification register A (B and C follow).
    pub const ID_A: u8 = 0x0A;
}

/// `STATUS.RDY`.
const STATUS_RDY: u8 = 1 << 0;
/// `MODE` continuous-measurement.
const MODE_CONTINUOUS: u8 = 0b00;
/// `MODE` idle.
const MODE_IDLE: u8 = 0b10;

/// Continuous-mode output rate (`CONFIG_A` bits 4:2, datasheet Table 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(u8)]
pub enum OutputRate {
    /// 0.5 Hz.
    Hz0_5 = 0,
    /// 1 Hz.
    Hz1 = 1,
    /// 2 Hz.
    Hz2 = 2,
    /// 5 Hz.
    Hz5 = 3,
    /// 10 Hz (the power-on default).
    Hz10 = 4,
    /// 20 Hz.
    Hz20 = 5,
    /// 50 Hz, the fastest.
    Hz50 = 6,
}

impl OutputRate {
    /// The rate in millihertz.
    pub const fn millihertz(self) -> u32 {
        match self {
            OutputRate::Hz0_5 => 500,
            OutputRate::Hz1 => 1_000,
            OutputRate::Hz2 => 2_000,
            OutputRate::Hz5 => 5_000,
            OutputRate::Hz10 => 10_000,
            OutputRate::Hz20 => 20_000,
            OutputRate::Hz50 => 50_000,
        }
    }
}

/// Gain (`CONFIG_B` bits 7:5, datasheet Table 9): the field range and counts per gauss.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(u8)]
pub enum Gain {
    /// ±0.7 Ga, 1620 counts/Ga.
    Ga0_7 = 0,
    /// ±1.0 Ga, 1300 counts/Ga (the power-on default).
    Ga1_0 = 1,
    /// ±1.5 Ga, 970 counts/Ga.
    Ga1_5 = 2,
    /// ±2.0 Ga, 780 counts/Ga.
    Ga2_0 = 3,
    /// ±3.2 Ga, 530 counts/Ga.
    Ga3_2 = 4,
    /// ±3.8 Ga, 460 counts/Ga.
    Ga3_8 = 5,
    /// ±4.5 Ga, 390 counts/Ga: the paper's "±4 gauss" board setting.
    Ga4_5 = 6,
    /// ±6.5 Ga, 280 counts/Ga (the datasheet advises against it).
    Ga6_5 = 7,
}

impl Gain {
    /// Counts per gauss at this gain.
    pub const fn counts_per_gauss(self) -> u16 {
        match self {
            Gain::Ga0_7 => 1620,
            Gain::Ga1_0 => 1300,
            Gain::Ga1_5 => 970,
            Gain::Ga2_0 => 780,
            Gain::Ga3_2 => 530,
            Gain::Ga3_8 => 460,
            Gain::Ga4_5 => 390,
            Gain::Ga6_5 => 280,
        }
    }
}

/// One reading: the three axes' counts and the gain they were read at.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct MagCounts {
    counts: [i16; 3],
    gain: Gain,
}

impl MagCounts {
    /// Counts read at `gain` (a recording's, say, whose gain is known).
    pub const fn new(counts: [i16; 3], gain: Gain) -> Self {
        Self { counts, gain }
    }

    /// The raw counts, sensor axes, as the part gave them, overflowed channels included
    /// (what the raw stream carries).
    pub const fn counts(&self) -> [i16; 3] {
        self.counts
    }

    /// The gain the counts were read at.
    pub const fn gain(&self) -> Gain {
        self.gain
    }

    /// Whether a channel overflowed, which makes the whole reading unusable.
    pub fn is_overflow(&self) -> bool {
        is_overflow(&self.counts)
    }

    /// The field in µT, sensor axes, at the reading's own gain, converted exactly as the
    /// firmware's fusion input and the host's re-fusion are ([`ubk_proto::si`]); `None`
    /// when a channel overflowed.
    pub fn micro_tesla(&self) -> Option<[f32; 3]> {
        if self.is_overflow() {
            return None;
        }
        let scales = RawScales {
            mag_counts_per_gauss: self.gain.counts_per_gauss(),
            ..RawScales::default()
        };
        Some(SiScales::new(&scales).mag_micro_tesla(self.counts))
    }
}

/// An HMC5843 on an I²C bus.
#[derive(Debug)]
pub struct Hmc5843<I2C> {
    regs: Registers<I2C>,
    gain: Gain,
}

impl<I2C: I2c> Hmc5843<I2C> {
    /// A driver for the part at the power-on gain, [`Gain::Ga1_0`]. Talks to nothing until
    /// [`init`](Self::init).
    pub fn new(i2c: I2C) -> Self {
        Self {
            regs: Registers::new(i2c, ADDRESS),
            gain: Gain::Ga1_0,
        }
    }

    /// The same driver at `gain` instead, which [`init`](Self::init) configures and every
    /// [`read`](Self::read) is tagged with. A driver made for a part that another instance
    /// initialised must be given the same gain.
    pub fn with_gain(self, gain: Gain) -> Self {
        Self { gain, ..self }
    }

    /// Gives the bus back.
    pub fn release(self) -> I2C {
        self.regs.release()
    }

    /// The gain this driver configures and reads at.
    pub fn gain(&self) -> Gain {
        self.gain
    }

    /// Checks the identification registers, then sets the rate (normal measurement
    /// configuration, no bias), the driver's [`gain`](Self::gain) and continuous mode. Safe
    /// to call again after a bus fault. The first measurement is ready one output period
    /// later.
    pub fn init(&mut self, rate: OutputRate) -> Result<(), Error<I2C::Error>> {
        let mut id = [0u8; 3];
        self.regs.read_burst(reg::ID_A, &mut id)?;
        if id != IDENTIFICATION {
            return Err(Error::WrongDevice { id: id[0] });
        }
        self.regs.write(reg::CONFIG_A, (rate as u8) << 2)?;
        self.regs.write(reg::CONFIG_B, (self.gain as u8) << 5)?;
        self.regs.write(reg::MODE, MODE_CONTINUOUS)?;
        Ok(())
    }

    /// Stops measuring (idle mode) to save power.
    pub fn idle(&mut self) -> Result<(), Error<I2C::Error>> {
        self.regs.write(reg::MODE, MODE_IDLE)
    }

    /// Whether a new measurement is in the data registers (`STATUS.RDY`).
    pub fn data_ready(&mut self) -> Result<bool, Error<I2C::Error>> {
        Ok(self.regs.read(reg::STATUS)? & STATUS_RDY != 0)
    }

    /// The three axes, in one six-byte burst (all six must be read for the part to update
    /// them again), tagged with the driver's gain. A channel at [`OVERFLOW`] is returned as
    /// is: see [`MagCounts::is_overflow`].
    pub fn read(&mut self) -> Result<MagCounts, Error<I2C::Error>> {
        let mut buf = [0u8; 6];
        self.regs.read_burst(reg::DATA_X_MSB, &mut buf)?;
        let counts = [
            i16::from_be_bytes([buf[0], buf[1]]),
            i16::from_be_bytes([buf[2], buf[3]]),
            i16::from_be_bytes([buf[4], buf[5]]),
        ];
        Ok(MagCounts::new(counts, self.gain))
    }
}

/// Whether any channel holds the overflow value, in which case the reading is unusable
/// (for raw counts off the wire; a driver's reading has [`MagCounts::is_overflow`]).
pub fn is_overflow(raw: &[i16; 3]) -> bool {
    raw.contains(&OVERFLOW)
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_hal_mock::eh1::i2c::{Mock, Transaction as T};

    #[test]
    fn init_checks_identification_then_sets_rate_gain_and_continuous_mode() {
        let mut i2c = Mock::new(&[
            T::write_read(0x1E, vec![0x0A], b"H43".to_vec()),
            T::write(0x1E, vec![0x00, 0x18]), // 50 Hz = 110 << 2, normal configuration
            T::write(0x1E, vec![0x01, 0xC0]), // ±4.5 Ga = 110 << 5
            T::write(0x1E, vec![0x02, 0x00]),
        ]);
        let mut dev = Hmc5843::new(i2c.clone()).with_gain(Gain::Ga4_5);
        assert_eq!(dev.init(OutputRate::Hz50), Ok(()));
        assert_eq!(dev.gain(), Gain::Ga4_5);
        i2c.done();
    }

    #[test]
    fn init_rejects_another_part() {
        // An HMC5883L answers "H43" too, but a missing part reads as 0xFF.
        let mut i2c = Mock::new(&[T::write_read(0x1E, vec![0x0A], vec![0xFF; 3])]);
        let mut dev = Hmc5843::new(i2c.clone());
        assert_eq!(
            dev.init(OutputRate::Hz10),
            Err(Error::WrongDevice { id: 0xFF })
        );
        i2c.done();
    }

    #[test]
    fn reads_big_endian_in_x_y_z_order() {
        let mut i2c = Mock::new(&[
            T::write_read(0x1E, vec![0x09], vec![0x01]),
            T::write_read(0x1E, vec![0x03], vec![0x01, 0x00, 0xFF, 0x38, 0xF0, 0x00]),
        ]);
        let mut dev = Hmc5843::new(i2c.clone());
        assert_eq!(dev.data_ready(), Ok(true));
        let reading = dev.read();
        assert_eq!(reading, Ok(MagCounts::new([256, -200, -4096], Gain::Ga1_0)));
        assert_eq!(reading.map(|r| r.is_overflow()), Ok(true));
        assert_eq!(reading.map(|r| r.micro_tesla()), Ok(None));
        assert!(is_overflow(&[256, -200, -4096]));
        assert!(!is_overflow(&[256, -200, 4095]));
        i2c.done();
    }

    #[test]
    fn idle_writes_mode_10() {
        let mut i2c = Mock::new(&[T::write(0x1E, vec![0x02, 0x02])]);
        let mut dev = Hmc5843::new(i2c.clone());
        assert_eq!(dev.idle(), Ok(()));
        i2c.done();
    }

    #[test]
    fn a_reading_converts_at_its_own_gain() {
        // The same counts at two gains: each converts as ubk_proto::si does at that gain.
        let counts = [390, -13, 2047];
        let si = |counts_per_gauss| {
            SiScales::new(&RawScales {
                mag_counts_per_gauss: counts_per_gauss,
                ..RawScales::default()
            })
            .mag_micro_tesla(counts)
            .map(f32::to_bits)
        };
        let wide = MagCounts::new(counts, Gain::Ga4_5).micro_tesla();
        let default = MagCounts::new(counts, Gain::Ga1_0).micro_tesla();
        assert_eq!(wide.map(|m| m.map(f32::to_bits)), Some(si(390)));
        assert_eq!(default.map(|m| m.map(f32::to_bits)), Some(si(1300)));
        assert_ne!(wide, default);
        assert!(wide.is_some_and(|[x, _, _]| (x - 100.0).abs() < 1e-4));
    }

    #[test]
    fn a_driver_reads_at_the_gain_it_configures() {
        let mut i2c = Mock::new(&[
            T::write_read(0x1E, vec![0x0A], b"H43".to_vec()),
            T::write(0x1E, vec![0x00, 0x10]), // 10 Hz = 100 << 2
            T::write(0x1E, vec![0x01, 0x00]), // ±0.7 Ga = 000 << 5
            T::write(0x1E, vec![0x02, 0x00]),
            T::write_read(0x1E, vec![0x03], vec![0; 6]),
        ]);
        let mut dev = Hmc5843::new(i2c.clone()).with_gain(Gain::Ga0_7);
        assert_eq!(dev.init(OutputRate::Hz10), Ok(()));
        assert_eq!(dev.read().map(|r| r.gain()), Ok(Gain::Ga0_7));
        i2c.done();
    }

    #[test]
    fn scale_follows_the_gain_table() {
        assert_eq!(Gain::Ga1_5.counts_per_gauss(), 970);
        assert_eq!(OutputRate::Hz0_5.millihertz(), 500);
    }
}
