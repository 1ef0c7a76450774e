//! The live session: what the tracker (and `ubk record`) drive.
//!
//! [`LiveSession::start`] spawns the threads of a source — virtual boards on ptys (the
//! `simulator` feature), real serial ports, or a recording being replayed — and of the solve
//! pipeline, and returns at once. The caller then polls without blocking:
//! [`LiveSession::drain_frames`] for solved [`BodyFrame`]s, [`LiveSession::boards`] for
//! per-board link status, and the calibration, recording and replay state. A waker
//! ([`LiveSession::set_waker`]) is called whenever new frames or status exist, so a UI can
//! request a repaint instead of polling in a loop.
//! Dropping the session (or [`LiveSession::stop`]) stops and joins every thread.
//!
//! A calibration ([`LiveSession::calibrate`]) does two things over the same static hold: the
//! pipeline collects the pose for the mounts and the heading, and every connected board is
//! asked to measure its own gyro bias (the protocol's `CalibrateGyroBias`, sent by the serial
//! threads; see [`crate::gyro_bias`]). Each board's answer is in [`BoardStatus::gyro_bias`];
//! a board that moved, is busy or stays silent keeps its previous offset (its fusion still
//! tracks the bias at rest) and never fails the pose calibration.
//!
//! Inside, this module holds the types and the handle; its workers depend only on it:
//! `source` opens a source (serial threads or a replay; `simulator`, with the feature of
//! that name, the virtual boards and their subject), `worker` runs the pipeline
//! thread and dispatches the controls, `commands` talks to the boards (one command-id
//! allocator, what is asked again), `recorder` writes the recording, `replay` keeps the
//! replay clock, and `status` turns the pipeline's state into [`BoardStatus`]es.

use crate::capture::{Capture, CaptureWriter, PortInfo};
use crate::pipeline::BodyFrame;
use crate::recording::SyncPolicy;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{SyncSender, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use ubk_core::calib::hinge::HingeError;
use ubk_core::model::{BodyModel, Segment, SegmentMap, Sides};

pub use crate::board_calibration::tumble_run::{Phase as BoardRunPhase, TumbleReport};
pub use crate::calibration::ElbowReport;
pub use crate::gyro_bias::GyroBiasOutcome;

mod board_run;
mod calibrate;
mod commands;
mod raw_tap;
mod recorder;
mod replay;
#[cfg(feature = "simulator")]
mod simulator;
mod source;
mod status;
mod worker;

/// One serial port and, optionally, the segment its board is strapped to.
#[derive(Debug, Clone, PartialEq)]
pub struct PortAssignment {
    /// Device path (`/dev/rfcomm0`, `/dev/ttyUSB0`, a pty…).
    pub path: PathBuf,
    /// The segment of this port's board; `None` lets the session assign one (from the
    /// board's name if it is a segment name such as `forearm_r`, else the first free segment
    /// in [`Segment::ALL`] order).
    pub segment: Option<Segment>,
}

/// Where the session's data comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum SourceConfig {
    /// Six virtual boards on pseudo-terminals, read through the same serial path as real
    /// boards (the `simulator` feature).
    #[cfg(feature = "simulator")]
    Simulator {
        /// The subject's motion (loops when it ends).
        script: ubk_sim::motion::MotionScript,
        /// Seed of the sensor errors, clocks and link faults.
        seed: u64,
    },
    /// Real boards on serial ports.
    Serial {
        /// The ports, one per board.
        ports: Vec<PortAssignment>,
        /// Baud rate (ignored by ptys and Bluetooth SPP, used by USB-serial adapters).
        baud: u32,
    },
    /// A recording played back as if live.
    Replay {
        /// The recording file.
        path: PathBuf,
        /// Playback speed (1.0 = real time).
        speed: f64,
        /// Start paused at the beginning.
        start_paused: bool,
    },
}

/// Link state of one board.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkState {
    /// The port is not open (yet, or again after a loss); the reader keeps trying.
    Connecting,
    /// Open, and samples are arriving.
    Ok,
    /// Open, but no sample for more than half a second.
    Silent,
    /// The port vanished; the reader is waiting for it to come back.
    Lost,
}

