//! Six virtual boards on a virtual subject: offline (bytes with arrival times, as fast as the
//! CPU goes) or in real time on pseudo-terminals.

use crate::board::{
    BoardConfig, MagDisturbance, Outgoing, SENSOR_PERIOD_SECS, SampleTruth, VirtualBoard,
};
use crate::clock::BoardClock;
use crate::link::LinkFaultConfig;
use crate::motion::{Directed, Direction, Motion, MotionScript};
use crate::pty::{PtyError, PtyPort};
use crate::rng::SimRng;
use crate::sensors::ErrorLevel;
use crate::subject::{Subject, SubjectTruth, placements_with_error};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use ubk_core::fusion::FusionConfig;
use ubk_core::model::{BodyModel, Segment};
use ubk_core::types::Vec3;
use ubk_proto::calibration::SensorCalibration;

/// The default deviation of a subject's T-pose from the ideal, degrees rms per joint angle
/// (flexion, abduction, axial rotation; elbow flexion half-normal). An assumption, not a
/// measured figure: a person told to hold a T-pose, without a jig.
pub const T_POSE_IMPRECISION_DEG: f64 = 5.0;

/// How to build the six boards and their subject.
#[derive(Debug, Clone, PartialEq)]
pub struct RigConfig {
    /// The motion.
    pub script: MotionScript,
    /// Seed of everything random (errors, clocks, link, mounts).
    pub seed: u64,
    /// Subject height, m (the true geometry is `BodyModel::from_height`).
    pub height_m: f64,
    /// Sensor error level.
    pub errors: ErrorLevel,
    /// Link faults of every board.
    pub link: LinkFaultConfig,
    /// Random clock offsets and drifts (else ideal clocks).
    pub random_clocks: bool,
    /// A mild magnetic disturbance on one forearm board half way through.
    pub mag_disturbance: bool,
    /// Boards stream without waiting for a command.
    pub autostart: bool,
    /// The boards' fusion parameters (the firmware's [`FusionConfig::DEFAULT`]).
    pub fusion: FusionConfig,
    /// Overrides `errors` per sensor (accelerometer, gyroscope, magnetometer), to isolate
    /// one sensor's errors in a diagnosis.
    pub per_sensor_errors: Option<[ErrorLevel; 3]>,
    /// Insert a T-pose after the neutral window ([`Motion::with_t_pose`]), for a two-pose
    /// calibration.
    pub t_pose_prefix: bool,
    /// The subject performs the functional calibration step (both elbows bent and
    /// straightened) after the neutral window ([`Motion::with_functional_step`]).
    pub functional_prefix: bool,
    /// How far the subject's T-pose is from the ideal one, degrees rms per joint angle
    /// ([`Motion::with_t_pose`]); default [`T_POSE_IMPRECISION_DEG`].
    pub t_pose_imprecision_deg: f64,
    /// How far the subject holds the static calibration pose from the ideal one, degrees
    /// per joint ([`Subject::with_calibration_pose_error`]); 0 by default.
    pub calibration_pose_error_deg: f64,
    /// Sensor calibrations stored on the boards before the run, in [`Segment::ALL`] order
    /// (`None` or missing: the board's storage is empty), as `ubk calibrate-boards` leaves
    /// them.
    pub board_calibrations: Vec<Option<SensorCalibration>>,
    /// How far the subject holds a pose it is asked for ([`Rig::direct`]) from the ideal
    /// one, degrees rms per joint angle, drawn anew per request; default
    /// [`T_POSE_IMPRECISION_DEG`].
    pub directed_pose_error_deg: f64,
}

impl RigConfig {
    /// Realistic sensors, random clocks, a Bluetooth-like link, for `script`.
    pub fn realistic(script: MotionScript, seed: u64) -> Self {
        Self {
            script,
            seed,
            height_m: 1.75,
            errors: ErrorLevel::Realistic,
            link: LinkFaultConfig::BLUETOOTH,
            random_clocks: true,
            mag_disturbance: false,
            autostart: false,
            fusion: FusionConfig::DEFAULT,
            per_sensor_errors: None,
            t_pose_prefix: false,
            functional_prefix: false,
            t_pose_imprecision_deg: T_POSE_IMPRECISION_DEG,
            calibration_pose_error_deg: 0.0,
            board_calibrations: Vec::new(),
            directed_pose_error_deg: T_POSE_IMPRECISION_DEG,
        }
    }
}

