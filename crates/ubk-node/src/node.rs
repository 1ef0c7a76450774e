//! The application's state machine: fixed-rate sampling, fusion, frames out, commands in,
//! and graceful degradation when a sensor stops answering.
//!
//! Per tick (one sample period, from the board's timer): read the sensors that are present
//! (a failing read marks the sensor missing, counts a bus error and schedules a retry once a
//! second through [`Hardware::recover`]), feed the fusion with what arrived (gyro and
//! accelerometer → [`Fusion::update_imu`], gyro alone → [`Fusion::update_gyro`], a
//! magnetometer reading → [`Fusion::update_mag`]), and queue the enabled streams: an
//! orientation [`Sample`], a [`RawSample`], and a [`Status`] once a second. The board keeps
//! streaming whatever it still has; the hello and the status say what is missing.

use ubk_core::fusion::{Fusion, FusionConfig, FusionError};
use ubk_proto::{
    Ack, Action, BoardId, Command, FrameDecoder, Hello, MAX_FRAME_LEN, Message, Nack, NackReason,
    Name, PROTOCOL_VERSION, Quaternion, RawSample, RawScales, Sample, SampleFlags, Sensors, Status,
    Streams, encode_frame, msg_type,
};

use crate::convert::{MAG_NONE, mag_is_overflow};
use crate::hardware::{Hardware, Sensor};
use crate::tx_queue::TxQueue;
use ubk_proto::Converter;

/// Bytes of frames that can wait for the UART: 16 orientation samples with their raw
/// samples, or ~45 ms at 115 200 baud.
pub const TX_QUEUE_LEN: usize = 704;
/// Longest accepted identify or calibration, ms.
pub const MAX_COMMAND_DURATION_MS: u16 = 60_000;
/// Largest spread (max − min, ADC counts, per axis) of the gyro during a bias calibration for
/// the board to count as still: ~12 °/s, well above the ADC noise, well below any motion.
pub const CALIBRATION_MAX_SPREAD_COUNTS: u16 = 10;

/// The sample period the fusion runs with at `rate_hz` (the protocol crate's, which a host
/// re-fusing a recording uses to get the same bits).
pub use ubk_proto::si::sample_period_secs;

/// What a board tells the application at start-up.
#[derive(Debug, Clone, Copy)]
pub struct NodeConfig {
    /// The MCU's unique id.
    pub board_id: BoardId,
    /// The board's name (until `SetName`).
    pub name: Name,
    /// Highest sample rate the board supports, Hz.
    pub max_rate_hz: u16,
    /// Tick rate while not streaming, Hz (the timer always runs; retries and LED use it).
    pub idle_rate_hz: u16,
    /// Sensors that answered at start-up.
    pub sensors: Sensors,
    /// Scales of the raw counts.
    pub scales: RawScales,
    /// Fusion parameters.
    pub fusion: FusionConfig,
}

/// A gyro bias calibration in progress.
#[derive(Debug, Clone, Copy)]
struct Calibration {
    command_id: u8,
    ticks_left: u32,
    samples: u32,
    sum: [u32; 3],
    min: [u16; 3],
    max: [u16; 3],
}

/// Error counters, reported in [`Status`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    /// Sensor reads that failed.
    pub bus_errors: u16,
    /// Ticks that started late because the previous one overran.
    pub overruns: u16,
    /// Frames dropped because the TX queue was full.
    pub dropped_samples: u16,
    /// Received frames rejected (damaged or not a command).
    pub rx_errors: u16,
    /// Samples the fusion rejected (non-finite, saturated).
    pub rejected_samples: u16,
}

fn bump(c: &mut u16) {
    *c = c.saturating_add(1);
}

/// The application. One per board; lives in a `static` or on the main stack (≈1.5 KiB).
#[derive(Debug, Clone)]
pub struct Node {
    cfg: NodeConfig,
    /// Counts → SI with the board's sensor calibration applied (see [`calibration`]).
    conv: Converter,
    /// The calibration state bits of the hello (refused record, volatile storage).
    calibration_flags: Sensors,
    motion_ticks_left: u32,
    fusion: Fusion,
    rate_hz: u16,
    streaming: bool,
    streams: Streams,
    seq: u8,
    ticks_since_status: u16,
    present: Sensors,
    retry_in_ticks: [u16; 3],
    counters: Counters,
    frames: FrameDecoder,
    tx: TxQueue<TX_QUEUE_LEN>,
    calibration: Option<Calibration>,
    identify_ticks_left: u32,
    time_offset_micros: u32,
    reboot_requested: bool,
}