/// What the session knows about one board.
#[derive(Debug, Clone, PartialEq)]
pub struct BoardStatus {
    /// The port's path (or `replay:<n>` for a replayed board).
    pub port: String,
    /// The board's unique id, once its hello arrived.
    pub board_id: Option<ubk_proto::BoardId>,
    /// The board's name, once its hello arrived.
    pub name: Option<String>,
    /// The segment this board's orientations are used for.
    pub segment: Option<Segment>,
    /// Link state.
    pub link: LinkState,
    /// Measured sample rate over the last second, Hz.
    pub rate_hz: f64,
    /// Fraction of samples lost, since the session started: `lost_samples / (received +
    /// lost)`.
    pub packet_loss: f64,
    /// Samples received since the session started.
    pub received_samples: u64,
    /// Samples lost since the session started, counted from the board's clock (so a link
    /// drop of any length counts every sample it cost, across reconnects; a reboot counts
    /// nothing: see [`crate::sample_loss`]).
    pub lost_samples: u64,
    /// Frames whose CRC did not match, since the session started.
    pub crc_errors: u32,
    /// Frames with broken framing (invalid COBS, too short, oversize), since the session
    /// started.
    pub framing_errors: u32,
    /// Intact frames that held no valid message (unknown type, bad length or field).
    pub bad_messages: u32,
    /// Times the port was lost and opened again.
    pub reconnects: u32,
    /// Times the board's clock restarted (it rebooted).
    pub clock_restarts: u32,
    /// Why the port cannot be opened or was lost, until it opens again.
    pub error: Option<String>,
    /// Seconds since the last sample, if any arrived.
    pub last_seen_secs_ago: Option<f64>,
    /// Battery voltage from the last status message, mV.
    pub battery_mv: Option<u16>,
    /// The board reports a disturbed magnetic field (heading held).
    pub mag_disturbed: bool,
    /// Estimated host − board clock offset, seconds.
    pub clock_offset_secs: Option<f64>,
    /// Estimated clock drift, ppm.
    pub clock_drift_ppm: f64,
    /// The board's gyro-bias capture of the last calibration (see
    /// [`LiveSession::calibrate`]); `None` before any calibration, and for replayed boards.
    pub gyro_bias: Option<GyroBiasOutcome>,
    /// The board's sensor calibration run ([`LiveSession::calibrate_board_sensors`]), the
    /// last one this session: in progress, or its report or failure.
    pub sensor_calibration: Option<BoardRunStatus>,
}

/// A board's sensor-calibration run (the tumble) as the session last saw it.
#[derive(Debug, Clone, PartialEq)]
pub struct BoardRunStatus {
    /// Where the run is; [`BoardRunPhase::Done`] holds the report (coverage, residual,
    /// field-norm spread before and after), [`BoardRunPhase::Failed`] the reason.
    pub phase: BoardRunPhase,
    /// The motion's progress, 0–1.
    pub motion_progress: f64,
    /// Raw samples collected so far.
    pub samples: usize,
}

/// The static pose the subject holds for a calibration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CalibrationPose {
    /// Standing, arms hanging, palms facing the thighs (every joint variable zero).
    #[default]
    Neutral,
    /// Standing, both arms abducted 90° to horizontal, elbows straight, palms down.
    TPose,
}

impl CalibrationPose {
    /// The static pose ubk-core calibrates from.
    pub fn static_pose(self) -> ubk_core::calib::StaticPose {
        match self {
            Self::Neutral => ubk_core::calib::StaticPose::NPose,
            Self::TPose => ubk_core::calib::StaticPose::TPose,
        }
    }
}

/// The static poses a calibration holds, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CalibrationPoses {
    /// The N-pose alone: mounts and heading; each arm sensor's heading offset goes into its
    /// mount ([`crate::calibration`]).
    #[default]
    NPose,
    /// The T-pose alone.
    TPose,
    /// The N-pose, then the T-pose: also each arm sensor's heading offset
    /// ([`crate::calibration::two_pose_outcome`]).
    NThenT,
}

impl CalibrationPoses {
    /// The poses, in the order they are held.
    pub fn poses(self) -> &'static [CalibrationPose] {
        match self {
            Self::NPose => &[CalibrationPose::Neutral],
            Self::TPose => &[CalibrationPose::TPose],
            Self::NThenT => &[CalibrationPose::Neutral, CalibrationPose::TPose],
        }
    }
}

/// How long the functional step's elbow motion lasts by default, seconds.
pub const DEFAULT_FUNCTIONAL_SECS: f64 = 10.0;

