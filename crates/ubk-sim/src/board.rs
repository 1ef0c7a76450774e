//! A virtual IMU board: the firmware's own application ([`ubk_node::Node`]) on simulated
//! sensors and a simulated board clock, behind a faulty link.
//!
//! The node does what it does on a real board (commands, gyro-bias capture, the counts' SI
//! conversion, fusion, framing); this module only gives it a board (its `hardware` module)
//! and carries its bytes. [`VirtualBoard::tick`] runs one 200 Hz sensor period from the
//! subject's true kinematics, ticking the node at the rate it set its sample timer to;
//! [`VirtualBoard::receive`] feeds it bytes from the host. Outgoing frames wait in an outbox
//! stamped with their arrival time at the host (after the link's delay), which the caller
//! drains as time passes ([`VirtualBoard::take_due`]).

mod hardware;

use crate::clock::BoardClock;
use crate::link::{Delivery, LinkFaultConfig, LinkFaults};
use crate::motion::Tumble;
use crate::rng::SimRng;
use crate::sensors::{Adxl345, ErrorLevel, Hmc5843, Lpy5150al, earth_field_in_world};
use crate::subject::{ImuTruth, tumble_truth_at};
use hardware::SimHardware;
use std::collections::VecDeque;
use ubk_core::fusion::FusionConfig;
use ubk_core::model::Segment;
use ubk_core::types::{Quat, Vec3};
use ubk_node::{Node, NodeConfig};
use ubk_proto::calibration::SensorCalibration;
use ubk_proto::{
    Action, BoardId, Command, Decoder, Hello, MAX_FRAME_LEN, Message, Name, RawScales, Sensors,
    Streams, encode_frame, msg_type,
};

/// The board's sensor period, seconds (the ADXL345's and the ADC's 200 Hz).
pub const SENSOR_PERIOD_SECS: f64 = 1.0 / SENSOR_RATE_HZ as f64;
/// The sensor rate, Hz: also the highest sample rate the board accepts.
pub const SENSOR_RATE_HZ: u16 = 200;
/// Sensor periods per magnetometer sample (HMC5843 at 50 Hz).
pub const MAG_DECIMATION: u64 = 4;
/// The node's tick rate while not streaming, Hz (the blue pill's).
pub const IDLE_RATE_HZ: u16 = 50;

/// A transient magnetic disturbance (a steel object, a loudspeaker) near one board.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MagDisturbance {
    /// Start, seconds of simulation time.
    pub start_secs: f64,
    /// Duration, seconds.
    pub duration_secs: f64,
    /// The added field, world frame, gauss.
    pub field_in_world_gauss: Vec3,
}

/// Everything that makes one board unlike another.
#[derive(Debug, Clone, PartialEq)]
pub struct BoardConfig {
    /// Board number (0–5), used in the id and the default name.
    pub index: u8,
    /// The segment it is strapped to (its name becomes the board's name).
    pub segment: Segment,
    /// Sensor error level.
    pub errors: ErrorLevel,
    /// The board clock.
    pub clock: BoardClock,
    /// The link's faults.
    pub link: LinkFaultConfig,
    /// Magnetic disturbances met during the run.
    pub disturbances: Vec<MagDisturbance>,
    /// Seed of this board's noise.
    pub seed: u64,
    /// Start streaming at power-on without waiting for a command (bench and tests; the real
    /// firmware waits for `StartStreaming`).
    pub autostart: bool,
    /// The fusion filter's parameters (the firmware's are [`FusionConfig::DEFAULT`]).
    pub fusion: FusionConfig,
    /// Overrides [`BoardConfig::errors`] per sensor (accelerometer, gyroscope,
    /// magnetometer), to isolate one sensor's errors in a diagnosis.
    pub per_sensor_errors: Option<[ErrorLevel; 3]>,
}

/// An outgoing frame and when the host receives it.
#[derive(Debug, Clone, PartialEq)]
pub struct Outgoing {
    /// Arrival time at the host, seconds of simulation time.
    pub at_secs: f64,
    /// The frame's bytes (possibly corrupted by the link).
    pub bytes: Vec<u8>,
}

