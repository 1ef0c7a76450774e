//! The board under the simulated node: [`ubk_node::Hardware`] over the simulator's sensor
//! models (which produce the counts the firmware's drivers read) and the board clock.

use super::{MAG_DECIMATION, MagDisturbance};
use crate::clock::BoardClock;
use crate::sensors::{Adxl345, Hmc5843, Lpy5150al};
use crate::subject::ImuTruth;
use ubk_core::types::{Quat, Vec3};
use ubk_node::calibration_store::{RECORD_LEN, StorageFault};
use ubk_node::{Hardware, Sensor, SensorFault};

/// Simulated sensors read at the truth of the current sensor period, and the board clock at
/// its simulation time. Its parts never fail.
#[derive(Debug, Clone)]
pub(super) struct SimHardware {
    pub(super) accel: Adxl345,
    pub(super) gyro: Lpy5150al,
    pub(super) mag: Hmc5843,
    pub(super) clock: BoardClock,
    disturbances: Vec<MagDisturbance>,
    earth_field_in_world_gauss: Vec3,
    /// What the sensors see in the current sensor period.
    pub(super) truth: ImuTruth,
    /// Simulation time of the current sensor period (or of the bytes being received).
    pub(super) now_secs: f64,
    /// Sensor periods since power-on: the HMC5843 converts once every [`MAG_DECIMATION`].
    pub(super) sensor_periods: u64,
    /// The conversion the last magnetometer read returned.
    last_mag_conversion: Option<u64>,
    /// The rate the node's sample timer runs at.
    pub(super) rate_hz: u16,
    /// The status LED.
    pub(super) led: bool,
    /// The board's calibration storage, like the blue pill's flash page (erased: all 0xFF).
    /// It survives the node's reboots; a new board starts erased.
    pub(super) stored_calibration: [u8; RECORD_LEN],
}

impl SimHardware {
    pub(super) fn new(
        sensors: (Adxl345, Lpy5150al, Hmc5843),
        clock: BoardClock,
        disturbances: Vec<MagDisturbance>,
        earth_field_in_world_gauss: Vec3,
    ) -> Self {
        let (accel, gyro, mag) = sensors;
        Self {
            accel,
            gyro,
            mag,
            clock,
            disturbances,
            earth_field_in_world_gauss,
            truth: ImuTruth {
                world_from_sensor: Quat::identity(),
                omega_in_sensor_rad_s: Vec3::zeros(),
                specific_force_in_sensor_m_s2: Vec3::zeros(),
                position_in_world_m: Vec3::zeros(),
            },
            now_secs: 0.0,
            sensor_periods: 0,
            last_mag_conversion: None,
            rate_hz: 0,
            led: false,
            stored_calibration: [0xFF; RECORD_LEN],
        }
    }

    /// The field at the board now: the earth's and any disturbance under way, world frame.
    fn field_in_world_gauss(&self) -> Vec3 {
        let t = self.now_secs;
        self.disturbances
            .iter()
            .filter(|d| t >= d.start_secs && t < d.start_secs + d.duration_secs)
            .fold(self.earth_field_in_world_gauss, |f, d| {
                f + d.field_in_world_gauss
            })
    }
}

impl Hardware for SimHardware {
    fn read_accel(&mut self) -> Result<[i16; 3], SensorFault> {
        Ok(self
            .accel
            .sample_counts(self.truth.specific_force_in_sensor_m_s2))
    }

    fn read_gyro(&mut self) -> Result<[u16; 3], SensorFault> {
        Ok(self.gyro.sample_counts(self.truth.omega_in_sensor_rad_s))
    }

    fn read_mag(&mut self) -> Result<Option<[i16; 3]>, SensorFault> {
        // The HMC5843 converts continuously at 50 Hz; a read between two conversions has
        // nothing new (as the blue pill's 50 Hz pacing of the part).
        let conversion = self.sensor_periods / MAG_DECIMATION;
        if self.last_mag_conversion == Some(conversion) {
            return Ok(None);
        }
        self.last_mag_conversion = Some(conversion);
        let field = self.truth.world_from_sensor.inverse() * self.field_in_world_gauss();
        Ok(Some(self.mag.sample_counts(field)))
    }

    fn recover(&mut self, _sensor: Sensor) -> bool {
        true
    }

    fn set_sample_rate(&mut self, rate_hz: u16) {
        self.rate_hz = rate_hz;
    }

    fn set_led(&mut self, on: bool) {
        self.led = on;
    }

    fn now_micros(&mut self) -> u32 {
        // The firmware's 32-bit microsecond timer wraps.
        (self.clock.board_micros(self.now_secs) & 0xFFFF_FFFF) as u32
    }

    fn load_calibration(&mut self) -> Result<[u8; RECORD_LEN], StorageFault> {
        Ok(self.stored_calibration)
    }

    fn store_calibration(&mut self, record: &[u8; RECORD_LEN]) -> Result<(), StorageFault> {
        self.stored_calibration = *record;
        Ok(())
    }

    fn erase_calibration(&mut self) -> Result<(), StorageFault> {
        self.stored_calibration = [0xFF; RECORD_LEN];
        Ok(())
    }
}