/// The least time a simulated subject is given to get into a pose before its window
/// starts, seconds: it blends into the pose over the simulator's
/// `ubk_sim::motion::DIRECTION_BLEND_SECS`.
pub const SIMULATOR_SETTLE_SECS: f64 = 1.5;

/// A whole calibration: which poses, whether the functional step follows, and the times.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationPlan {
    /// The static poses.
    pub poses: CalibrationPoses,
    /// After the poses, the functional step: bend and straighten each elbow for
    /// `functional_secs` ([`crate::calibration::functional_elbows`]).
    pub functional: bool,
    /// Before each step, this long to get into the pose (or ready for the motion), seconds.
    /// With the simulator at least [`SIMULATOR_SETTLE_SECS`].
    pub countdown_secs: f64,
    /// Each pose's still window, seconds.
    pub hold_secs: f64,
    /// The elbow motion's length, seconds.
    pub functional_secs: f64,
}

impl CalibrationPlan {
    /// One pose held for `hold_secs`, without countdown or functional step.
    pub fn single(pose: CalibrationPose, hold_secs: f64) -> Self {
        Self {
            poses: match pose {
                CalibrationPose::Neutral => CalibrationPoses::NPose,
                CalibrationPose::TPose => CalibrationPoses::TPose,
            },
            functional: false,
            countdown_secs: 0.0,
            hold_secs,
            functional_secs: DEFAULT_FUNCTIONAL_SECS,
        }
    }

    /// Parses the steps as `ubk record --calibration` spells them: `n`, `t`, `nt`, each
    /// optionally followed by `+functional` (e.g. `nt+functional`). The times are the
    /// defaults (3 s countdown, 2 s hold, [`DEFAULT_FUNCTIONAL_SECS`]).
    pub fn parse_steps(text: &str) -> Option<Self> {
        let lower = text.trim().to_ascii_lowercase();
        let (poses, functional) = match lower.split_once('+') {
            Some((p, "functional" | "f")) => (p.to_string(), true),
            Some(_) => return None,
            None => (lower, false),
        };
        let poses = match poses.as_str() {
            "n" => CalibrationPoses::NPose,
            "t" => CalibrationPoses::TPose,
            "nt" => CalibrationPoses::NThenT,
            _ => return None,
        };
        Some(Self {
            poses,
            functional,
            countdown_secs: 3.0,
            hold_secs: 2.0,
            functional_secs: DEFAULT_FUNCTIONAL_SECS,
        })
    }

    /// The steps, in order.
    pub fn steps(&self) -> Vec<CalibrationStep> {
        let mut steps: Vec<CalibrationStep> = self
            .poses
            .poses()
            .iter()
            .map(|p| CalibrationStep::Pose(*p))
            .collect();
        if self.functional {
            steps.push(CalibrationStep::Functional);
        }
        steps
    }
}

/// One step of a calibration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CalibrationStep {
    /// Hold a static pose still.
    Pose(CalibrationPose),
    /// Bend and straighten both elbows.
    Functional,
}

impl CalibrationStep {
    /// What the subject is asked to do, in a sentence.
    pub fn instructions(self) -> &'static str {
        match self {
            Self::Pose(CalibrationPose::Neutral) => {
                "Stand upright, arms hanging, elbows straight, palms facing the thighs, look ahead; hold still."
            }
            Self::Pose(CalibrationPose::TPose) => {
                "Stand upright, arms straight out to the sides, palms down; hold still."
            }
            Self::Functional => {
                "Bend and straighten both elbows fully, again and again, while swinging the upper arms forward and out; keep the palms from turning."
            }
        }
    }

    /// A short name (`N-pose`, `T-pose`, `elbow motion`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Pose(CalibrationPose::Neutral) => "N-pose",
            Self::Pose(CalibrationPose::TPose) => "T-pose",
            Self::Functional => "elbow motion",
        }
    }
}

