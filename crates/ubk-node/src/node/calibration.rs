//! The board's sensor calibration: loaded at boot, the commands that read, write and clear
//! it and start a calibration motion, and the gyro bias calibration's result.
//!
//! What the node applies is what its storage holds: a write or clear that the storage
//! refuses ([`StorageFault::Failed`]) is nacked and changes nothing. A board without storage
//! ([`StorageFault::NoStorage`]) applies the calibration until reset, and its hello carries
//! [`Sensors::CALIBRATION_VOLATILE`]; a stored record refused at boot (CRC, magic, version,
//! values) leaves the board uncalibrated with [`Sensors::CALIBRATION_REFUSED`] until the next
//! successful write or clear.

use ubk_core::fusion::FusionError;
use ubk_proto::{
    Action, CalibrationParts, Command, Converter, Message, NackReason, SensorCalibration, Sensors,
};

use super::{MAX_COMMAND_DURATION_MS, Node, NodeConfig};
use crate::calibration_store::{StorageFault, decode_record, encode_record};
use crate::hardware::Hardware;

impl Node {
    /// The application for a board with calibration storage: loads the stored calibration
    /// (see [`Hardware::load_calibration`]), then queues the hello, which says whether a
    /// stored record was refused.
    pub fn boot(cfg: NodeConfig, hw: &mut impl Hardware) -> Result<Self, FusionError> {
        let mut node = Self::idle(cfg)?;
        node.calibration_flags = match hw.load_calibration() {
            Err(StorageFault::NoStorage) => Sensors::CALIBRATION_VOLATILE,
            Err(StorageFault::Failed) => Sensors::CALIBRATION_REFUSED,
            Ok(record) => match decode_record(&record) {
                Ok(stored) => {
                    node.apply_calibration(&stored.unwrap_or(SensorCalibration::NONE));
                    Sensors::EMPTY
                }
                Err(_) => Sensors::CALIBRATION_REFUSED,
            },
        };
        node.send_hello();
        Ok(node)
    }

    /// The calibration the board applies before fusion.
    pub fn calibration(&self) -> &SensorCalibration {
        self.conv.calibration()
    }

    /// Whether a calibration motion ([`Action::StartCalibrationMotion`]) is in progress: the
    /// person (or the simulator's subject) should be turning the board in every direction.
    pub fn calibration_motion_in_progress(&self) -> bool {
        self.motion_ticks_left > 0
    }

    /// Sample-timer ticks left of the calibration motion in progress (0: none), at the tick
    /// rate it started at ([`Node::rate_hz`], or the idle rate while not streaming).
    pub fn calibration_motion_ticks_left(&self) -> u32 {
        self.motion_ticks_left
    }

    fn apply_calibration(&mut self, calibration: &SensorCalibration) {
        self.conv = Converter::new(&self.cfg.scales, calibration);
    }

    /// Stores `calibration` (`None`: erases the store) and applies it; `Err` if the storage
    /// failed, and then nothing changed.
    fn store_and_apply(
        &mut self,
        calibration: Option<&SensorCalibration>,
        hw: &mut impl Hardware,
    ) -> Result<(), StorageFault> {
        let result = match calibration {
            Some(c) => hw.store_calibration(&encode_record(c)),
            None => hw.erase_calibration(),
        };
        self.calibration_flags = match result {
            Ok(()) => Sensors::EMPTY,
            Err(StorageFault::NoStorage) => Sensors::CALIBRATION_VOLATILE,
            Err(StorageFault::Failed) => return Err(StorageFault::Failed),
        };
        self.apply_calibration(calibration.unwrap_or(&SensorCalibration::NONE));
        Ok(())
    }

    pub(super) fn handle_calibration(&mut self, c: Command, hw: &mut impl Hardware) {
        let ty = c.action.msg_type();
        // A gyro bias calibration ends by storing the calibration: nothing may race it.
        let busy = self.calibration.is_some();
        match c.action {
            Action::ReadCalibration => {
                self.ack(c.id, ty, hw);
                let calibration = *self.calibration();
                self.queue(&Message::Calibration(calibration));
            }
            Action::WriteCalibration(calibration) => {
                if busy {
                    return self.nack(c.id, ty, NackReason::Busy);
                }
                if calibration.check().is_err() {
                    return self.nack(c.id, ty, NackReason::InvalidArgument);
                }
                match self.store_and_apply(Some(&calibration), hw) {
                    Ok(()) => self.ack(c.id, ty, hw),
                    Err(_) => self.nack(c.id, ty, NackReason::StorageFailed),
                }
            }
            Action::ClearCalibration => {
                if busy {
                    return self.nack(c.id, ty, NackReason::Busy);
                }
                match self.store_and_apply(None, hw) {
                    Ok(()) => self.ack(c.id, ty, hw),
                    Err(_) => self.nack(c.id, ty, NackReason::StorageFailed),
                }
            }
            Action::StartCalibrationMotion { duration_ms } => {
                if duration_ms == 0 || duration_ms > MAX_COMMAND_DURATION_MS {
                    return self.nack(c.id, ty, NackReason::InvalidArgument);
                }
                if busy {
                    return self.nack(c.id, ty, NackReason::Busy);
                }
                // Blinks like Identify for as long as the motion lasts.
                self.motion_ticks_left = self.ms_to_ticks(duration_ms).max(1);
                self.identify_ticks_left = self.motion_ticks_left;
                self.ack(c.id, ty, hw);
            }
            _ => {}
        }
    }

    /// The end of a still gyro bias calibration: the mean count per axis, to 1/256 count,
    /// becomes the calibration's zero rate (stored, applied, then acked and followed by the
    /// new [`Message::Calibration`]).
    pub(super) fn finish_gyro_bias(
        &mut self,
        command_id: u8,
        sum: [u32; 3],
        samples: u32,
        hw: &mut impl Hardware,
    ) {
        let ty = ubk_proto::msg_type::CALIBRATE_GYRO_BIAS;
        let n = samples.max(1);
        let zero = i32::from(self.conv.scales().gyro_zero_counts) << 8;
        let mut calibration = *self.calibration();
        for (q, &s) in calibration.gyro_zero_q8.iter_mut().zip(&sum) {
            // Whole counts and the rounded 1/256 remainder apart, in u32 (a sum of up to
            // 60 s at 1 kHz of 12-bit counts shifted by 8 would not fit; a u64 division
            // costs ~0.9 KiB of flash). remainder · 256 < 60 001 · 256 < 2^24.
            let mean_q8 = ((s / n) << 8) + ((s % n) * 256 + n / 2) / n;
            *q = (mean_q8 as i32 - zero).clamp(i32::from(i16::MIN), i32::from(i16::MAX)) as i16;
        }
        calibration.parts = calibration.parts | CalibrationParts::GYRO;
        match self.store_and_apply(Some(&calibration), hw) {
            Ok(()) => {
                self.ack(command_id, ty, hw);
                // The raw stream is the counts as read: a host re-fusing a recording needs
                // the new zero rate from this sample on, so it follows the ack unasked.
                self.queue(&Message::Calibration(calibration));
            }
            Err(_) => self.nack(command_id, ty, NackReason::StorageFailed),
        }
    }
}
