//! The replayed sensors: one record of the replay file per sample tick.

use ubk_node::calibration_store::RECORD_LEN as CALIBRATION_RECORD_LEN;
use ubk_node::replay::{self, Header, RECORD_LEN, Record};
use ubk_node::{Hardware, Sensor, SensorFault, StorageFault};

use crate::semihost::File;

/// Records read from the file per semihosting call.
const CHUNK_RECORDS: usize = 32;

/// The lm3s6965evb "board": replayed sensors, a tick clock, no LED.
pub struct ReplayBoard {
    file: File,
    header: Header,
    chunk: [u8; CHUNK_RECORDS * RECORD_LEN],
    chunk_len: usize,
    chunk_pos: usize,
    consumed: u32,
    current: Record,
    /// Board time, advanced by one sample period per tick.
    micros: u32,
    period_micros: u32,
    /// Sample rate last set by the application.
    pub rate_hz: u16,
    /// A rate change the main loop must apply to SysTick.
    pub rate_changed: bool,
}

impl ReplayBoard {
    /// Opens the replay file `path` (NUL-terminated) and reads its header.
    pub fn open(path: &[u8], rate_hz: u16) -> Option<Self> {
        let file = File::open(path, false)?;
        let mut head = [0u8; replay::HEADER_LEN];
        if file.read_full(&mut head) != head.len() {
            return None;
        }
        let header = Header::decode(&head).ok()?;
        Some(Self {
            file,
            header,
            chunk: [0; CHUNK_RECORDS * RECORD_LEN],
            chunk_len: 0,
            chunk_pos: 0,
            consumed: 0,
            current: Record::default(),
            micros: 0,
            period_micros: 1_000_000 / u32::from(rate_hz.max(1)),
            rate_hz,
            rate_changed: false,
        })
    }

    /// Steps the clock by one period (every tick, streaming or not).
    pub fn step_clock(&mut self) {
        self.micros = self.micros.wrapping_add(self.period_micros);
    }

    /// Moves to the next record; false when the replay is over.
    pub fn advance(&mut self) -> bool {
        if self.consumed >= self.header.count {
            return false;
        }
        if self.chunk_pos + RECORD_LEN > self.chunk_len {
            self.chunk_len = self.file.read_full(&mut self.chunk);
            self.chunk_pos = 0;
            if self.chunk_len < RECORD_LEN {
                return false;
            }
        }
        match Record::decode(&self.chunk[self.chunk_pos..self.chunk_len]) {
            Ok(r) => self.current = r,
            Err(_) => return false,
        }
        self.chunk_pos += RECORD_LEN;
        self.consumed += 1;
        true
    }
}

impl Hardware for ReplayBoard {
    fn read_accel(&mut self) -> Result<[i16; 3], SensorFault> {
        if self.current.flags & replay::FLAG_ACCEL_FAULT != 0 {
            return Err(SensorFault);
        }
        Ok(self.current.accel)
    }

    fn read_gyro(&mut self) -> Result<[u16; 3], SensorFault> {
        if self.current.flags & replay::FLAG_GYRO_FAULT != 0 {
            return Err(SensorFault);
        }
        Ok(self.current.gyro)
    }

    fn read_mag(&mut self) -> Result<Option<[i16; 3]>, SensorFault> {
        if self.current.flags & replay::FLAG_MAG_FAULT != 0 {
            return Err(SensorFault);
        }
        Ok((self.current.flags & replay::FLAG_MAG != 0).then_some(self.current.mag))
    }

    fn recover(&mut self, sensor: Sensor) -> bool {
        // The replayed part "answers" again once the replay stops marking it faulty.
        let flag = match sensor {
            Sensor::Accel => replay::FLAG_ACCEL_FAULT,
            Sensor::Gyro => replay::FLAG_GYRO_FAULT,
            Sensor::Mag => replay::FLAG_MAG_FAULT,
        };
        self.current.flags & flag == 0
    }

    fn set_sample_rate(&mut self, rate_hz: u16) {
        self.rate_hz = rate_hz;
        self.period_micros = 1_000_000 / u32::from(rate_hz.max(1));
        self.rate_changed = true;
    }

    fn set_led(&mut self, _on: bool) {}

    fn now_micros(&mut self) -> u32 {
        self.micros
    }

    fn load_calibration(&mut self) -> Result<[u8; CALIBRATION_RECORD_LEN], StorageFault> {
        crate::calibration_ram::load()
    }

    fn store_calibration(
        &mut self,
        record: &[u8; CALIBRATION_RECORD_LEN],
    ) -> Result<(), StorageFault> {
        crate::calibration_ram::store(record)
    }

    fn erase_calibration(&mut self) -> Result<(), StorageFault> {
        crate::calibration_ram::erase()
    }
}