impl Node {
    /// The application for a board described by `cfg`, uncalibrated (a board with
    /// calibration storage starts with [`Node::boot`]). Queues the hello.
    pub fn new(cfg: NodeConfig) -> Result<Self, FusionError> {
        let mut node = Self::idle(cfg)?;
        node.send_hello();
        Ok(node)
    }

    // Inlined into `new` and `boot`: a call would hold one more copy of the node (≈1.3 KiB)
    // on the stack while it is moved out.
    #[inline(always)]
    fn idle(cfg: NodeConfig) -> Result<Self, FusionError> {
        let rate = cfg.idle_rate_hz.clamp(1, cfg.max_rate_hz.max(1));
        let fusion = Fusion::new(cfg.fusion, sample_period_secs(rate))?;
        Ok(Self {
            conv: Converter::uncalibrated(&cfg.scales),
            calibration_flags: Sensors::CALIBRATION_VOLATILE,
            motion_ticks_left: 0,
            fusion,
            rate_hz: rate,
            streaming: false,
            streams: Streams::EMPTY,
            seq: 0,
            ticks_since_status: 0,
            present: cfg.sensors,
            retry_in_ticks: [rate; 3],
            counters: Counters::default(),
            frames: FrameDecoder::new(),
            tx: TxQueue::new(),
            calibration: None,
            identify_ticks_left: 0,
            time_offset_micros: 0,
            reboot_requested: false,
            cfg,
        })
    }

    /// The bytes waiting for the UART: drain them with [`TxQueue::drain`].
    pub fn tx(&mut self) -> &mut TxQueue<TX_QUEUE_LEN> {
        &mut self.tx
    }

    /// The current tick rate, Hz: the board's timer must run at it.
    pub fn rate_hz(&self) -> u16 {
        self.rate_hz
    }

    /// Whether samples are being streamed.
    pub fn is_streaming(&self) -> bool {
        self.streaming
    }

    /// The sensors currently answering.
    pub fn sensors(&self) -> Sensors {
        self.present
    }

    /// The error counters.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// The fusion filter (read-only).
    pub fn fusion(&self) -> &Fusion {
        &self.fusion
    }

    /// True once a `Reboot` was acknowledged: the board drains [`tx`](Self::tx) and resets.
    pub fn reboot_requested(&self) -> bool {
        self.reboot_requested
    }

    /// The board noticed a tick that began after the next one was due.
    pub fn record_overrun(&mut self) {
        bump(&mut self.counters.overruns);
    }

    /// One sample period.
    pub fn tick<H: Hardware>(&mut self, hw: &mut H) {
        let t_micros = self.board_time(hw);
        self.retry_missing(hw);
        self.identify_step(hw);
        self.motion_ticks_left = self.motion_ticks_left.saturating_sub(1);
        if !self.streaming && self.calibration.is_none() {
            return;
        }
        let accel = self.read(hw, Sensor::Accel, H::read_accel);
        let gyro = self.read(hw, Sensor::Gyro, H::read_gyro);
        let mag = self.read(hw, Sensor::Mag, H::read_mag).flatten();

        if let Some(raw) = gyro {
            self.calibration_step(raw, hw);
        }

        // The calibration is applied in the conversion; the raw stream keeps the counts.
        if let Some(g) = gyro {
            let gyro_rad_s = self.conv.gyro_rad_s(g);
            let result = match accel {
                Some(a) => self.fusion.update_imu(gyro_rad_s, self.conv.accel_m_s2(a)),
                None => self.fusion.update_gyro(gyro_rad_s),
            };
            if result.is_err() {
                bump(&mut self.counters.rejected_samples);
            }
            if let Some(m) = mag.filter(|m| !mag_is_overflow(m))
                && self
                    .fusion
                    .update_mag(self.conv.mag_micro_tesla(m))
                    .is_err()
            {
                bump(&mut self.counters.rejected_samples);
            }
        }

        if self.streaming {
            self.emit_samples(t_micros, accel, gyro, mag);
        }
    }

