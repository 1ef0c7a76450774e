//! ADXL345 three-axis accelerometer on I²C (Analog Devices datasheet, Rev. E).
//!
//! The board runs it in full resolution at ±16 g ([`DataFormat::FULL_RES_16G`]): a constant
//! 3.9 mg/LSB over the whole range, 13 bits at ±16 g. A reading ([`AccelCounts`]) carries
//! the format it was read in, so its conversion to SI cannot use another scale. Readings are
//! polled: the firmware's timer decides when to sample, and `INT_SOURCE.DATA_READY` tells
//! whether a new conversion arrived since the last read. The FIFO stays in bypass mode (one
//! fresh sample per timer tick is all the filter needs).

use embedded_hal::delay::DelayNs;
use embedded_hal::i2c::I2c;
use ubk_proto::{RawScales, SiScales};

use crate::Error;
use crate::registers::Registers;

/// Register addresses (datasheet Table 19).
pub mod reg {
    /// Device ID, reads [`super::DEVICE_ID`].
    pub const DEVID: u8 = 0x00;
    /// Data rate and power mode control.
    pub const BW_RATE: u8 = 0x2C;
    /// Power-saving features control (`MEASURE` is bit 3).
    pub const POWER_CTL: u8 = 0x2D;
    /// Interrupt enable control.
    pub const INT_ENABLE: u8 = 0x2E;
    /// Source of interrupts (`DATA_READY` is bit 7).
    pub const INT_SOURCE: u8 = 0x30;
    /// Data format control (self-test, full resolution, range).
    pub const DATA_FORMAT: u8 = 0x31;
    /// X-axis data 0; the six data bytes X0 X1 Y0 Y1 Z0 Z1 follow, little-endian.
    pub const DATAX0: u8 = 0x32;
    /// FIFO control.
    pub const FIFO_CTL: u8 = 0x38;
}

/// The fixed value of `DEVID`.
pub const DEVICE_ID: u8 = 0xE5;
/// `POWER_CTL.MEASURE`.
const POWER_CTL_MEASURE: u8 = 1 << 3;
/// `INT_SOURCE.DATA_READY` (also the `INT_ENABLE` bit).
const DATA_READY: u8 = 1 << 7;
/// `DATA_FORMAT.FULL_RES`.
const DATA_FORMAT_FULL_RES: u8 = 1 << 3;
/// `DATA_FORMAT.SELF_TEST`.
const DATA_FORMAT_SELF_TEST: u8 = 1 << 7;
/// `FIFO_CTL` bypass mode.
const FIFO_BYPASS: u8 = 0x00;

/// The scale at ±2 g, and at every range in full resolution: 3.9 mg/LSB = 3900 µg/LSB
/// (datasheet Table 1, typical).
const UG_PER_LSB_FINEST: u16 = 3900;

/// Measurement range (`DATA_FORMAT` bits 1:0).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(u8)]
pub enum Range {
    /// ±2 g.
    G2 = 0b00,
    /// ±4 g.
    G4 = 0b01,
    /// ±8 g.
    G8 = 0b10,
    /// ±16 g.
    G16 = 0b11,
}

/// The output format (`DATA_FORMAT`'s resolution and range, right-justified): what a count
/// means.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct DataFormat {
    /// The measurement range.
    pub range: Range,
    /// `FULL_RES`: 3.9 mg/LSB at every range (more bits at wider ranges) instead of 10 bits
    /// over the range.
    pub full_resolution: bool,
}

impl DataFormat {
    /// Full resolution at ±16 g, the board's format: 3.9 mg/LSB, 13 bits.
    pub const FULL_RES_16G: DataFormat = DataFormat {
        range: Range::G16,
        full_resolution: true,
    };

    /// The scale in µg per count (datasheet Table 1, typical): 3900 in full resolution;
    /// 10-bit output doubles it with each range step (3900, 7800, 15 600, 31 200).
    pub const fn ug_per_lsb(self) -> u16 {
        if self.full_resolution {
            UG_PER_LSB_FINEST
        } else {
            UG_PER_LSB_FINEST << (self.range as u8)
        }
    }

    /// The `DATA_FORMAT` register value (self-test off, right-justified).
    const fn bits(self) -> u8 {
        let full = if self.full_resolution {
            DATA_FORMAT_FULL_RES
        } else {
            0
        };
        full | self.range as u8
    }
}

/// One reading: the three axes' counts and the format they were read in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct AccelCounts {
    counts: [i16; 3],
    format: DataFormat,
}