/// The ground truth that goes with one emitted sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleTruth {
    /// Simulation time of the reading.
    pub t_secs: f64,
    /// The board timestamp it was sent with (the board clock's reading if the tick streamed
    /// neither orientations nor raw samples).
    pub t_micros: u32,
    /// True `world_from_sensor`.
    pub world_from_sensor: Quat,
    /// The fused estimate that was sent.
    pub estimate: Quat,
    /// The same filter's estimate without the magnetometer (its heading is arbitrary).
    pub estimate_6d: Quat,
}

/// One virtual board.
#[derive(Debug, Clone)]
pub struct VirtualBoard {
    config: BoardConfig,
    node: Node,
    hw: SimHardware,
    link: LinkFaults,
    /// Sample-timer phase, in node ticks × sensor rate: the node ticks whenever it reaches
    /// [`SENSOR_RATE_HZ`], so at exactly the rate it set, in step with the sensor periods.
    timer_phase: u32,
    /// Watches the node's frames for what the caller is told (sample times, bias captures).
    watch: Decoder,
    /// Bytes of the node's frame not yet complete.
    frame: Vec<u8>,
    /// Scratch for the bytes drained from the node.
    drained: Vec<u8>,
    /// A `CalibrateGyroBias` was accepted since power-on.
    bias_measured: bool,
    outbox: VecDeque<Outgoing>,
    /// The tumble the virtual person gives this board while its node says a calibration
    /// motion is in progress: its start (simulation time) and where the hand holds it.
    tumble: Option<(Tumble, f64, Vec3)>,
}

/// The raw scales of the simulated parts, as the protocol's integers (the real board rounds
/// its own the same way, [`ubk_node::convert::board_scales`]): the ideal gyro's zero-rate
/// reading, which the node subtracts before its bias capture has measured the unit's own.
fn sensor_scales() -> RawScales {
    let ideal_gyro_zero =
        Lpy5150al::new(ErrorLevel::Ideal, SimRng::new(0)).sample_counts(Vec3::zeros());
    RawScales {
        accel_ug_per_lsb: (Adxl345::LSB_M_S2 / crate::sensors::STANDARD_GRAVITY_M_S2 * 1e6).round()
            as u16,
        gyro_urad_s_per_lsb: (Lpy5150al::lsb_rad_s() * 1e6).round() as u32,
        gyro_zero_counts: ideal_gyro_zero[0],
        mag_counts_per_gauss: Hmc5843::COUNTS_PER_GAUSS as u16,
    }
}

fn board_id(config: &BoardConfig) -> BoardId {
    let mut id = [0u8; 12];
    id[..4].copy_from_slice(b"UBKS");
    id[4] = config.index;
    id[5..].copy_from_slice(&config.seed.to_le_bytes()[..7]);
    BoardId(id)
}

/// Feeds `action` to `node` as a framed command from the host.
fn command(node: &mut Node, hw: &mut SimHardware, id: u8, action: Action) {
    let mut buf = [0u8; MAX_FRAME_LEN];
    if let Ok(n) = encode_frame(&Message::Command(Command { id, action }), &mut buf) {
        for &b in &buf[..n] {
            node.receive(b, hw);
        }
    }
}

impl VirtualBoard {
    /// A board powered on at simulation time 0. Returns `None` only if the fusion
    /// configuration were invalid (it is the firmware's default).
    pub fn new(config: BoardConfig) -> Option<Self> {
        let rng = SimRng::new(config.seed);
        let levels = config.per_sensor_errors.unwrap_or([config.errors; 3]);
        let mut hw = SimHardware::new(
            (
                Adxl345::new(levels[0], rng.fork(1)),
                Lpy5150al::new(levels[1], rng.fork(2)),
                Hmc5843::new(levels[2], rng.fork(3)),
            ),
            config.clock,
            config.disturbances.clone(),
            earth_field_in_world(0.5, 53.5_f64.to_radians()),
        );
        let mut node = Self::power_on(&config, &mut hw)?;
        // Nobody listens at power-on: the hello (and an autostart's ack) go nowhere; the
        // caller announces the board when a host connects.
        node.tx().drain(|_| true);
        Some(Self {
            node,
            hw,
            link: LinkFaults::new(config.link, rng.fork(4)),
            timer_phase: 0,
            watch: Decoder::new(),
            frame: Vec::with_capacity(MAX_FRAME_LEN),
            drained: Vec::new(),
            bias_measured: false,
            outbox: VecDeque::new(),
            tumble: None,
            config,
        })
    }