/// The subject and its six boards, stepped together.
#[derive(Debug, Clone)]
pub struct Rig {
    /// The virtual subject (true geometry and mounts).
    pub subject: Subject,
    /// The boards, in [`Segment::ALL`] order.
    pub boards: Vec<VirtualBoard>,
    ticks: u64,
    /// The direction being followed, if any ([`Rig::direct`]).
    directed: Option<Directed>,
    /// Draws each direction's pose error.
    direction_rng: SimRng,
    directed_pose_error_deg: f64,
}

impl Rig {
    /// Builds the rig. `None` only if the body height is out of range.
    pub fn new(config: &RigConfig) -> Option<Self> {
        let model = BodyModel::from_height(config.height_m).ok()?;
        let mut rng = SimRng::new(config.seed);
        let placements = placements_with_error(&model, &mut rng);
        let motion = Motion::new(config.script);
        let motion = if config.t_pose_prefix {
            motion.with_t_pose(config.seed, config.t_pose_imprecision_deg)
        } else {
            motion
        };
        let motion = if config.functional_prefix {
            motion.with_functional_step()
        } else {
            motion
        };
        let subject = Subject::new(model, placements, motion)
            .with_calibration_pose_error(config.seed, config.calibration_pose_error_deg);
        let duration = subject.motion().duration_secs();
        let mut boards = Vec::new();
        for (i, segment) in Segment::ALL.into_iter().enumerate() {
            let clock = if config.random_clocks {
                BoardClock::random(&mut rng)
            } else {
                BoardClock::IDEAL
            };
            let disturbances = if config.mag_disturbance && segment == Segment::ForearmL {
                vec![MagDisturbance {
                    start_secs: 0.5 * duration,
                    duration_secs: 2.0,
                    field_in_world_gauss: Vec3::new(0.08, -0.05, 0.03),
                }]
            } else {
                vec![]
            };
            boards.push(VirtualBoard::new(BoardConfig {
                index: i as u8,
                segment,
                errors: config.errors,
                clock,
                link: config.link,
                disturbances,
                seed: rng.next_u64(),
                autostart: config.autostart,
                fusion: config.fusion,
                per_sensor_errors: config.per_sensor_errors,
            })?);
            if let (Some(board), Some(Some(cal))) =
                (boards.last_mut(), config.board_calibrations.get(i))
            {
                board.preload_calibration(cal)?;
            }
        }
        Some(Self {
            subject,
            boards,
            ticks: 0,
            directed: None,
            direction_rng: SimRng::new(config.seed).fork(0x6469_7265_6374),
            directed_pose_error_deg: config.directed_pose_error_deg,
        })
    }

    /// Simulation time of the next tick.
    pub fn now_secs(&self) -> f64 {
        self.ticks as f64 * SENSOR_PERIOD_SECS
    }

    /// Asks the subject to do `direction` from the next tick on: it blends from its current
    /// pose into the one asked for over [`crate::motion::DIRECTION_BLEND_SECS`], holds it (or
    /// moves as asked), and blends back into the script after. A new direction replaces the
    /// one being followed, blending from where that one has the subject;
    /// [`Direction::Script`] ends it (the subject blends back into the script). Each held
    /// pose carries its own random error of [`RigConfig::directed_pose_error_deg`].
    pub fn direct(&mut self, direction: Direction) {
        let now = self.now_secs();
        if direction == Direction::Script {
            if let Some(d) = &mut self.directed {
                d.end_at(now);
            }
            return;
        }
        let previous = self.directed.take();
        self.directed = Directed::new(
            direction,
            now,
            self.directed_pose_error_deg,
            &mut self.direction_rng,
        )
        .map(|d| d.replacing(previous));
    }

    /// True while the subject follows a direction (blends included).
    pub fn is_directed(&self) -> bool {
        self.directed.is_some()
    }

    /// Runs one sensor period on every board; returns the truth and each board's sample
    /// truth (if it streamed one).
    pub fn tick(&mut self) -> (SubjectTruth, Vec<Option<SampleTruth>>) {
        let t = self.now_secs();
        let motion_t = t % self.subject.motion().duration_secs().max(1e-3);
        if self.directed.as_ref().is_some_and(|d| d.finished(t)) {
            self.directed = None;
        }
        if let Some(d) = &mut self.directed {
            d.prune(t);
        }
        let truth = match &self.directed {
            Some(d) => self.subject.truth_directed(motion_t, d, t),
            None => self.subject.truth_at(motion_t),
        };
        let samples = self
            .boards
            .iter_mut()
            .zip(Segment::ALL)
            .map(|(b, s)| b.tick(&truth.imu[s], t))
            .collect();
        self.ticks += 1;
        (truth, samples)
    }
}