impl AccelCounts {
    /// Counts read in `format` (a recording's, say, whose format is known).
    pub const fn new(counts: [i16; 3], format: DataFormat) -> Self {
        Self { counts, format }
    }

    /// The raw counts, sensor axes, as the part gave them (what the raw stream carries).
    pub const fn counts(&self) -> [i16; 3] {
        self.counts
    }

    /// The format the counts were read in.
    pub const fn format(&self) -> DataFormat {
        self.format
    }

    /// Specific force in m/s², sensor axes, at the reading's own scale, converted exactly as
    /// the firmware's fusion input and the host's re-fusion are ([`ubk_proto::si`]).
    pub fn m_s2(&self) -> [f32; 3] {
        let scales = RawScales {
            accel_ug_per_lsb: self.format.ug_per_lsb(),
            ..RawScales::default()
        };
        SiScales::new(&scales).accel_m_s2(self.counts)
    }
}

/// The I²C address, chosen by the ALT ADDRESS pin.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Address {
    /// ALT ADDRESS low: 0x53 (the board's wiring).
    AltLow,
    /// ALT ADDRESS high: 0x1D.
    AltHigh,
}

impl Address {
    /// The 7-bit address.
    pub const fn addr(self) -> u8 {
        match self {
            Address::AltLow => 0x53,
            Address::AltHigh => 0x1D,
        }
    }
}

/// Output data rate (`BW_RATE` rate code, datasheet Table 7; bandwidth is half the rate).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(u8)]
pub enum OutputRate {
    /// 100 Hz (code 1010).
    Hz100 = 0x0A,
    /// 200 Hz (code 1011).
    Hz200 = 0x0B,
    /// 400 Hz (code 1100).
    Hz400 = 0x0C,
    /// 800 Hz (code 1101).
    Hz800 = 0x0D,
    /// 1600 Hz (code 1110).
    Hz1600 = 0x0E,
    /// 3200 Hz (code 1111).
    Hz3200 = 0x0F,
}

impl OutputRate {
    /// The slowest rate whose bandwidth (rate / 2) covers a sampling rate: the part then
    /// filters what the sampling would alias, and a new conversion is ready at every tick.
    pub const fn for_sampling_hz(sampling_hz: u16) -> Self {
        match sampling_hz {
            0..=50 => OutputRate::Hz100,
            51..=100 => OutputRate::Hz200,
            101..=200 => OutputRate::Hz400,
            201..=400 => OutputRate::Hz800,
            401..=800 => OutputRate::Hz1600,
            _ => OutputRate::Hz3200,
        }
    }
}

/// Self-test limits in LSB at 3.9 mg/LSB, per axis `[min, max]`: datasheet Table 15
/// (full resolution, Vs = 2.5 V: x 50..540, y −540..−50, z 75..875) scaled by Table 14's
/// factors for Vs = 3.3 V, at which the board runs (x, y × 1.77; z × 1.47).
pub const SELF_TEST_LIMITS_LSB: [[i16; 2]; 3] = [[89, 956], [-956, -89], [110, 1286]];

/// How many samples the self-test averages in each state.
const SELF_TEST_SAMPLES: i32 = 8;
/// Poll budget for one data-ready wait, at [`POLL_INTERVAL_US`] per poll (20 ms in all).
const READY_POLLS: u32 = 200;
/// Delay between data-ready polls.
const POLL_INTERVAL_US: u32 = 100;

/// An ADXL345 on an I²C bus.
#[derive(Debug)]
pub struct Adxl345<I2C> {
    regs: Registers<I2C>,
    format: DataFormat,
}

impl<I2C: I2c> Adxl345<I2C> {
    /// A driver for the part at `address`, in the board's format,
    /// [`DataFormat::FULL_RES_16G`]. Talks to nothing until [`init`](Self::init).
    pub fn new(i2c: I2C, address: Address) -> Self {
        Self {
            regs: Registers::new(i2c, address.addr()),
            format: DataFormat::FULL_RES_16G,
        }
    }

    /// The same driver with `format` instead, which [`init`](Self::init) configures and
    /// every [`read`](Self::read) is tagged with. A driver made for a part that another
    /// instance initialised must be given the same format.
    pub fn with_format(self, format: DataFormat) -> Self {
        Self { format, ..self }
    }

    /// The format this driver configures and reads in.
    pub fn format(&self) -> DataFormat {
        self.format
    }

    /// Gives the bus back.
    pub fn release(self) -> I2C {
        self.regs.release()
    }