    /// A freshly started node on `hw`, streaming already if the board autostarts.
    fn power_on(config: &BoardConfig, hw: &mut SimHardware) -> Option<Node> {
        // Booted as the real boards are: with the calibration stored on the board.
        let mut node = Node::boot(
            NodeConfig {
                board_id: board_id(config),
                name: Name::new(config.segment.name()).unwrap_or_default(),
                max_rate_hz: SENSOR_RATE_HZ,
                idle_rate_hz: IDLE_RATE_HZ,
                sensors: Sensors::ACCEL | Sensors::GYRO | Sensors::MAG,
                scales: sensor_scales(),
                fusion: config.fusion,
            },
            hw,
        )
        .ok()?;
        hw.rate_hz = node.rate_hz();
        if config.autostart {
            let streams = Streams::ORIENTATION | Streams::STATUS;
            command(
                &mut node,
                hw,
                0,
                Action::StartStreaming {
                    rate_hz: SENSOR_RATE_HZ,
                    streams,
                },
            );
        }
        Some(node)
    }

    /// Stores `calibration` in the board's storage and powers it on again, as a board the
    /// user calibrated earlier: it boots applying it. Meant right after [`VirtualBoard::new`]
    /// (a running board's host would see it reboot); `None` if the node refuses to start.
    pub fn preload_calibration(&mut self, calibration: &SensorCalibration) -> Option<()> {
        self.hw.stored_calibration = ubk_node::calibration_store::encode_record(calibration);
        let mut node = Self::power_on(&self.config, &mut self.hw)?;
        node.tx().drain(|_| true);
        self.node = node;
        Some(())
    }

    /// The board's configuration.
    pub fn config(&self) -> &BoardConfig {
        &self.config
    }

    /// The board's unique id.
    pub fn board_id(&self) -> BoardId {
        board_id(&self.config)
    }

    /// The hello this board sends.
    pub fn hello(&self) -> Hello {
        self.node.hello()
    }

    /// Whether the board is streaming.
    pub fn is_streaming(&self) -> bool {
        self.node.is_streaming()
    }

    /// The node the board runs (read-only).
    pub fn node(&self) -> &Node {
        &self.node
    }

    /// Forces the link down for `secs` from `now_secs` (a vanished port).
    pub fn force_disconnect(&mut self, now_secs: f64, secs: f64) {
        self.link.force_disconnect(now_secs, secs);
    }

    /// Whether the link is down at `now_secs`.
    pub fn link_down(&mut self, now_secs: f64) -> bool {
        self.link.is_down(now_secs)
    }

    /// Sends a hello now (on boot, or when a host connects).
    pub fn announce(&mut self, now_secs: f64) {
        let mut buf = [0u8; MAX_FRAME_LEN];
        if let Ok(n) = encode_frame(&Message::Hello(self.node.hello()), &mut buf) {
            self.transmit(buf[..n].to_vec(), now_secs);
        }
    }

    fn transmit(&mut self, mut bytes: Vec<u8>, now_secs: f64) {
        match self.link.transmit(now_secs, &mut bytes) {
            Delivery::Arrives { at_secs } => self.outbox.push_back(Outgoing { at_secs, bytes }),
            // Lost on the link: the host never hears of it.
            Delivery::Lost | Delivery::Down => {}
        }
    }

    /// Bytes from the host (commands), each given to the node, which answers them.
    pub fn receive(&mut self, bytes: &[u8], now_secs: f64) {
        self.hw.now_secs = now_secs;
        for &b in bytes {
            self.node.receive(b, &mut self.hw);
        }
        self.flush(now_secs);
    }