/// One chunk of bytes from one board, with its host arrival time.
#[derive(Debug, Clone, PartialEq)]
pub struct Arrival {
    /// Board index (= segment index).
    pub board: usize,
    /// The frame.
    pub frame: Outgoing,
}

/// An offline run: every byte every board sent, with arrival times, and the ground truth at
/// every tick. Boards stream from the start.
#[derive(Debug, Clone)]
pub struct OfflineRun {
    /// All arrivals, sorted by arrival time.
    pub arrivals: Vec<Arrival>,
    /// Ground truth at every tick (200 Hz).
    pub truth: Vec<SubjectTruth>,
    /// The true body model (true mounts).
    pub true_model: BodyModel,
}

impl OfflineRun {
    /// Simulates `config` for `duration_secs` (default: the script's length).
    pub fn generate(config: &RigConfig, duration_secs: Option<f64>) -> Option<Self> {
        let mut config = config.clone();
        config.autostart = true;
        let mut rig = Rig::new(&config)?;
        let duration = duration_secs.unwrap_or_else(|| rig.subject.motion().duration_secs());
        let mut arrivals = Vec::new();
        let mut truth = Vec::new();
        let mut due = Vec::new();
        for (i, b) in rig.boards.iter_mut().enumerate() {
            b.announce(0.0);
            b.take_due(f64::INFINITY, &mut due);
            arrivals.extend(due.drain(..).map(|frame| Arrival { board: i, frame }));
        }
        while rig.now_secs() < duration {
            let (t, _) = rig.tick();
            truth.push(t);
        }
        for (i, b) in rig.boards.iter_mut().enumerate() {
            b.take_due(f64::INFINITY, &mut due);
            arrivals.extend(due.drain(..).map(|frame| Arrival { board: i, frame }));
        }
        arrivals.sort_by(|a, b| a.frame.at_secs.total_cmp(&b.frame.at_secs));
        Some(Self {
            arrivals,
            truth,
            true_model: rig.subject.model,
        })
    }
}

/// Six boards on ptys, running in real time on their own thread.
pub struct PtyRig {
    paths: Vec<PathBuf>,
    stop: Arc<AtomicBool>,
    vanish_requests: Arc<std::sync::Mutex<Vec<(usize, f64)>>>,
    director: RigDirector,
    thread: Option<JoinHandle<()>>,
}

/// A handle that directs a [`PtyRig`]'s subject from any thread ([`PtyRig::director`]).
#[derive(Debug, Clone, Default)]
pub struct RigDirector {
    pending: Arc<std::sync::Mutex<Option<Direction>>>,
}

impl RigDirector {
    /// Asks the subject to do `direction` ([`Rig::direct`]), applied at the rig thread's
    /// next tick; a request not yet applied is replaced.
    pub fn direct(&self, direction: Direction) {
        if let Ok(mut p) = self.pending.lock() {
            *p = Some(direction);
        }
    }

    fn take(&self) -> Option<Direction> {
        self.pending.lock().ok().and_then(|mut p| p.take())
    }
}

impl PtyRig {
    /// Opens six ptys with stable links `<dir>/board<N>` and starts the boards' thread.
    pub fn spawn(config: RigConfig, dir: &Path) -> Result<Self, PtyError> {
        std::fs::create_dir_all(dir).map_err(|source| PtyError::Link {
            path: dir.to_path_buf(),
            source,
        })?;
        let rig = Rig::new(&config).ok_or(PtyError::Sys(nix::Error::EINVAL))?;
        let links: Vec<PathBuf> = (0..rig.boards.len())
            .map(|i| dir.join(format!("board{i}")))
            .collect();
        let mut ports = Vec::new();
        for link in &links {
            ports.push(Some(PtyPort::open(Some(link))?));
        }
        let stop = Arc::new(AtomicBool::new(false));
        let vanish_requests = Arc::new(std::sync::Mutex::new(Vec::new()));
        let director = RigDirector::default();
        let thread = {
            let stop = stop.clone();
            let requests = vanish_requests.clone();
            let links = links.clone();
            let director = director.clone();
            std::thread::Builder::new()
                .name("ubk-sim-boards".into())
                .spawn(move || run_pty_rig(rig, ports, links, stop, requests, director))
                .map_err(|source| PtyError::Link {
                    path: dir.to_path_buf(),
                    source,
                })?
        };
        Ok(Self {
            paths: links,
            stop,
            vanish_requests,
            director,
            thread: Some(thread),
        })
    }