/// Result of a calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationReport {
    /// Mount correction found per sensor: the angle between the mount used before and the
    /// new `segment_from_sensor`, rad.
    pub mount_correction_rad: SegmentMap<f64>,
    /// Heading of the subject (pelvis) found in the static window, rad from east toward
    /// north.
    pub heading_rad: f64,
    /// The heading was taken from the pelvis and torso sensors worn as the body model says
    /// (belt and vest facing forward), not stated.
    pub heading_from_trunk_sensors: bool,
    /// Largest rate between adjacent sub-window means, rad/s (a low-passed rotation rate).
    pub max_motion_rad_s: f64,
    /// Largest drift between two sub-window means of one sensor over the still windows,
    /// rad (the stillness figure; at most [`crate::calibration::MAX_STILL_DRIFT_RAD`]).
    pub largest_drift_rad: f64,
    /// The subject was still enough.
    pub still: bool,
    /// The poses held.
    pub poses: CalibrationPoses,
    /// Per sensor, the heading offset a two-pose calibration measured, rad (zero after one
    /// pose).
    pub heading_offset_rad: SegmentMap<f64>,
    /// The functional step's result per arm, if it ran: the elbow axis and mounts found, or
    /// why that arm kept the model's axis ([`crate::calibration::describe_elbow`]).
    pub functional: Option<Sides<Result<ElbowReport, HingeError>>>,
    /// Where the functional step left the heading, if it ran: re-estimated from both elbow
    /// axes (then [`CalibrationReport::heading_rad`] is that heading) or kept, and why.
    pub functional_heading: Option<crate::calibration::ElbowHeading>,
}

impl CalibrationReport {
    /// Where [`CalibrationReport::heading_rad`] came from, as a phrase ("from both elbow
    /// axes (…)", "from the pelvis and torso sensors, …", "as stated").
    pub fn heading_source(&self) -> String {
        use crate::calibration::ElbowHeading;
        match self.functional_heading {
            Some(ElbowHeading::FromElbows { correction_rad, .. }) => format!(
                "from both elbow axes in the functional step, {:+.1}° from the pelvis and \
                 torso sensors'",
                correction_rad.to_degrees()
            ),
            _ if self.heading_from_trunk_sensors => {
                "from the pelvis and torso sensors, assumed worn as the body model says (belt \
                 and vest facing forward)"
                    .to_string()
            }
            _ => "as stated".to_string(),
        }
    }
}

/// The sensor that moved most during a still window so far.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drift {
    /// The sensor's segment.
    pub segment: Segment,
    /// How far its mean orientation moved between two sub-windows, degrees.
    pub degrees: f64,
}

/// Progress of a calibration.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum CalibrationState {
    /// No calibration requested (the model's mounts are in use).
    #[default]
    Idle,
    /// Getting into the next step's pose (or ready for its motion).
    Countdown {
        /// The step that comes.
        step: CalibrationStep,
        /// Its index among the plan's steps, from 0.
        index: usize,
        /// How many steps the plan has.
        steps: usize,
        /// Seconds until it starts.
        left_secs: f64,
    },
    /// Collecting a step's window.
    Collecting {
        /// Fraction of the step's time done, 0–1.
        progress: f64,
        /// The subject is still so far (always true during the elbow motion).
        still: bool,
        /// The step being collected.
        step: CalibrationStep,
        /// Its index among the plan's steps, from 0.
        index: usize,
        /// How many steps the plan has.
        steps: usize,
        /// During a still window, the sensor that moved most so far (`None` before two
        /// sub-windows are in).
        drift: Option<Drift>,
    },
    /// Done; the new mounts are in use.
    Done(Box<CalibrationReport>),
    /// Failed (moved, a sensor missing…); the old mounts stay in use.
    Failed(String),
}

/// A recording in progress.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingStatus {
    /// The file being written.
    pub path: PathBuf,
    /// Seconds recorded.
    pub elapsed_secs: f64,
    /// Bytes written so far.
    pub bytes: u64,
    /// The recording stopped on this error (one line naming the file); what was written
    /// before it is kept. [`LiveSession::stop_recording`] then returns it as an error.
    pub error: Option<String>,
}

/// The replay position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplayStatus {
    /// Position, seconds from the start of the recording.
    pub position_secs: f64,
    /// Length of the recording, seconds.
    pub duration_secs: f64,
    /// Paused.
    pub paused: bool,
    /// Playback speed.
    pub speed: f64,
    /// Reached the end.
    pub finished: bool,
}

/// A function the session calls when it has something new (e.g. a UI repaint request).
pub type Waker = Box<dyn Fn() + Send + Sync>;