    /// Sends what the node queued, frame by frame, through the link; returns the board time
    /// of the last orientation or raw sample among it. Reboots the node if it asked to.
    fn flush(&mut self, now_secs: f64) -> Option<u32> {
        let mut drained = std::mem::take(&mut self.drained);
        drained.clear();
        self.node.tx().drain(|b| {
            drained.push(b);
            true
        });
        let mut sample_micros = None;
        for &b in &drained {
            self.frame.push(b);
            match self.watch.push(b) {
                Some(Ok(Message::Sample(s))) => sample_micros = Some(s.t_micros),
                Some(Ok(Message::RawSample(r))) => sample_micros = Some(r.t_micros),
                Some(Ok(Message::Ack(a))) if a.command_type == msg_type::CALIBRATE_GYRO_BIAS => {
                    self.bias_measured = true;
                }
                _ => {}
            }
            if b == 0 {
                let frame = std::mem::replace(&mut self.frame, Vec::with_capacity(MAX_FRAME_LEN));
                self.transmit(frame, now_secs);
            }
        }
        self.drained = drained;
        if self.node.reboot_requested() {
            self.reboot(now_secs);
        }
        sample_micros
    }

    /// What a reset does: the node starts again (its hello goes out: a host is connected),
    /// its gyro offset and clock setting gone, and the board's timer restarts from zero.
    fn reboot(&mut self, now_secs: f64) {
        self.hw.clock = BoardClock {
            offset_secs: -now_secs,
            ..self.hw.clock
        };
        if let Some(node) = Self::power_on(&self.config, &mut self.hw) {
            self.node = node;
            self.bias_measured = false;
            self.timer_phase = 0;
            self.flush(now_secs);
        }
    }

    /// This unit's magnetometer hard and soft iron (before any user calibration).
    pub fn mag_iron_errors(&self) -> crate::sensors::IronErrors {
        self.hw.mag.iron
    }

    /// This unit's constant sensor errors: accelerometer (m/s²), gyroscope (rad/s) and
    /// magnetometer (gauss), as drawn at power-on (for diagnostics against the truth).
    pub fn sensor_errors(&self) -> [crate::sensors::TriaxialErrors; 3] {
        [
            self.hw.accel.errors,
            self.hw.gyro.errors,
            self.hw.mag.errors,
        ]
    }

    /// The gyro bias the last accepted `CalibrateGyroBias` measured, rad/s: the rate the
    /// sensor model gives for the count the node now takes as zero (the announced zero plus
    /// its offset). Zero until a capture is accepted.
    pub fn gyro_offset_rad_s(&self) -> Vec3 {
        if !self.bias_measured {
            return Vec3::zeros();
        }
        let nominal = self.node.hello().scales.gyro_zero_counts;
        let Some(zero) = self.node.calibration().values(nominal).gyro_zero_counts else {
            return Vec3::zeros();
        };
        // The rate at the (fractional) count the node now takes as zero.
        let lsb = Lpy5150al::lsb_rad_s();
        let at_nominal = Lpy5150al::counts_to_rad_s([nominal; 3]);
        Vec3::from_fn(|i, _| at_nominal[i] + (f64::from(zero[i]) - f64::from(nominal)) * lsb)
    }

    /// One sensor period at simulation time `now_secs` with the segment's true kinematics.
    /// Returns the truth of the sample if one was streamed.
    pub fn tick(&mut self, truth: &ImuTruth, now_secs: f64) -> Option<SampleTruth> {
        let truth = &self.follow_calibration_motion(truth, now_secs);
        self.hw.truth = *truth;
        self.hw.now_secs = now_secs;
        let mut streamed = false;
        self.timer_phase += u32::from(self.hw.rate_hz);
        while self.timer_phase >= u32::from(SENSOR_RATE_HZ) {
            self.timer_phase -= u32::from(SENSOR_RATE_HZ);
            streamed |= self.node.is_streaming();
            self.node.tick(&mut self.hw);
        }
        self.hw.sensor_periods += 1;
        let sample_micros = self.flush(now_secs);
        if !streamed {
            return None;
        }
        let t_micros = match sample_micros {
            Some(t) => t,
            None => ubk_node::Hardware::now_micros(&mut self.hw),
        };
        let fusion = self.node.fusion();
        Some(SampleTruth {
            t_secs: now_secs,
            t_micros,
            world_from_sensor: truth.world_from_sensor,
            estimate: fusion.world_from_sensor().into(),
            estimate_6d: fusion.world_from_sensor_6d().into(),
        })
    }