    /// The stable device paths a host opens, board 0 to 5 ([`Segment::ALL`] order).
    pub fn paths(&self) -> &[PathBuf] {
        &self.paths
    }

    /// Makes board `board`'s port vanish for `secs` (the device and its link disappear),
    /// then come back under the same path.
    pub fn vanish(&self, board: usize, secs: f64) {
        if let Ok(mut r) = self.vanish_requests.lock() {
            r.push((board, secs));
        }
    }

    /// Asks the subject to do `direction` (see [`Rig::direct`]); thread-safe, applied at the
    /// rig thread's next tick.
    pub fn direct(&self, direction: Direction) {
        self.director.direct(direction);
    }

    /// A handle that directs the subject from another thread (e.g. a live session's
    /// pipeline), as [`PtyRig::direct`] does.
    pub fn director(&self) -> RigDirector {
        self.director.clone()
    }

    /// Stops the boards and closes the ports.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for PtyRig {
    fn drop(&mut self) {
        self.shutdown();
    }
}

fn run_pty_rig(
    mut rig: Rig,
    mut ports: Vec<Option<PtyPort>>,
    links: Vec<PathBuf>,
    stop: Arc<AtomicBool>,
    requests: Arc<std::sync::Mutex<Vec<(usize, f64)>>>,
    director: RigDirector,
) {
    let start = Instant::now();
    let mut due = Vec::new();
    let mut buf = [0u8; 256];
    let mut down_until = vec![f64::NEG_INFINITY; ports.len()];
    while !stop.load(Ordering::Relaxed) {
        let now = start.elapsed().as_secs_f64();
        if let Ok(mut r) = requests.lock() {
            for (board, secs) in r.drain(..) {
                if let Some(slot) = ports.get_mut(board) {
                    if let Some(p) = slot.take() {
                        p.vanish();
                    }
                    down_until[board] = now + secs;
                    rig.boards[board].force_disconnect(now, secs);
                }
            }
        }
        if let Some(d) = director.take() {
            rig.direct(d);
        }
        while rig.now_secs() <= now {
            rig.tick();
        }
        for (i, board) in rig.boards.iter_mut().enumerate() {
            let down = board.link_down(now) || now < down_until[i];
            if down {
                if let Some(p) = ports[i].take() {
                    p.vanish();
                }
                board.take_due(now, &mut due);
                due.clear();
                continue;
            }
            if ports[i].is_none() {
                match PtyPort::open(Some(&links[i])) {
                    Ok(p) => {
                        ports[i] = Some(p);
                        board.announce(now);
                    }
                    Err(_) => continue,
                }
            }
            if let Some(port) = ports[i].as_mut() {
                loop {
                    let n = port.read_nonblocking(&mut buf);
                    if n == 0 {
                        break;
                    }
                    board.receive(&buf[..n], now);
                }
                board.take_due(now, &mut due);
                for o in due.drain(..) {
                    port.write_nonblocking(&o.bytes);
                }
            }
        }
        // Sleep to the next sensor period.
        let next = rig.now_secs();
        let wait = next - start.elapsed().as_secs_f64();
        if wait > 0.0 {
            std::thread::sleep(Duration::from_secs_f64(wait.min(0.01)));
        }
    }
    for p in ports.into_iter().flatten() {
        p.vanish();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Ticks `rig` until simulation time `t_secs`, returning the last truth.
    fn run_to(rig: &mut Rig, t_secs: f64) -> SubjectTruth {
        let mut last = rig.tick().0;
        while rig.now_secs() < t_secs {
            last = rig.tick().0;
        }
        last
    }

    #[test]
    fn a_directed_subject_holds_the_pose_still_then_returns_to_the_script() {
        use crate::motion::DIRECTION_BLEND_SECS;
        use ubk_core::calib::StaticPose;
        let config = RigConfig::realistic(MotionScript::Random { seed: 4 }, 9);
        let mut rig = Rig::new(&config).unwrap();
        let plain = rig.clone();
        run_to(&mut rig, 5.0);
        rig.direct(Direction::HoldPose {
            pose: StaticPose::TPose,
            secs: 4.0,
        });
        // Held from the blend's end to the hold's end: still (the sway only) and in a T-pose
        // within the pose error (5° rms per angle).
        let held: Vec<SubjectTruth> = (0..900)
            .map(|_| {
                let t = rig.now_secs() + 0.005;
                run_to(&mut rig, t)
            })
            .skip_while(|t| t.t_secs < 5.0 + DIRECTION_BLEND_SECS + 0.05)
            .take_while(|t| t.t_secs < 8.9)
            .collect();
        assert!(held.len() > 300, "{}", held.len());
        for s in Segment::ALL {
            let first = held[0].imu[s].world_from_sensor;
            let worst = held
                .iter()
                .map(|t| t.imu[s].world_from_sensor.angle_to(&first))
                .fold(0.0, f64::max);
            assert!(
                worst.to_degrees() < 2.5,
                "{s}: turned {:.2}°",
                worst.to_degrees()
            );
        }
        let arm = held[0].body.world_from_segment[Segment::UpperArmR] * -Vec3::z();
        let trunk_down = held[0].body.world_from_segment[Segment::Torso] * -Vec3::z();
        let abduction = arm.angle(&trunk_down).to_degrees();
        assert!(
            (abduction - 90.0).abs() < 20.0,
            "arm at {abduction:.1}° from the trunk"
        );
        // A second after the blend back, the subject is on the script again.
        let mut plain = plain;
        let t = 9.0 + DIRECTION_BLEND_SECS + 0.5;
        let back = run_to(&mut rig, t);
        let script = run_to(&mut plain, t);
        assert!(!rig.is_directed());
        assert_eq!(back.pose.joints, script.pose.joints);
    }

    #[test]
    fn each_request_draws_its_own_pose_error() {
        use ubk_core::calib::StaticPose;
        let mut rig = Rig::new(&RigConfig::realistic(MotionScript::ArmStill, 2)).unwrap();
        let hold = Direction::HoldPose {
            pose: StaticPose::NPose,
            secs: 3.0,
        };
        rig.direct(hold);
        let a = run_to(&mut rig, 2.0).pose.joints;
        // The next request blends from the held pose: no jump in the joints at the switch.
        rig.direct(hold);
        let switched = run_to(&mut rig, 2.01).pose.joints;
        let jump = (switched.shoulder.right - a.shoulder.right)
            .norm()
            .to_degrees();
        assert!(jump < 0.5, "jumped {jump:.2}°");
        let b = run_to(&mut rig, 4.0).pose.joints;
        let d = (a.shoulder.right - b.shoulder.right).norm().to_degrees();
        assert!(d > 0.5, "the same error twice ({d:.2}°)");
        assert!(a.shoulder.right.norm().to_degrees() < 25.0);
    }

    #[test]
    fn the_elbow_motion_bends_both_elbows() {
        let mut rig = Rig::new(&RigConfig::realistic(MotionScript::ArmStill, 2)).unwrap();
        rig.direct(Direction::ElbowMotion { secs: 8.0 });
        let mut range = [f64::MAX, f64::MIN, f64::MAX, f64::MIN];
        while rig.now_secs() < 8.0 {
            let q = rig.tick().0.pose.joints.elbow_rad;
            range = [
                range[0].min(q.right),
                range[1].max(q.right),
                range[2].min(q.left),
                range[3].max(q.left),
            ];
        }
        assert!((range[1] - range[0]).to_degrees() > 70.0, "{range:?}");
        assert!((range[3] - range[2]).to_degrees() > 70.0, "{range:?}");
    }

    #[test]
    fn offline_run_has_samples_from_every_board() {
        let config = RigConfig::realistic(MotionScript::ArmStill, 3);
        let run = OfflineRun::generate(&config, Some(2.0)).unwrap();
        for b in 0..6 {
            let n = run.arrivals.iter().filter(|a| a.board == b).count();
            assert!(n > 350, "board {b}: {n} frames");
        }
        assert_eq!(run.truth.len(), 400);
        assert!(
            run.arrivals
                .windows(2)
                .all(|w| w[0].frame.at_secs <= w[1].frame.at_secs)
        );
    }
}