/// Why a session call failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LiveError {
    /// The virtual boards could not be started.
    #[cfg(feature = "simulator")]
    #[error("simulator: {0}")]
    Simulator(#[from] ubk_sim::pty::PtyError),
    /// A thread could not be spawned.
    #[error("thread: {0}")]
    Thread(#[from] std::io::Error),
    /// The recording could not be read or written.
    #[error("recording: {0}")]
    Capture(#[from] crate::capture::CaptureError),
    /// No such board.
    #[error("no board {0}")]
    NoSuchBoard(usize),
    /// The session's threads have stopped.
    #[error("the session has stopped")]
    Stopped,
    /// A recording is already running.
    #[error("already recording")]
    AlreadyRecording,
    /// No recording is running.
    #[error("not recording")]
    NotRecording,
    /// The recording stopped on an error (a full disk, a vanished drive); what was written
    /// before it is kept.
    #[error("{0}")]
    RecordingFailed(String),
}

/// How long shutdown gives the serial threads to send `StopStreaming`.
const STOP_STREAMING_GRACE: Duration = Duration::from_millis(60);
/// Most frames kept for [`LiveSession::drain_frames`] (10 s at 200 Hz).
const FRAME_QUEUE_CAP: usize = 2000;
/// Most errors kept for [`LiveSession::drain_errors`].
const ERROR_QUEUE_CAP: usize = 100;
/// Controls waiting for the worker at most.
const CONTROL_QUEUE_CAP: usize = 64;

/// Shared, lock-protected slot used by the threads to publish a value.
pub(crate) type Shared<T> = Arc<Mutex<T>>;

/// What the worker publishes for the handle.
#[derive(Default)]
struct Published {
    frames: VecDeque<BodyFrame>,
    latest: Option<BodyFrame>,
    boards: Vec<BoardStatus>,
    calibration: CalibrationState,
    model: Option<BodyModel>,
    recording: Option<RecordingStatus>,
    replay: Option<ReplayStatus>,
    errors: Vec<String>,
}

impl Published {
    /// Adds an error for the caller, unless it repeats the last one.
    fn push_error(&mut self, text: String) {
        if self.errors.len() < ERROR_QUEUE_CAP && self.errors.last() != Some(&text) {
            self.errors.push(text);
        }
    }
}

/// What the handle asks of the worker.
enum Control {
    Assign(usize, Segment),
    Calibrate(CalibrationPlan),
    /// Run a sensor calibration (tumble) of this port's board, the motion this long.
    CalibrateBoard(usize, f64),
    /// The simulated subject follows the calibrations (or only its script).
    SubjectFollows(bool),
    /// The writer, its path, and the session time that is the recording's t = 0.
    StartRecording(Box<CaptureWriter>, PathBuf, f64),
    StopRecording,
    /// Ask every board to stop streaming (the session is ending).
    StopStreaming,
    Paused(bool),
    Seek(f64),
    Speed(f64),
    /// The live smoother's lag in frames, or off.
    SmoothLag(Option<usize>),
}

/// The latency the live smoother adds with `lag` frames at the session's solve rate, s.
pub fn smooth_lag_latency_secs(lag: usize) -> f64 {
    lag.min(crate::smooth::live::MAX_LAG) as f64 / crate::ingest::IngestConfig::default().rate_hz
}

/// A running session. See the module docs.
pub struct LiveSession {
    published: Shared<Published>,
    waker: Arc<Mutex<Option<Waker>>>,
    control: SyncSender<Control>,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
    /// The simulator's boards (simulator source), stopped after the threads.
    rig: Option<source::RigGuard>,
    sim_paths: Vec<PathBuf>,
    port_names: Vec<String>,
    /// The model the session started with (the recording header's body model).
    initial_model: BodyModel,
    /// Session time zero, shared with the worker.
    epoch: Instant,
}

impl LiveSession {
    /// Starts `source` with `body_model`: spawns the threads and returns at once. The boards
    /// stream orientations and status ([`crate::serial::DEFAULT_STREAMS`]).
    pub fn start(source: SourceConfig, body_model: BodyModel) -> Result<Self, LiveError> {
        Self::start_with_streams(source, body_model, crate::serial::DEFAULT_STREAMS)
    }

    /// [`LiveSession::start`], asking the boards for `streams` (e.g. with
    /// [`ubk_proto::Streams::RAW`] too, so that a recording can be re-fused offline:
    /// [`crate::refuse`]). Replays ignore it.
    pub fn start_with_streams(
        source: SourceConfig,
        body_model: BodyModel,
        streams: ubk_proto::Streams,
    ) -> Result<Self, LiveError> {
        let epoch = Instant::now();
        let stop = Arc::new(AtomicBool::new(false));
        let mut threads = Vec::new();
        let opened = source::open(source, body_model, streams, &stop, &mut threads)?;
        let published: Shared<Published> = Arc::new(Mutex::new(Published {
            model: Some(opened.model),
            ..Published::default()
        }));
        let waker: Arc<Mutex<Option<Waker>>> = Arc::new(Mutex::new(None));
        let (control_tx, control_rx) = sync_channel(CONTROL_QUEUE_CAP);
        let port_names: Vec<String> = opened.ports.iter().map(|(n, _)| n.clone()).collect();
        let worker = worker::Worker::new(
            &opened,
            streams,
            worker::Shared {
                published: published.clone(),
                waker: waker.clone(),
                control: control_rx,
                stop: stop.clone(),
                epoch,
            },
        );
        let feed = opened.feed;
        threads.push(
            std::thread::Builder::new()
                .name("ubk-pipeline".into())
                .spawn(move || worker.run(feed))?,
        );
        Ok(Self {
            published,
            waker,
            control: control_tx,
            stop,
            threads,
            rig: opened.rig,
            sim_paths: opened.sim_paths,
            port_names,
            initial_model: opened.initial_model,
            epoch,
        })
    }

    fn with<R>(&self, f: impl FnOnce(&mut Published) -> R) -> Option<R> {
        self.published.lock().ok().map(|mut p| f(&mut p))
    }

    fn send(&self, c: Control) -> Result<(), LiveError> {
        self.control.try_send(c).map_err(|_| LiveError::Stopped)
    }

    /// Solved frames since the last call, oldest first (bounded: if the caller falls behind
    /// by more than a few seconds, the oldest are dropped). Never blocks.
    pub fn drain_frames(&self) -> Vec<BodyFrame> {
        self.with(|p| p.frames.drain(..).collect())
            .unwrap_or_default()
    }

    /// The newest solved frame, if any (does not consume anything).
    pub fn latest_frame(&self) -> Option<BodyFrame> {
        self.with(|p| p.latest).flatten()
    }

    /// Per-board status, in port order.
    pub fn boards(&self) -> Vec<BoardStatus> {
        self.with(|p| p.boards.clone()).unwrap_or_default()
    }

    /// The device paths of the virtual boards (simulator source), for display.
    pub fn simulator_ports(&self) -> Vec<PathBuf> {
        self.sim_paths.clone()
    }

    /// Uses board `board` (an index into [`LiveSession::boards`]) for `segment`; a board that
    /// had `segment` before is unassigned.
    pub fn assign_segment(&self, board: usize, segment: Segment) -> Result<(), LiveError> {
        if board >= self.port_names.len() {
            return Err(LiveError::NoSuchBoard(board));
        }
        self.send(Control::Assign(board, segment))
    }

    /// Starts a calibration: the subject holds `pose` for `hold_secs`; follow it with
    /// [`LiveSession::calibration`].
    ///
    /// With live boards (simulator or serial ports) the session also asks every connected
    /// board to measure its gyro bias over the hold (the protocol's `CalibrateGyroBias`),
    /// through the serial threads, without waiting: each board's answer appears in
    /// [`BoardStatus::gyro_bias`] — [`GyroBiasOutcome::Acked`] (the board applies the bias it
    /// measured), [`GyroBiasOutcome::Refused`] (it moved during the hold, or was busy),
    /// [`GyroBiasOutcome::NoAnswer`] after the hold plus
    /// [`crate::gyro_bias::ANSWER_MARGIN_SECS`], or [`GyroBiasOutcome::NotConnected`]. A
    /// refusal or a silence does not fail the pose calibration: that board's fusion keeps
    /// its own running bias estimate. A replay sends nothing.
    pub fn calibrate(&self, pose: CalibrationPose, hold_secs: f64) -> Result<(), LiveError> {
        self.calibrate_plan(CalibrationPlan::single(pose, hold_secs))
    }

    /// Starts a whole calibration ([`CalibrationPlan`]): for each pose a countdown to get
    /// into it and its still window, then, if asked, the elbow motion. Follow it with
    /// [`LiveSession::calibration`]: a still window in which a sensor moves too far fails at
    /// once, naming it. Two poses give each arm sensor's heading offset
    /// ([`crate::calibration::two_pose_outcome`]); the functional step each elbow's axis
    /// ([`crate::calibration::functional_elbows`]). The new model is used only when every
    /// step succeeded (an arm whose elbow moved too little keeps the model's axis, and the
    /// report says so).
    ///
    /// With the simulator the virtual subject follows the plan (it takes each pose, with a
    /// pose error, during the countdown, which is at least [`SIMULATOR_SETTLE_SECS`], and
    /// performs the elbow motion). The boards measure their gyro bias over the first still
    /// window, as with [`LiveSession::calibrate`].
    pub fn calibrate_plan(&self, plan: CalibrationPlan) -> Result<(), LiveError> {
        let first = plan.steps().first().copied();
        self.with(|p| {
            if let Some(step) = first {
                p.calibration = CalibrationState::Countdown {
                    step,
                    index: 0,
                    steps: plan.steps().len(),
                    left_secs: plan.countdown_secs.max(0.0),
                };
            }
        });
        self.send(Control::Calibrate(plan))
    }

    /// With the simulator, whether its virtual subject follows the calibration (the
    /// default) or only its motion script, as a person who does not listen would (to see a
    /// calibration fail). No effect on other sources.
    pub fn set_subject_follows_calibration(&self, follows: bool) -> Result<(), LiveError> {
        self.send(Control::SubjectFollows(follows))
    }

    /// Runs a sensor calibration of board `board` (an index into [`LiveSession::boards`])
    /// over its port: the board is asked who it is and what it applies now, told that a
    /// calibration motion starts (a person turns it in every direction for `motion_secs`,
    /// 10–60 s; a simulated board is tumbled by its virtual person), streams its raw counts,
    /// and the fit is written to the board and read back
    /// ([`crate::board_calibration::tumble_run`]). Follow it in
    /// [`BoardStatus::sensor_calibration`]. The board's orientations stop during the run
    /// (its segment is held); it streams them again after. A replay has no board to ask.
    pub fn calibrate_board_sensors(&self, board: usize, motion_secs: f64) -> Result<(), LiveError> {
        if board >= self.port_names.len() {
            return Err(LiveError::NoSuchBoard(board));
        }
        self.send(Control::CalibrateBoard(board, motion_secs))
    }

    /// The calibration's progress or result.
    pub fn calibration(&self) -> CalibrationState {
        self.with(|p| p.calibration.clone()).unwrap_or_default()
    }

    /// The body model in use (with the calibrated mounts once a calibration is done).
    pub fn body_model(&self) -> BodyModel {
        self.with(|p| p.model)
            .flatten()
            .unwrap_or(self.initial_model)
    }

    /// Starts writing every received message to a recording at `path`. The file is created
    /// here, so an existing file or an unwritable folder is this call's error.
    pub fn start_recording(&self, path: &Path) -> Result<(), LiveError> {
        if self.recording().is_some_and(|r| r.error.is_none()) {
            return Err(LiveError::AlreadyRecording);
        }
        let t0_secs = self.epoch.elapsed().as_secs_f64();
        let start_unix_micros = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| u64::try_from(d.as_micros()).unwrap_or(u64::MAX));
        let boards = self.boards();
        let calibrated = matches!(self.calibration(), CalibrationState::Done(_));
        let header = Capture {
            ports: self.port_names.clone(),
            port_info: (0..self.port_names.len())
                .map(|i| PortInfo {
                    segment: boards.get(i).and_then(|b| b.segment),
                    board_id: boards.get(i).and_then(|b| b.board_id),
                })
                .collect(),
            body_model: Some(self.initial_model),
            calibrated_model: calibrated.then(|| self.body_model()),
            start_unix_micros,
            ..Capture::default()
        }
        .header();
        let writer = CaptureWriter::create(path, &header, SyncPolicy::default())?;
        self.send(Control::StartRecording(
            Box::new(writer),
            path.to_path_buf(),
            t0_secs,
        ))
    }

    /// Stops the recording; returns its final status, or the error that stopped it earlier
    /// ([`LiveError::RecordingFailed`]).
    pub fn stop_recording(&self) -> Result<RecordingStatus, LiveError> {
        let status = self.recording().ok_or(LiveError::NotRecording)?;
        if let Some(error) = status.error {
            // The worker already closed the file when the error happened.
            self.with(|p| p.recording = None);
            return Err(LiveError::RecordingFailed(error));
        }
        self.send(Control::StopRecording)?;
        // Wait (briefly) for the worker to flush and close the file.
        let mut last = status;
        for _ in 0..200 {
            match self.recording() {
                None => break,
                Some(r) if r.error.is_some() => {
                    self.with(|p| p.recording = None);
                    return Err(LiveError::RecordingFailed(r.error.unwrap_or_default()));
                }
                Some(r) => last = r,
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(last)
    }

    /// The recording in progress (or the one an error stopped, until
    /// [`LiveSession::stop_recording`]), if any.
    pub fn recording(&self) -> Option<RecordingStatus> {
        self.with(|p| p.recording.clone()).flatten()
    }

    /// Pauses or resumes a replay (no effect on live sources).
    pub fn set_paused(&self, paused: bool) {
        // A stopped session has nothing to pause: nothing to report either.
        let _ = self.send(Control::Paused(paused));
    }

    /// Moves a replay to `position_secs` from its start.
    pub fn seek(&self, position_secs: f64) {
        let _ = self.send(Control::Seek(position_secs));
    }

    /// Turns the live smoother on with a lag of `lag` frames (at most
    /// [`crate::smooth::live::MAX_LAG`]; 0 is the causal filter), or off with `None` (the
    /// default: frames as solved, bit for bit). Its added latency is `lag` frames at the
    /// solve rate ([`smooth_lag_latency_secs`]).
    pub fn set_smooth_lag(&self, lag: Option<usize>) -> Result<(), LiveError> {
        self.send(Control::SmoothLag(lag))
    }

    /// Sets a replay's speed (clamped to 0.05–20).
    pub fn set_speed(&self, speed: f64) {
        let _ = self.send(Control::Speed(speed));
    }

    /// The replay position, for a replay source.
    pub fn replay(&self) -> Option<ReplayStatus> {
        self.with(|p| p.replay).flatten()
    }

    /// Errors the threads met that the caller should show (port failures, a bad recording…),
    /// since the last call.
    pub fn drain_errors(&self) -> Vec<String> {
        self.with(|p| std::mem::take(&mut p.errors))
            .unwrap_or_default()
    }

    /// Installs a function the threads call after producing new frames or status (e.g. egui's
    /// `ctx.request_repaint()`). Called at most every few milliseconds.
    pub fn set_waker(&self, waker: Waker) {
        if let Ok(mut w) = self.waker.lock() {
            *w = Some(waker);
        }
    }

    /// Stops every thread and waits for them (also done on drop).
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        if !self.threads.is_empty() && self.send(Control::StopStreaming).is_ok() {
            // Boards left streaming fill their links' buffers for whoever opens them next.
            std::thread::sleep(STOP_STREAMING_GRACE);
        }
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            // A worker that panicked has nothing left to hand over.
            let _ = t.join();
        }
        // Dropping the rig stops the virtual boards and closes their ports.
        drop(self.rig.take());
    }
}

impl Drop for LiveSession {
    fn drop(&mut self) {
        self.shutdown();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn calibration_steps_parse_as_the_cli_spells_them() {
        let p = |t: &str| CalibrationPlan::parse_steps(t).map(|p| (p.poses, p.functional));
        assert_eq!(p("n"), Some((CalibrationPoses::NPose, false)));
        assert_eq!(p("NT"), Some((CalibrationPoses::NThenT, false)));
        assert_eq!(p("nt+functional"), Some((CalibrationPoses::NThenT, true)));
        assert_eq!(p("t+f"), Some((CalibrationPoses::TPose, true)));
        assert_eq!(p("nt+twice"), None);
        assert_eq!(p("x"), None);
        let steps = CalibrationPlan::parse_steps("nt+functional").map(|p| p.steps());
        assert_eq!(
            steps,
            Some(vec![
                CalibrationStep::Pose(CalibrationPose::Neutral),
                CalibrationStep::Pose(CalibrationPose::TPose),
                CalibrationStep::Functional
            ])
        );
    }
}
