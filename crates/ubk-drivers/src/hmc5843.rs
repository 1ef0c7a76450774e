//! HMC5843 three-axis magnetometer on I²C (Honeywell datasheet, HMC5843 rev. —, 2009).
//!
//! Continuous-measurement mode at one of its output rates (0.5–50 Hz), one of its eight gains.
//! The data registers are big-endian two's complement in the order X, Y, Z (the later
//! HMC5883L swapped Y and Z; this part did not). A channel that overflowed or underflowed
//! reads −4096 ([`OVERFLOW`]) until the next valid measurement.

use embedded_hal::i2c::I2c;

use crate::Error;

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

    /// Microtesla per count at this gain (1 Ga = 100 µT).
    pub fn micro_tesla_per_count(self) -> f32 {
        100.0 / f32::from(self.counts_per_gauss())
    }
}

/// An HMC5843 on an I²C bus.
#[derive(Debug)]
pub struct Hmc5843<I2C> {
    i2c: I2C,
    gain: Gain,
}

impl<I2C: I2c> Hmc5843<I2C> {
    /// A driver for the part. Talks to nothing until [`init`](Self::init).
    pub fn new(i2c: I2C) -> Self {
        Self {
            i2c,
            gain: Gain::Ga1_0,
        }
    }

    /// Gives the bus back.
    pub fn release(self) -> I2C {
        self.i2c
    }

    /// The gain set by the last successful [`init`](Self::init).
    pub fn gain(&self) -> Gain {
        self.gain
    }

    /// Checks the identification registers, then sets the rate (normal measurement
    /// configuration, no bias), the gain and continuous mode. Safe to call again after a
    /// bus fault. The first measurement is ready one output period later.
    pub fn init(&mut self, rate: OutputRate, gain: Gain) -> Result<(), Error<I2C::Error>> {
        let mut id = [0u8; 3];
        self.i2c.write_read(ADDRESS, &[reg::ID_A], &mut id)?;
        if id != IDENTIFICATION {
            return Err(Error::WrongDevice { id: id[0] });
        }
        self.write_reg(reg::CONFIG_A, (rate as u8) << 2)?;
        self.write_reg(reg::CONFIG_B, (gain as u8) << 5)?;
        self.write_reg(reg::MODE, MODE_CONTINUOUS)?;
        self.gain = gain;
        Ok(())
    }

    /// Stops measuring (idle mode) to save power.
    pub fn idle(&mut self) -> Result<(), Error<I2C::Error>> {
        self.write_reg(reg::MODE, MODE_IDLE)
    }

    /// Whether a new measurement is in the data registers (`STATUS.RDY`).
    pub fn data_ready(&mut self) -> Result<bool, Error<I2C::Error>> {
        let mut s = [0u8; 1];
        self.i2c.write_read(ADDRESS, &[reg::STATUS], &mut s)?;
        Ok(s[0] & STATUS_RDY != 0)
    }

    /// The three axes in counts, in one six-byte burst (all six must be read for the part
    /// to update them again). A channel at [`OVERFLOW`] is returned as is: see
    /// [`is_overflow`].
    pub fn read_raw(&mut self) -> Result<[i16; 3], Error<I2C::Error>> {
        let mut buf = [0u8; 6];
        self.i2c.write_read(ADDRESS, &[reg::DATA_X_MSB], &mut buf)?;
        Ok([
            i16::from_be_bytes([buf[0], buf[1]]),
            i16::from_be_bytes([buf[2], buf[3]]),
            i16::from_be_bytes([buf[4], buf[5]]),
        ])
    }

    fn write_reg(&mut self, reg: u8, value: u8) -> Result<(), Error<I2C::Error>> {
        self.i2c.write(ADDRESS, &[reg, value])?;
        Ok(())
    }
}

/// Whether any channel holds the overflow value, in which case the reading is unusable.
pub fn is_overflow(raw: &[i16; 3]) -> bool {
    raw.contains(&OVERFLOW)
}

/// Raw counts to microtesla at `gain`, in the sensor's own axes.
pub fn to_micro_tesla(raw: [i16; 3], gain: Gain) -> [f32; 3] {
    let scale = gain.micro_tesla_per_count();
    raw.map(|c| f32::from(c) * scale)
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
        let mut dev = Hmc5843::new(i2c.clone());
        assert_eq!(dev.init(OutputRate::Hz50, Gain::Ga4_5), Ok(()));
        assert_eq!(dev.gain(), Gain::Ga4_5);
        i2c.done();
    }

    #[test]
    fn init_rejects_another_part() {
        // An HMC5883L answers "H43" too, but a missing part reads as 0xFF.
        let mut i2c = Mock::new(&[T::write_read(0x1E, vec![0x0A], vec![0xFF; 3])]);
        let mut dev = Hmc5843::new(i2c.clone());
        assert_eq!(
            dev.init(OutputRate::Hz10, Gain::Ga1_0),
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
        let raw = dev.read_raw();
        assert_eq!(raw, Ok([256, -200, -4096]));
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
    fn scale_follows_the_gain_table() {
        let [x, _, _] = to_micro_tesla([390, 0, 0], Gain::Ga4_5);
        assert!((x - 100.0).abs() < 1e-4);
        assert_eq!(Gain::Ga1_5.counts_per_gauss(), 970);
        assert_eq!(OutputRate::Hz0_5.millihertz(), 500);
    }
}