    /// One byte from the link.
    pub fn receive(&mut self, byte: u8, hw: &mut impl Hardware) {
        let Some(frame) = self.frames.push(byte) else {
            return;
        };
        let payload = match frame {
            Ok(f) => {
                let mut copy = [0u8; ubk_proto::MAX_PAYLOAD_LEN];
                let n = f.payload.len().min(copy.len());
                copy[..n].copy_from_slice(&f.payload[..n]);
                (copy, n)
            }
            Err(_) => {
                bump(&mut self.counters.rx_errors);
                return;
            }
        };
        let (bytes, len) = payload;
        let payload = &bytes[..len];
        match Message::decode_payload(payload) {
            Ok(Message::Command(c)) => self.handle(c, hw),
            Ok(_) => bump(&mut self.counters.rx_errors),
            Err(e) => {
                bump(&mut self.counters.rx_errors);
                // A frame that arrived intact with a command type: answer it, so the host
                // knows it was heard.
                if let [ty, id, ..] = *payload
                    && msg_type::is_command(ty)
                {
                    let reason = match e {
                        ubk_proto::MessageError::UnknownType(_) => NackReason::UnknownCommand,
                        _ => NackReason::Malformed,
                    };
                    self.nack(id, ty, reason);
                }
            }
        }
    }

    fn handle(&mut self, c: Command, hw: &mut impl Hardware) {
        let ty = c.action.msg_type();
        match c.action {
            Action::StartStreaming { rate_hz, streams } => {
                if rate_hz == 0 || rate_hz > self.cfg.max_rate_hz {
                    return self.nack(c.id, ty, NackReason::InvalidArgument);
                }
                if !self.streaming || rate_hz != self.rate_hz {
                    match Fusion::new(self.cfg.fusion, sample_period_secs(rate_hz)) {
                        Ok(f) => self.fusion = f,
                        Err(_) => return self.nack(c.id, ty, NackReason::InvalidArgument),
                    }
                    self.seq = 0;
                    self.ticks_since_status = 0;
                }
                self.set_rate(rate_hz, hw);
                self.streams = streams;
                self.streaming = true;
                hw.set_led(true);
                self.ack(c.id, ty, hw);
            }
            Action::StopStreaming => {
                self.streaming = false;
                self.streams = Streams::EMPTY;
                let idle = self.cfg.idle_rate_hz.clamp(1, self.cfg.max_rate_hz.max(1));
                if self.calibration.is_none() {
                    self.set_rate(idle, hw);
                }
                hw.set_led(false);
                self.ack(c.id, ty, hw);
            }
            Action::Identify { duration_ms } => {
                if duration_ms > MAX_COMMAND_DURATION_MS {
                    return self.nack(c.id, ty, NackReason::InvalidArgument);
                }
                self.identify_ticks_left = self.ms_to_ticks(duration_ms);
                self.ack(c.id, ty, hw);
            }
            Action::SetName(name) => {
                self.cfg.name = name;
                self.ack(c.id, ty, hw);
            }
            Action::CalibrateGyroBias { duration_ms } => {
                if duration_ms == 0 || duration_ms > MAX_COMMAND_DURATION_MS {
                    return self.nack(c.id, ty, NackReason::InvalidArgument);
                }
                if self.calibration.is_some() || self.calibration_motion_in_progress() {
                    return self.nack(c.id, ty, NackReason::Busy);
                }
                if !self.present.contains(Sensors::GYRO) {
                    return self.nack(c.id, ty, NackReason::SensorMissing);
                }
                self.calibration = Some(Calibration {
                    command_id: c.id,
                    ticks_left: self.ms_to_ticks(duration_ms).max(1),
                    samples: 0,
                    sum: [0; 3],
                    min: [u16::MAX; 3],
                    max: [0; 3],
                });
                // Acknowledged (or rejected) when it ends.
            }
            Action::SetTime { t_micros } => {
                self.time_offset_micros = t_micros.wrapping_sub(hw.now_micros());
                self.ack(c.id, ty, hw);
            }
            Action::GetInfo => {
                self.send_hello();
                self.ack(c.id, ty, hw);
            }
            Action::Reboot => {
                self.streaming = false;
                self.ack(c.id, ty, hw);
                self.reboot_requested = true;
            }
            Action::ReadCalibration
            | Action::WriteCalibration(_)
            | Action::ClearCalibration
            | Action::StartCalibrationMotion { .. } => self.handle_calibration(c, hw),
        }
    }