    /// Checks the device id, then configures the driver's [`format`](Self::format) at
    /// `rate`, FIFO bypass, and starts measuring. Safe to call again to re-initialise after
    /// a bus fault.
    pub fn init(&mut self, rate: OutputRate) -> Result<(), Error<I2C::Error>> {
        let id = self.regs.read(reg::DEVID)?;
        if id != DEVICE_ID {
            return Err(Error::WrongDevice { id });
        }
        // Configure in standby (datasheet: change settings with MEASURE cleared).
        self.regs.write(reg::POWER_CTL, 0)?;
        self.regs.write(reg::BW_RATE, rate as u8)?;
        self.regs.write(reg::DATA_FORMAT, self.format.bits())?;
        self.regs.write(reg::FIFO_CTL, FIFO_BYPASS)?;
        self.regs.write(reg::INT_ENABLE, DATA_READY)?;
        self.regs.write(reg::POWER_CTL, POWER_CTL_MEASURE)?;
        Ok(())
    }

    /// Whether a conversion arrived since the data registers were last read.
    pub fn data_ready(&mut self) -> Result<bool, Error<I2C::Error>> {
        Ok(self.regs.read(reg::INT_SOURCE)? & DATA_READY != 0)
    }

    /// The three axes, in one six-byte burst so that the axes belong to the same conversion
    /// (datasheet: "multiple-byte read … is recommended"), tagged with the driver's format.
    pub fn read(&mut self) -> Result<AccelCounts, Error<I2C::Error>> {
        let mut buf = [0u8; 6];
        self.regs.read_burst(reg::DATAX0, &mut buf)?;
        let counts = [
            i16::from_le_bytes([buf[0], buf[1]]),
            i16::from_le_bytes([buf[2], buf[3]]),
            i16::from_le_bytes([buf[4], buf[5]]),
        ];
        Ok(AccelCounts::new(counts, self.format))
    }

    /// Runs the self-test: the average output with `SELF_TEST` set minus the average without
    /// must lie within [`SELF_TEST_LIMITS_LSB`]. Leaves the part measuring normally. Hold
    /// the board still while it runs (about 20 output periods). The datasheet's limits hold
    /// at output rates of 100–800 Hz and 3200 Hz only: [`init`](Self::init) with one of those
    /// first (not [`OutputRate::Hz1600`]); and in [`DataFormat::FULL_RES_16G`] only (another
    /// format is an [`Error::InvalidArgument`], before any bus traffic).
    pub fn self_test(&mut self, delay: &mut impl DelayNs) -> Result<[i16; 3], Error<I2C::Error>> {
        if self.format != DataFormat::FULL_RES_16G {
            return Err(Error::InvalidArgument);
        }
        let format = self.format.bits();
        let off = self.average(delay)?;
        self.regs
            .write(reg::DATA_FORMAT, format | DATA_FORMAT_SELF_TEST)?;
        // Let the electrostatic force settle: discard one conversion.
        let settled = self
            .wait_ready(delay)
            .and_then(|()| self.read().map(|_| ()));
        let on = settled.and_then(|()| self.average(delay));
        // Always leave self-test, even when a read failed.
        self.regs.write(reg::DATA_FORMAT, format)?;
        let on = on?;
        let mut delta = [0i16; 3];
        for axis in 0..3 {
            let d = on[axis] - off[axis];
            let [lo, hi] = SELF_TEST_LIMITS_LSB[axis];
            if !(i32::from(lo)..=i32::from(hi)).contains(&d) {
                return Err(Error::SelfTestFailed);
            }
            // Within the limits above, so it fits an i16.
            delta[axis] = d as i16;
        }
        Ok(delta)
    }

    fn average(&mut self, delay: &mut impl DelayNs) -> Result<[i32; 3], Error<I2C::Error>> {
        let mut sum = [0i32; 3];
        for _ in 0..SELF_TEST_SAMPLES {
            self.wait_ready(delay)?;
            let counts = self.read()?.counts();
            for axis in 0..3 {
                sum[axis] += i32::from(counts[axis]);
            }
        }
        Ok(sum.map(|s| s / SELF_TEST_SAMPLES))
    }

