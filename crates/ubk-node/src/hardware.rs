//! What the application needs from a board.

use crate::calibration_store::{RECORD_LEN, StorageFault};

/// One of the board's sensors.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sensor {
    /// ADXL345 accelerometer.
    Accel,
    /// LPY5150AL gyroscope (through the ADC).
    Gyro,
    /// HMC5843 magnetometer.
    Mag,
}

impl Sensor {
    /// All sensors, in a fixed order.
    pub const ALL: [Sensor; 3] = [Sensor::Accel, Sensor::Gyro, Sensor::Mag];

    /// The hello's bit for this sensor.
    pub const fn bit(self) -> ubk_proto::Sensors {
        match self {
            Sensor::Accel => ubk_proto::Sensors::ACCEL,
            Sensor::Gyro => ubk_proto::Sensors::GYRO,
            Sensor::Mag => ubk_proto::Sensors::MAG,
        }
    }

    /// Index into per-sensor arrays.
    pub const fn index(self) -> usize {
        self as usize
    }
}

/// A sensor did not answer (bus error, NACK, timeout, implausible data). What exactly went
/// wrong stays inside the board; the application counts it and retries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SensorFault;

/// The board under the application. Every method returns promptly (bounded waits only).
pub trait Hardware {
    /// Accelerometer counts (ADXL345 full resolution, 3.9 mg/LSB), sensor axes.
    fn read_accel(&mut self) -> Result<[i16; 3], SensorFault>;

    /// Gyro ADC counts of the 4× outputs, sensor axes (zero rate near
    /// [`ubk_proto::RawScales::gyro_zero_counts`]).
    fn read_gyro(&mut self) -> Result<[u16; 3], SensorFault>;

    /// A new magnetometer reading if one is due at this tick (the board paces the
    /// magnetometer at its own rate), `None` otherwise. Overflowed channels read −4096.
    fn read_mag(&mut self) -> Result<Option<[i16; 3]>, SensorFault>;

    /// Tries to bring `sensor` back: I²C bus recovery and re-initialisation. `true` if it
    /// answers again.
    fn recover(&mut self, sensor: Sensor) -> bool;

    /// Reprograms the sample timer to `rate_hz` (already checked against the maximum).
    fn set_sample_rate(&mut self, rate_hz: u16);

    /// Switches the status LED.
    fn set_led(&mut self, on: bool);

    /// A free-running microsecond clock (wrapping).
    fn now_micros(&mut self) -> u32;

    /// The stored calibration record ([`crate::calibration_store`]), read at boot by
    /// [`crate::Node::boot`]. The default: no storage (a calibration lasts until reset, and
    /// the hello says so).
    fn load_calibration(&mut self) -> Result<[u8; RECORD_LEN], StorageFault> {
        Err(StorageFault::NoStorage)
    }

    /// Replaces the stored record by `record` (erase and program; may take tens of ms).
    fn store_calibration(&mut self, record: &[u8; RECORD_LEN]) -> Result<(), StorageFault> {
        let _ = record;
        Err(StorageFault::NoStorage)
    }

    /// Erases the stored record.
    fn erase_calibration(&mut self) -> Result<(), StorageFault> {
        Err(StorageFault::NoStorage)
    }
}