    fn set_rate(&mut self, rate_hz: u16, hw: &mut impl Hardware) {
        if rate_hz != self.rate_hz {
            // The identify and calibration-motion countdowns are durations: keep their time
            // left at the new tick rate (a host starts the raw stream during a motion).
            let rescale =
                |ticks: u32| (ticks * u32::from(rate_hz)).div_ceil(u32::from(self.rate_hz.max(1)));
            self.identify_ticks_left = rescale(self.identify_ticks_left);
            self.motion_ticks_left = rescale(self.motion_ticks_left);
            self.rate_hz = rate_hz;
            hw.set_sample_rate(rate_hz);
        }
    }

    fn ms_to_ticks(&self, ms: u16) -> u32 {
        (u32::from(ms) * u32::from(self.rate_hz)).div_ceil(1000)
    }

    fn board_time(&self, hw: &mut impl Hardware) -> u32 {
        hw.now_micros().wrapping_add(self.time_offset_micros)
    }

    /// Reads `sensor` if present. A failure marks it missing and schedules a retry.
    fn read<H: Hardware, T>(
        &mut self,
        hw: &mut H,
        sensor: Sensor,
        read: fn(&mut H) -> Result<T, crate::SensorFault>,
    ) -> Option<T> {
        if !self.present.contains(sensor.bit()) {
            return None;
        }
        match read(hw) {
            Ok(v) => Some(v),
            Err(_) => {
                bump(&mut self.counters.bus_errors);
                self.present = Sensors(self.present.0 & !sensor.bit().0);
                self.retry_in_ticks[sensor.index()] = self.rate_hz;
                None
            }
        }
    }

    fn retry_missing(&mut self, hw: &mut impl Hardware) {
        for sensor in Sensor::ALL {
            if self.present.contains(sensor.bit()) {
                continue;
            }
            let left = &mut self.retry_in_ticks[sensor.index()];
            *left = left.saturating_sub(1);
            if *left == 0 {
                if hw.recover(sensor) {
                    self.present = self.present | sensor.bit();
                } else {
                    *left = self.rate_hz;
                }
            }
        }
    }

    fn identify_step(&mut self, hw: &mut impl Hardware) {
        if self.identify_ticks_left == 0 {
            return;
        }
        self.identify_ticks_left -= 1;
        if self.identify_ticks_left == 0 {
            hw.set_led(self.streaming);
        } else {
            // 4 Hz blink.
            let half_period = u32::from(self.rate_hz / 8).max(1);
            hw.set_led((self.identify_ticks_left / half_period).is_multiple_of(2));
        }
    }

    fn calibration_step(&mut self, raw: [u16; 3], hw: &mut impl Hardware) {
        let Some(cal) = self.calibration.as_mut() else {
            return;
        };
        for (axis, &r) in raw.iter().enumerate() {
            cal.sum[axis] = cal.sum[axis].saturating_add(u32::from(r));
            cal.min[axis] = cal.min[axis].min(r);
            cal.max[axis] = cal.max[axis].max(r);
        }
        cal.samples += 1;
        cal.ticks_left = cal.ticks_left.saturating_sub(1);
        if cal.ticks_left > 0 {
            return;
        }
        let cal = *cal;
        self.calibration = None;
        let ty = msg_type::CALIBRATE_GYRO_BIAS;
        let still =
            (0..3).all(|a| cal.max[a].saturating_sub(cal.min[a]) <= CALIBRATION_MAX_SPREAD_COUNTS);
        if !still || cal.samples == 0 {
            self.nack(cal.command_id, ty, NackReason::NotAtRest);
        } else {
            self.finish_gyro_bias(cal.command_id, cal.sum, cal.samples, hw);
        }
        if !self.streaming {
            let idle = self.cfg.idle_rate_hz.clamp(1, self.cfg.max_rate_hz.max(1));
            self.set_rate(idle, hw);
        }
    }