    fn wait_ready(&mut self, delay: &mut impl DelayNs) -> Result<(), Error<I2C::Error>> {
        for _ in 0..READY_POLLS {
            if self.data_ready()? {
                return Ok(());
            }
            delay.delay_us(POLL_INTERVAL_US);
        }
        Err(Error::Timeout)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_hal_mock::eh1::delay::NoopDelay;
    use embedded_hal_mock::eh1::i2c::{Mock, Transaction as T};
    use std::vec::Vec;

    const A: u8 = 0x53;

    fn init_transactions(rate: u8) -> [T; 7] {
        [
            T::write_read(A, vec![0x00], vec![0xE5]),
            T::write(A, vec![0x2D, 0x00]),
            T::write(A, vec![0x2C, rate]),
            T::write(A, vec![0x31, 0x0B]),
            T::write(A, vec![0x38, 0x00]),
            T::write(A, vec![0x2E, 0x80]),
            T::write(A, vec![0x2D, 0x08]),
        ]
    }

    #[test]
    fn init_checks_id_and_configures_full_resolution_16g() {
        let mut i2c = Mock::new(&init_transactions(0x0D));
        let mut dev = Adxl345::new(i2c.clone(), Address::AltLow);
        assert_eq!(dev.init(OutputRate::Hz800), Ok(()));
        i2c.done();
    }

    #[test]
    fn init_rejects_a_wrong_device_id() {
        let mut i2c = Mock::new(&[T::write_read(A, vec![0x00], vec![0x3C])]);
        let mut dev = Adxl345::new(i2c.clone(), Address::AltLow);
        assert_eq!(
            dev.init(OutputRate::Hz100),
            Err(Error::WrongDevice { id: 0x3C })
        );
        i2c.done();
    }

    #[test]
    fn alt_high_address_is_0x1d() {
        let mut i2c = Mock::new(&[T::write_read(0x1D, vec![0x30], vec![0x80])]);
        let mut dev = Adxl345::new(i2c.clone(), Address::AltHigh);
        assert_eq!(dev.data_ready(), Ok(true));
        i2c.done();
    }

    #[test]
    fn reads_six_bytes_little_endian_in_one_burst() {
        let mut i2c = Mock::new(&[T::write_read(
            A,
            vec![0x32],
            vec![0x00, 0x01, 0xFF, 0xFF, 0x18, 0xF0],
        )]);
        let mut dev = Adxl345::new(i2c.clone(), Address::AltLow);
        let reading = dev.read();
        assert_eq!(reading.map(|r| r.counts()), Ok([256, -1, -4072]));
        assert_eq!(reading.map(|r| r.format()), Ok(DataFormat::FULL_RES_16G));
        i2c.done();
    }

    #[test]
    fn one_g_is_256_lsb() {
        let [x, _, _] = AccelCounts::new([256, 0, 0], DataFormat::FULL_RES_16G).m_s2();
        assert!((x - 9.789).abs() < 0.01, "{x}");
    }

    const TEN_BIT_8G: DataFormat = DataFormat {
        range: Range::G8,
        full_resolution: false,
    };

    #[test]
    fn formats_configure_their_data_format_and_scale() {
        assert_eq!(DataFormat::FULL_RES_16G.bits(), 0x0B);
        assert_eq!(TEN_BIT_8G.bits(), 0x02);
        let ten_bit = |range| DataFormat {
            range,
            full_resolution: false,
        };
        assert_eq!(
            [Range::G2, Range::G4, Range::G8, Range::G16].map(|r| ten_bit(r).ug_per_lsb()),
            [3900, 7800, 15_600, 31_200]
        );
        for range in [Range::G2, Range::G4, Range::G8, Range::G16] {
            let full = DataFormat {
                range,
                full_resolution: true,
            };
            assert_eq!(full.ug_per_lsb(), 3900);
        }
    }

    #[test]
    fn a_reading_converts_at_its_own_format() {
        // The same counts in two formats: each converts as ubk_proto::si does at that scale.
        let counts = [256, -100, 7];
        let si = |ug_per_lsb| {
            SiScales::new(&RawScales {
                accel_ug_per_lsb: ug_per_lsb,
                ..RawScales::default()
            })
            .accel_m_s2(counts)
        };
        let full = AccelCounts::new(counts, DataFormat::FULL_RES_16G).m_s2();
        let coarse = AccelCounts::new(counts, TEN_BIT_8G).m_s2();
        assert_eq!(full.map(f32::to_bits), si(3900).map(f32::to_bits));
        assert_eq!(coarse.map(f32::to_bits), si(15_600).map(f32::to_bits));
        assert!(
            (coarse[0] - 4.0 * full[0]).abs() < 1e-5,
            "{coarse:?} {full:?}"
        );
        // The board's format converts with the scale it announces (ubk-node's board scales).
        assert_eq!(
            full.map(f32::to_bits),
            SiScales::new(&RawScales::default())
                .accel_m_s2(counts)
                .map(f32::to_bits)
        );
    }

    #[test]
    fn a_driver_reads_in_the_format_it_configures() {
        let mut script = init_transactions(0x0A).to_vec();
        script[3] = T::write(A, vec![0x31, 0x02]);
        script.push(T::write_read(A, vec![0x32], vec![0x40, 0, 0, 0, 0, 0]));
        let mut i2c = Mock::new(&script);
        let mut dev = Adxl345::new(i2c.clone(), Address::AltLow).with_format(TEN_BIT_8G);
        assert_eq!(dev.format(), TEN_BIT_8G);
        assert_eq!(dev.init(OutputRate::Hz100), Ok(()));
        assert_eq!(dev.read().map(|r| r.format()), Ok(TEN_BIT_8G));
        i2c.done();
    }

    #[test]
    fn self_test_refuses_other_formats_before_touching_the_bus() {
        let mut i2c = Mock::new(&[]);
        let mut dev = Adxl345::new(i2c.clone(), Address::AltLow).with_format(TEN_BIT_8G);
        assert_eq!(dev.self_test(&mut NoopDelay), Err(Error::InvalidArgument));
        i2c.done();
    }

    #[test]
    fn rate_choice_covers_the_sampling_bandwidth() {
        assert_eq!(OutputRate::for_sampling_hz(200), OutputRate::Hz400);
        assert_eq!(OutputRate::for_sampling_hz(1000), OutputRate::Hz3200);
        assert_eq!(OutputRate::for_sampling_hz(100), OutputRate::Hz200);
    }

    #[test]
    fn bus_errors_are_typed() {
        use embedded_hal::i2c::ErrorKind;
        let mut i2c =
            Mock::new(&[T::write_read(A, vec![0x00], vec![0x00]).with_error(ErrorKind::Other)]);
        let mut dev = Adxl345::new(i2c.clone(), Address::AltLow);
        assert_eq!(
            dev.init(OutputRate::Hz100),
            Err(Error::Bus(ErrorKind::Other))
        );
        i2c.done();
    }

    fn sample(x: i16, y: i16, z: i16) -> [T; 2] {
        let b = |v: i16| v.to_le_bytes();
        let (bx, by, bz) = (b(x), b(y), b(z));
        [
            T::write_read(A, vec![0x30], vec![0x80]),
            T::write_read(
                A,
                vec![0x32],
                vec![bx[0], bx[1], by[0], by[1], bz[0], bz[1]],
            ),
        ]
    }

    fn self_test_script(on: [i16; 3]) -> Vec<T> {
        let mut t = Vec::new();
        for _ in 0..8 {
            t.extend(sample(10, -20, 256));
        }
        t.push(T::write(A, vec![0x31, 0x8B]));
        t.extend(sample(0, 0, 0)); // discarded settling conversion
        for _ in 0..8 {
            t.extend(sample(10 + on[0], -20 + on[1], 256 + on[2]));
        }
        t.push(T::write(A, vec![0x31, 0x0B]));
        t
    }

    #[test]
    fn self_test_passes_within_the_limits_and_restores_the_format() {
        let mut i2c = Mock::new(&self_test_script([300, -300, 400]));
        let mut dev = Adxl345::new(i2c.clone(), Address::AltLow);
        assert_eq!(dev.self_test(&mut NoopDelay), Ok([300, -300, 400]));
        i2c.done();
    }

    #[test]
    fn self_test_fails_outside_the_limits() {
        // A stuck Y axis: no response to the electrostatic force.
        let mut i2c = Mock::new(&self_test_script([300, 0, 400]));
        let mut dev = Adxl345::new(i2c.clone(), Address::AltLow);
        assert_eq!(dev.self_test(&mut NoopDelay), Err(Error::SelfTestFailed));
        i2c.done();
    }

    #[test]
    fn waiting_for_data_ready_is_bounded() {
        let mut script = Vec::new();
        for _ in 0..READY_POLLS {
            script.push(T::write_read(A, vec![0x30], vec![0x00]));
        }
        let mut i2c = Mock::new(&script);
        let mut dev = Adxl345::new(i2c.clone(), Address::AltLow);
        assert_eq!(dev.wait_ready(&mut NoopDelay), Err(Error::Timeout));
        i2c.done();
    }
}