    /// The truth the board feels: its segment's, or, while its node asks for a calibration
    /// motion, the tumble a person gives it in their hand (taken off the segment where it
    /// sat, put back when the motion ends).
    fn follow_calibration_motion(&mut self, segment: &ImuTruth, now_secs: f64) -> ImuTruth {
        if !self.node.calibration_motion_in_progress() {
            self.tumble = None;
            return *segment;
        }
        let (tumble, start_secs, held_at) = self.tumble.get_or_insert_with(|| {
            let rate_hz = f64::from(self.hw.rate_hz.max(1));
            let secs = f64::from(self.node.calibration_motion_ticks_left()) / rate_hz;
            let seed = self.config.seed ^ now_secs.to_bits();
            (
                Tumble::with_duration(seed, secs),
                now_secs,
                segment.position_in_world_m,
            )
        });
        tumble_truth_at(tumble, now_secs - *start_secs, *held_at)
    }

    /// Removes and returns the frames that have reached the host by `now_secs`.
    pub fn take_due(&mut self, now_secs: f64, out: &mut Vec<Outgoing>) {
        while self.outbox.front().is_some_and(|o| o.at_secs <= now_secs) {
            if let Some(o) = self.outbox.pop_front() {
                out.push(o);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::{Motion, MotionScript};
    use crate::subject::{Subject, nominal_placements};
    use ubk_core::model::BodyModel;
    use ubk_proto::{Ack, Nack, NackReason, RawSample, Sample};

    fn config(autostart: bool) -> BoardConfig {
        BoardConfig {
            index: 1,
            segment: Segment::Torso,
            errors: ErrorLevel::Realistic,
            clock: BoardClock::IDEAL,
            link: LinkFaultConfig::PERFECT,
            disturbances: vec![],
            seed: 42,
            autostart,
            fusion: FusionConfig::DEFAULT,
            per_sensor_errors: None,
        }
    }

    fn send(board: &mut VirtualBoard, id: u8, action: Action, now_secs: f64) {
        let mut buf = [0u8; MAX_FRAME_LEN];
        let n = encode_frame(&Message::Command(Command { id, action }), &mut buf).unwrap();
        board.receive(&buf[..n], now_secs);
    }

    fn replies(board: &mut VirtualBoard, now_secs: f64) -> Vec<Message> {
        let mut out = Vec::new();
        board.take_due(now_secs, &mut out);
        let mut decoder = Decoder::new();
        let mut msgs = Vec::new();
        for o in &out {
            let mut bytes = &o.bytes[..];
            while let Some(m) = decoder.feed(&mut bytes) {
                msgs.push(m.unwrap());
            }
        }
        msgs
    }

    fn at_rest() -> ImuTruth {
        ImuTruth {
            world_from_sensor: Quat::identity(),
            omega_in_sensor_rad_s: Vec3::zeros(),
            specific_force_in_sensor_m_s2: Vec3::new(0.0, 0.0, 9.81),
            position_in_world_m: Vec3::zeros(),
        }
    }

    #[test]
    fn fused_estimate_tracks_the_truth() {
        let model = BodyModel::from_height(1.75).unwrap();
        let subject = Subject::new(
            model,
            nominal_placements(&model),
            Motion::new(MotionScript::ArmsOverHead),
        );
        let mut board = VirtualBoard::new(BoardConfig {
            segment: Segment::UpperArmR,
            ..config(true)
        })
        .unwrap();
        let mut worst: f64 = 0.0;
        for i in 0..3000 {
            let t = i as f64 * SENSOR_PERIOD_SECS;
            let truth = subject.truth_at(t);
            if let Some(s) = board.tick(&truth.imu[Segment::UpperArmR], t)
                && t > 5.0
            {
                worst = worst.max(s.estimate.angle_to(&s.world_from_sensor).to_degrees());
            }
        }
        assert!(worst < 5.0, "worst {worst}°");
    }

    #[test]
    fn answers_commands_and_streams_only_when_asked() {
        let mut board = VirtualBoard::new(config(false)).unwrap();
        assert!(board.tick(&at_rest(), 0.0).is_none());
        // Power-on says nothing: the hello goes out when a host connects.
        assert!(replies(&mut board, 1.0).is_empty());
        board.announce(0.0);
        let hello = replies(&mut board, 1.0);
        assert!(
            matches!(hello[..], [Message::Hello(h)] if h.rate_hz == 0 && h.name.as_str() == "torso"),
            "{hello:?}"
        );
        send(
            &mut board,
            7,
            Action::StartStreaming {
                rate_hz: 200,
                streams: Streams::ORIENTATION,
            },
            0.0,
        );
        assert!(board.tick(&at_rest(), 0.005).is_some());
        let msgs = replies(&mut board, 1.0);
        assert!(matches!(msgs[0], Message::Ack(Ack { command_id: 7, .. })));
        assert!(matches!(msgs[1], Message::Sample(_)));
    }

    #[test]
    fn an_autostarting_board_streams_from_power_on_and_says_so() {
        let mut board = VirtualBoard::new(config(true)).unwrap();
        assert!(board.is_streaming());
        assert!(board.tick(&at_rest(), 0.0).is_some());
        board.announce(0.0);
        let hello = replies(&mut board, 1.0).into_iter().find_map(|m| match m {
            Message::Hello(h) => Some(h),
            _ => None,
        });
        assert_eq!(
            hello.map(|h| (h.rate_hz, h.streams)),
            Some((200, Streams::ORIENTATION | Streams::STATUS))
        );
    }

    /// The node ticks at the rate the host asked for, not the sensor's: one sample every
    /// `200 / rate` sensor periods, a magnetometer reading every 20 ms, and the fusion's
    /// period is the stream's.
    #[test]
    fn the_node_runs_at_the_rate_the_host_asks() {
        for (rate_hz, samples, mag_every) in
            [(200u16, 400usize, 4usize), (100, 200, 2), (40, 80, 1)]
        {
            let mut board = VirtualBoard::new(config(false)).unwrap();
            send(
                &mut board,
                1,
                Action::StartStreaming {
                    rate_hz,
                    streams: Streams::RAW,
                },
                0.0,
            );
            let mut streamed = 0;
            for i in 0..400 {
                let t = i as f64 * SENSOR_PERIOD_SECS;
                streamed += usize::from(board.tick(&at_rest(), t).is_some());
            }
            let raws: Vec<RawSample> = replies(&mut board, 10.0)
                .into_iter()
                .filter_map(|m| match m {
                    Message::RawSample(r) => Some(r),
                    _ => None,
                })
                .collect();
            assert_eq!((streamed, raws.len()), (samples, samples), "{rate_hz} Hz");
            // The board clock truncates to whole microseconds.
            let period_us = 1_000_000 / u32::from(rate_hz);
            assert!(
                raws.windows(2)
                    .all(|w| (w[1].t_micros - w[0].t_micros).abs_diff(period_us) <= 1),
                "{rate_hz} Hz"
            );
            for (k, r) in raws.iter().enumerate() {
                assert_eq!(
                    r.mag_counts().is_some(),
                    k % mag_every == 0,
                    "{rate_hz} Hz #{k}"
                );
            }
            assert_eq!(
                board.node().fusion().sample_period_secs(),
                ubk_proto::si::sample_period_secs(rate_hz)
            );
        }
    }

    fn calibrate_bias(board: &mut VirtualBoard, id: u8, omega: Vec3) -> Vec<Message> {
        send(
            board,
            id,
            Action::CalibrateGyroBias { duration_ms: 1000 },
            0.0,
        );
        let mut q = Quat::identity();
        for i in 0..300 {
            let t = i as f64 * SENSOR_PERIOD_SECS;
            let truth = ImuTruth {
                world_from_sensor: q,
                omega_in_sensor_rad_s: omega,
                specific_force_in_sensor_m_s2: q.inverse() * Vec3::new(0.0, 0.0, 9.81),
                position_in_world_m: Vec3::zeros(),
            };
            board.tick(&truth, t);
            q *= ubk_core::so3::exp_quat(&(omega * SENSOR_PERIOD_SECS));
        }
        replies(board, 10.0)
    }

    #[test]
    fn gyro_bias_calibration_measures_the_bias_at_rest_and_refuses_motion() {
        let mut board = VirtualBoard::new(config(false)).unwrap();
        assert_eq!(board.gyro_offset_rad_s(), Vec3::zeros());
        let msgs = calibrate_bias(&mut board, 3, Vec3::zeros());
        assert!(
            msgs.iter()
                .any(|m| matches!(m, Message::Ack(Ack { command_id: 3, .. }))),
            "{msgs:?}"
        );
        // The measured offset is the sensor's residual zero-rate error (a fraction of a
        // degree per second for the realistic error level), and it is what the board's gyro
        // reads at rest: the mean corrected reading is within half an ADC count of zero.
        let offset = board.gyro_offset_rad_s();
        assert!(
            offset.norm() > 0.0 && offset.norm() < 2f64.to_radians(),
            "{offset:?}"
        );
        let mut sum = Vec3::zeros();
        for _ in 0..400 {
            let raw = Lpy5150al::counts_to_rad_s(board.hw.gyro.sample_counts(Vec3::zeros()));
            sum += raw - offset;
        }
        let mean = sum / 400.0;
        assert!(mean.amax() < 0.5 * Lpy5150al::lsb_rad_s(), "{mean:?}");

        // Shaking during the window is refused and leaves the offset alone.
        let mut board2 = VirtualBoard::new(config(false)).unwrap();
        send(
            &mut board2,
            5,
            Action::CalibrateGyroBias { duration_ms: 500 },
            0.0,
        );
        for i in 0..200 {
            let t = i as f64 * SENSOR_PERIOD_SECS;
            let truth = ImuTruth {
                omega_in_sensor_rad_s: Vec3::new((10.0 * t).sin(), 0.0, 0.0),
                ..at_rest()
            };
            board2.tick(&truth, t);
        }
        let msgs = replies(&mut board2, 10.0);
        assert!(
            msgs.iter().any(|m| matches!(
                m,
                Message::Nack(Nack {
                    command_id: 5,
                    reason: NackReason::NotAtRest,
                    ..
                })
            )),
            "{msgs:?}"
        );
        assert_eq!(board2.gyro_offset_rad_s(), Vec3::zeros());
    }

    /// The raw stream is what the node fused, in the scales it announced: converted with
    /// `ubk_proto::si` and fused on the host, it gives the board's orientations to the bit.
    #[test]
    fn the_raw_stream_fused_again_gives_the_board_orientations() {
        let model = BodyModel::from_height(1.75).unwrap();
        let subject = Subject::new(
            model,
            nominal_placements(&model),
            Motion::new(MotionScript::ForearmRaise),
        );
        let mut board = VirtualBoard::new(BoardConfig {
            segment: Segment::ForearmR,
            ..config(false)
        })
        .unwrap();
        board.announce(0.0);
        send(
            &mut board,
            1,
            Action::StartStreaming {
                rate_hz: 200,
                streams: Streams::ORIENTATION | Streams::RAW,
            },
            0.0,
        );
        for i in 0..2000 {
            let t = i as f64 * SENSOR_PERIOD_SECS;
            board.tick(&subject.truth_at(t).imu[Segment::ForearmR], t);
        }
        let msgs = replies(&mut board, 100.0);
        let Some(Message::Hello(hello)) = msgs.first() else {
            panic!("no hello first: {msgs:?}");
        };
        let si = ubk_proto::SiScales::new(&hello.scales);
        let mut fusion = ubk_core::fusion::Fusion::new(
            FusionConfig::DEFAULT,
            ubk_proto::si::sample_period_secs(200),
        )
        .unwrap();
        let mut board_samples: Vec<Sample> = Vec::new();
        let mut compared = 0;
        for m in &msgs {
            match m {
                Message::Sample(s) => board_samples.push(*s),
                Message::RawSample(r) => {
                    let gyro = si.gyro_rad_s(r.gyro);
                    let _ = fusion.update_imu(gyro, si.accel_m_s2(r.accel));
                    if let Some(mag) = r.mag_counts() {
                        let _ = fusion.update_mag(si.mag_micro_tesla(mag));
                    }
                    let q = fusion.world_from_sensor();
                    let packed = ubk_proto::Quaternion::from_wxyz([q.w, q.x, q.y, q.z])
                        .pack()
                        .unwrap();
                    let s = board_samples.last().unwrap();
                    assert_eq!((s.seq, s.world_from_sensor), (r.seq, packed));
                    compared += 1;
                }
                _ => {}
            }
        }
        assert_eq!(compared, 2000);
    }
}