    fn emit_samples(
        &mut self,
        t_micros: u32,
        accel: Option<[i16; 3]>,
        gyro: Option<[u16; 3]>,
        mag: Option<[i16; 3]>,
    ) {
        let seq = self.seq;
        self.seq = self.seq.wrapping_add(1);
        if self.streams.contains(Streams::ORIENTATION) {
            let q = self.fusion.world_from_sensor();
            let flags = self.fusion.flags();
            let sample_flags = SampleFlags::EMPTY
                .with(SampleFlags::REST, flags.rest)
                .with(SampleFlags::MAG_DISTURBED, flags.mag_disturbed)
                .with(SampleFlags::BIAS_CONVERGED, flags.bias_converged);
            // The filter always holds a unit quaternion; if packing ever failed, the
            // sample would be dropped rather than sent wrong.
            if let Ok(packed) = Quaternion::from_wxyz([q.w, q.x, q.y, q.z]).pack() {
                self.queue_sample(&Message::Sample(Sample {
                    seq,
                    t_micros,
                    world_from_sensor: packed,
                    flags: sample_flags,
                }));
            }
        }
        if self.streams.contains(Streams::RAW) {
            self.queue_sample(&Message::RawSample(RawSample {
                seq,
                t_micros,
                accel: accel.unwrap_or([0; 3]),
                gyro: gyro.unwrap_or([self.conv.scales().gyro_zero_counts; 3]),
                mag: mag.unwrap_or(MAG_NONE),
            }));
        }
        self.ticks_since_status = self.ticks_since_status.saturating_add(1);
        if self.streams.contains(Streams::STATUS) && self.ticks_since_status >= self.rate_hz {
            self.ticks_since_status = 0;
            let status = self.status(t_micros);
            self.queue_sample(&Message::Status(status));
        }
    }

    /// The current status message.
    pub fn status(&self, t_micros: u32) -> Status {
        Status {
            t_micros,
            battery_mv: 0,
            temperature_centi_c: 0,
            bus_errors: self.counters.bus_errors,
            overruns: self.counters.overruns,
            dropped_samples: self.counters.dropped_samples,
            rx_errors: self.counters.rx_errors,
        }
    }

    /// The hello this board sends: at start-up and on `GetInfo`.
    pub fn hello(&self) -> Hello {
        Hello {
            protocol_version: PROTOCOL_VERSION,
            firmware: crate::FIRMWARE_VERSION,
            board_id: self.cfg.board_id,
            sensors: self
                .present
                .with_calibrated(self.conv.calibration().parts)
                .with(self.calibration_flags, true),
            rate_hz: if self.streaming { self.rate_hz } else { 0 },
            max_rate_hz: self.cfg.max_rate_hz,
            streams: self.streams,
            scales: self.cfg.scales,
            name: self.cfg.name,
        }
    }

    fn send_hello(&mut self) {
        let hello = Message::Hello(self.hello());
        self.queue(&hello);
    }

    fn ack(&mut self, command_id: u8, command_type: u8, hw: &mut impl Hardware) {
        let t_micros = self.board_time(hw);
        self.queue(&Message::Ack(Ack {
            command_id,
            command_type,
            t_micros,
        }));
    }

    fn nack(&mut self, command_id: u8, command_type: u8, reason: NackReason) {
        self.queue(&Message::Nack(Nack {
            command_id,
            command_type,
            reason,
        }));
    }

    fn queue_sample(&mut self, m: &Message) {
        if !self.queue(m) {
            bump(&mut self.counters.dropped_samples);
        }
    }

    fn queue(&mut self, m: &Message) -> bool {
        let mut buf = [0u8; MAX_FRAME_LEN];
        match encode_frame(m, &mut buf) {
            Ok(n) => self.tx.push(&buf[..n]),
            Err(_) => false,
        }
    }
}

mod calibration;
#[cfg(test)]
mod tests;
