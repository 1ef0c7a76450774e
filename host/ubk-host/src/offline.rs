//! Offline solving: a capture, or an OpenSense orientation `.sto`, into body frames.

use crate::calibration::{CalibrationCollector, CalibrationOutcome};
use crate::capture::Capture;
use crate::ingest::{Ingest, IngestConfig, SensorFrame};
use crate::pipeline::{BodyFrame, FrameSolver, SensorStates};
use std::convert::Infallible;
use std::ops::ControlFlow;
use ubk_core::calib::StaticPose;
use ubk_core::model::{BodyModel, Segment, SegmentMap};
use ubk_core::types::Quat;

pub use crate::sto::{StoError, StoRow, UpAxis, default_sto_column, read_sto};

/// A solved capture with, per frame, what the IK was given ([`solve_capture_with_inputs`]).
#[derive(Debug, Clone, Default)]
pub struct SolvedWithInputs {
    /// The solved frames.
    pub frames: Vec<BodyFrame>,
    /// The sensors' orientations each frame was solved from: `inputs[i]` belongs to
    /// `frames[i]` (same time), for a step that needs the readings, not the solved pose
    /// (the functional elbow axes).
    pub inputs: Vec<SensorFrame>,
    /// The calibration's outcome, if a window was given.
    pub calibration: Option<CalibrationOutcome>,
}

/// Runs a capture through the live pipeline (same decoder, clock sync, timeline and IK).
/// With `calibration_window` `(start, end)` seconds, first calibrates the mounts from the
/// static pose in that window, then solves the whole capture with them.
pub fn solve_capture(
    capture: &Capture,
    model: &BodyModel,
    calibration_window: Option<(f64, f64)>,
    progress: &mut dyn FnMut(f64),
) -> (Vec<BodyFrame>, Option<CalibrationOutcome>) {
    let s = solve_capture_keeping(capture, model, calibration_window, false, progress);
    (s.frames, s.calibration)
}

/// [`solve_capture`], keeping every frame's input: the same replay (one ingest, one
/// timeline, [`Capture::feed`]), with the ingest asked to keep what it gave the IK.
pub fn solve_capture_with_inputs(
    capture: &Capture,
    model: &BodyModel,
    calibration_window: Option<(f64, f64)>,
    progress: &mut dyn FnMut(f64),
) -> SolvedWithInputs {
    solve_capture_keeping(capture, model, calibration_window, true, progress)
}

fn solve_capture_keeping(
    capture: &Capture,
    model: &BodyModel,
    calibration_window: Option<(f64, f64)>,
    keep_inputs: bool,
    progress: &mut dyn FnMut(f64),
) -> SolvedWithInputs {
    let mut model = *model;
    let mut outcome = None;
    if let Some(window) = calibration_window {
        outcome = calibrate_capture(capture, &model, window);
        if let Some(m) = outcome.as_ref().and_then(|o| o.model) {
            model = m;
        }
    }
    let (frames, inputs) = solve_with(capture, &model, None, keep_inputs, progress);
    SolvedWithInputs {
        frames,
        inputs,
        calibration: outcome,
    }
}

/// [`solve_capture`] with a two-pose calibration
/// ([`crate::calibration::two_pose_outcome`]): the subject holds the N-pose during
/// `n_window` and the T-pose during `t_window` (seconds of the capture); the mounts and the
/// arm sensors' heading alignment found there are used for the whole capture. The outcome
/// is `None` if a window never completed; a rejected calibration (not still) leaves the
/// model as given.
pub fn solve_capture_two_pose(
    capture: &Capture,
    model: &BodyModel,
    n_window: (f64, f64),
    t_window: (f64, f64),
    progress: &mut dyn FnMut(f64),
) -> (Vec<BodyFrame>, Option<CalibrationOutcome>) {
    let first = calibrate_window(capture, model, n_window, StaticPose::NPose);
    let second = calibrate_window(capture, model, t_window, StaticPose::TPose);
    let outcome = match (first, second) {
        (Some(a), Some(b)) => Some(crate::calibration::two_pose_outcome(model, &a, &b)),
        _ => None,
    };
    let calibrated = outcome
        .as_ref()
        .and_then(|o| o.model.map(|m| (m, o.alignment)));
    let frames = match calibrated {
        Some((m, alignment)) => solve_with(capture, &m, Some(alignment), false, progress).0,
        None => solve_with(capture, model, None, false, progress).0,
    };
    (frames, outcome)
}

/// Runs the whole capture through one pipeline with `model` (and a heading alignment);
/// with `keep_inputs`, also every frame's input (else none).
fn solve_with(
    capture: &Capture,
    model: &BodyModel,
    alignment: Option<SegmentMap<Quat>>,
    keep_inputs: bool,
    progress: &mut dyn FnMut(f64),
) -> (Vec<BodyFrame>, Vec<SensorFrame>) {
    let ports = capture.ingest_ports();
    let mut ingest = Ingest::new(ports, *model, IngestConfig::default());
    if let Some(a) = alignment {
        ingest.set_alignment(a);
    }
    ingest.keep_sensor_frames(keep_inputs);
    // One body frame per six sample frames (six boards), plus slack.
    let mut frames = Vec::with_capacity(capture.chunks.len() / Segment::COUNT + 64);
    let n = capture.chunks.len();
    capture.feed(0..n, &mut ingest, |ingest, i, t| {
        ingest.poll(t, &mut frames);
        if i % 4096 == 0 {
            progress(i as f64 / n.max(1) as f64);
        }
        ControlFlow::Continue(())
    });
    // Solve the ticks up to the last data, not past it into silence.
    ingest.poll(
        capture.duration_secs() + IngestConfig::default().max_wait_secs,
        &mut frames,
    );
    progress(1.0);
    (frames, ingest.take_sensor_frames())
}

/// History replayed before each piece of a parallel solve, seconds: enough for the clock
/// mapping (block minima of 1 s) and the timeline to settle.
pub const PARALLEL_WARMUP_SECS: f64 = 4.0;

/// [`solve_capture`] split over `threads` time pieces solved at once (calibration, if asked,
/// runs first over its window). Each piece starts cold: its pipeline replays
/// [`PARALLEL_WARMUP_SECS`] of data before the piece and keeps only the frames inside it, so
/// near a piece's start the clock mapping rests on fewer blocks than a serial solve's and
/// the frames may differ from it by a fraction of a millisecond in time mapping. With
/// `threads <= 1`, or a capture too short to split, this is [`solve_capture`].
pub fn solve_capture_parallel(
    capture: &Capture,
    model: &BodyModel,
    calibration_window: Option<(f64, f64)>,
    threads: usize,
) -> (Vec<BodyFrame>, Option<CalibrationOutcome>) {
    let s = solve_parallel_keeping(capture, model, calibration_window, threads, false);
    (s.frames, s.calibration)
}

/// [`solve_capture_parallel`], keeping every frame's input as
/// [`solve_capture_with_inputs`] does (each piece keeps those of its own frames).
pub fn solve_capture_parallel_with_inputs(
    capture: &Capture,
    model: &BodyModel,
    calibration_window: Option<(f64, f64)>,
    threads: usize,
) -> SolvedWithInputs {
    solve_parallel_keeping(capture, model, calibration_window, threads, true)
}

fn solve_parallel_keeping(
    capture: &Capture,
    model: &BodyModel,
    calibration_window: Option<(f64, f64)>,
    threads: usize,
    keep_inputs: bool,
) -> SolvedWithInputs {
    let duration = capture.duration_secs();
    if threads <= 1 || duration < 4.0 * PARALLEL_WARMUP_SECS * threads as f64 {
        return solve_capture_keeping(capture, model, calibration_window, keep_inputs, &mut |_| {});
    }
    let mut model = *model;
    let mut outcome = None;
    if let Some(window) = calibration_window {
        let o = calibrate_capture(capture, &model, window);
        if let Some(m) = o.as_ref().and_then(|o| o.model) {
            model = m;
        }
        outcome = o;
    }
    // Later pieces start after the boards' hellos: fix every port's segment first.
    let ports = resolved_ports(capture, &model);
    let piece = duration / threads as f64;
    let pieces: Vec<(Vec<BodyFrame>, Vec<SensorFrame>)> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|k| {
                let start = k as f64 * piece;
                let end = if k + 1 == threads {
                    f64::INFINITY
                } else {
                    start + piece
                };
                let ports = ports.clone();
                scope.spawn(move || solve_piece(capture, ports, &model, start, end, keep_inputs))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or_default())
            .collect()
    });
    let (frames, inputs): (Vec<_>, Vec<_>) = pieces.into_iter().unzip();
    SolvedWithInputs {
        frames: frames.concat(),
        inputs: inputs.concat(),
        calibration: outcome,
    }
}

/// The frames of `capture` with `start <= t < end`, from a pipeline started
/// [`PARALLEL_WARMUP_SECS`] before `start` (from the beginning for the first piece); with
/// `keep_inputs`, also their inputs (else none).
fn solve_piece(
    capture: &Capture,
    ports: Vec<(String, Option<Segment>)>,
    model: &BodyModel,
    start: f64,
    end: f64,
    keep_inputs: bool,
) -> (Vec<BodyFrame>, Vec<SensorFrame>) {
    let mut ingest = Ingest::new(ports, *model, IngestConfig::default());
    ingest.keep_sensor_frames(keep_inputs);
    let inside = |t: f64| t >= start && t < end;
    let from = if start <= 0.0 {
        0
    } else {
        capture
            .chunks
            .partition_point(|c| c.arrival_secs < start - PARALLEL_WARMUP_SECS)
    };
    capture.apply_assignments_before(from, &mut ingest);
    let mut frames = Vec::new();
    let mut kept = Vec::new();
    let mut inputs = Vec::new();
    capture.feed(from..capture.chunks.len(), &mut ingest, |ingest, _, t| {
        ingest.poll(t, &mut frames);
        kept.extend(frames.drain(..).filter(|f| inside(f.t_secs)));
        inputs.extend(
            ingest
                .take_sensor_frames()
                .into_iter()
                .filter(|f| inside(f.t_secs)),
        );
        if t > end + 1.0 {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    });
    // Solve the ticks up to the last data, not past it into silence.
    ingest.poll(
        capture.duration_secs() + IngestConfig::default().max_wait_secs,
        &mut frames,
    );
    kept.extend(frames.drain(..).filter(|f| inside(f.t_secs)));
    inputs.extend(
        ingest
            .take_sensor_frames()
            .into_iter()
            .filter(|f| inside(f.t_secs)),
    );
    (kept, inputs)
}

/// The ports with the segment each board ends up on: the header's, else what the boards'
/// hellos at the start of the capture give (the first few seconds are decoded to find out).
fn resolved_ports(capture: &Capture, model: &BodyModel) -> Vec<(String, Option<Segment>)> {
    let mut ports = capture.ingest_ports();
    if ports.iter().all(|(_, s)| s.is_some()) {
        return ports;
    }
    let mut ingest = Ingest::new(ports.clone(), *model, IngestConfig::default());
    capture.feed(0..capture.chunks.len(), &mut ingest, |ingest, _, t| {
        if t > 5.0 || ingest.ports().iter().all(|p| p.segment.is_some()) {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    });
    for ((_, s), p) in ports.iter_mut().zip(ingest.ports()) {
        *s = p.segment;
    }
    ports
}

/// Runs the (N-pose) calibration window of a capture; `None` if the window never completed.
fn calibrate_capture(
    capture: &Capture,
    model: &BodyModel,
    window: (f64, f64),
) -> Option<CalibrationOutcome> {
    calibrate_window(capture, model, window, StaticPose::NPose)
}

/// Runs a calibration window of a capture with the subject in `pose`; `None` if the window
/// never completed.
fn calibrate_window(
    capture: &Capture,
    model: &BodyModel,
    (start, end): (f64, f64),
    pose: StaticPose,
) -> Option<CalibrationOutcome> {
    let mut ingest = Ingest::new(capture.ingest_ports(), *model, IngestConfig::default());
    let mut frames = Vec::new();
    let mut started = false;
    let mut outcome = None;
    capture.feed(0..capture.chunks.len(), &mut ingest, |ingest, _, t| {
        if !started && t >= start {
            ingest.start_calibration((end - start).max(0.1), pose);
            started = true;
        }
        ingest.poll(t, &mut frames);
        frames.clear();
        outcome = ingest.take_calibration_outcome();
        if outcome.is_some() {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    });
    outcome
}

/// Solves `.sto` rows: calibrates (optionally, from the rows in `calibration_window`) and
/// runs the IK on every row.
pub fn solve_rows(
    rows: &[StoRow],
    model: &BodyModel,
    calibration_window: Option<(f64, f64)>,
    progress: &mut dyn FnMut(f64),
) -> (Vec<BodyFrame>, Option<CalibrationOutcome>) {
    let mut model = *model;
    let mut outcome = None;
    if let Some((start, end)) = calibration_window {
        // Offline calibration windows are neutral-pose (N-pose) windows.
        let mut c = CalibrationCollector::new((end - start).max(0.0), StaticPose::NPose);
        for r in rows.iter().filter(|r| r.t_secs >= start && r.t_secs <= end) {
            c.push(r.t_secs, &r.world_from_sensor);
        }
        let o = c.finish(&model);
        if let Some(m) = o.model {
            model = m;
        }
        outcome = Some(o);
    }
    let mut frames = Vec::with_capacity(rows.len());
    let Ok(()) = solve_rows_each(rows, &model, progress, &mut |frame| {
        frames.push(frame);
        Ok::<(), Infallible>(())
    });
    (frames, outcome)
}

/// Solves every row per frame as [`solve_rows`] does (without its calibration window: pass
/// the model it would use), handing each frame to `each` as soon as it is solved and keeping
/// none: for a solve written out as it goes ([`crate::export::ExportStream`]). Stops at the
/// first error `each` returns.
pub fn solve_rows_each<E>(
    rows: &[StoRow],
    model: &BodyModel,
    progress: &mut dyn FnMut(f64),
    each: &mut dyn FnMut(BodyFrame) -> Result<(), E>,
) -> Result<(), E> {
    let mut solver = FrameSolver::new(*model);
    let n = rows.len();
    for (i, r) in rows.iter().enumerate() {
        if i % 4096 == 0 {
            progress(i as f64 / n.max(1) as f64);
        }
        each(solver.solve(r.t_secs, &r.world_from_sensor, SensorStates::default()))?;
    }
    progress(1.0);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use ubk_core::kinematics::{JointVariables, forward};
    use ubk_core::model::Sides;
    use ubk_core::so3;
    use ubk_core::types::Vec3;

    /// A smooth motion within the joint limits: neutral for the first second, then moving.
    fn truth_at(t: f64) -> JointVariables {
        let m = (t - 1.0).max(0.0);
        JointVariables {
            waist: Vec3::new(0.1 * (0.7 * m).sin(), 0.2 * (0.5 * m).sin(), 0.15 * m.sin()),
            shoulder: Sides::from_fn(|side| {
                let k = if side == ubk_core::model::Side::Right {
                    1.0
                } else {
                    -1.0
                };
                Vec3::new(
                    k * 0.4 * (0.9 * m).sin(),
                    -0.6 * (0.6 * m).sin(),
                    0.2 * m.sin(),
                )
            }),
            elbow_rad: Sides::from_fn(|_| 0.9 * (1.0 - (0.8 * m).cos())),
        }
    }

    fn cell(q: &Quat) -> String {
        format!("{:.9},{:.9},{:.9},{:.9}", q.w, q.i, q.j, q.k)
    }

    /// A simulated take (a Bluetooth-like link, so with some gaps) and a model with the
    /// simulator's nominal strap orientations.
    #[cfg(feature = "simulator")]
    fn simulated(secs: f64) -> (Capture, BodyModel) {
        let config = ubk_sim::rig::RigConfig::realistic(ubk_sim::motion::MotionScript::ArmStill, 3);
        let run = ubk_sim::rig::OfflineRun::generate(&config, Some(secs)).unwrap();
        let model = BodyModel::from_height(1.75).unwrap();
        let nominal = ubk_sim::subject::nominal_placements(&model);
        (
            Capture::from_simulation(&run),
            model.with_mounts(nominal.map(|_, p| p.segment_from_sensor)),
        )
    }

    #[cfg(feature = "simulator")]
    #[test]
    fn the_boards_rest_flags_reach_the_frames_and_their_confidence() {
        // Experiment (b): the right arm is raised and held there for 12 s, so the boards
        // report rest for long stretches.
        let (capture, model) = simulated(8.0);
        let (frames, _) = solve_capture(&capture, &model, None, &mut |_| {});
        let resting = |s: Segment| frames.iter().filter(|f| f.rest[s]).count();
        let most = Segment::ALL.iter().map(|s| resting(*s)).max().unwrap_or(0);
        assert!(
            most > frames.len() / 4,
            "{most} of {} frames at rest",
            frames.len()
        );
        // The same frames without the flags: no joint is more confident than with them.
        for f in &frames {
            let without = crate::confidence::frame_quality(
                &f.residual_rad,
                &f.gaps,
                &f.mag_disturbed,
                &SegmentMap::splat(false),
                crate::confidence::FUSION_SIGMA_RAD,
                None,
            );
            for (a, b) in f.quality.joints().iter().zip(without.joints()) {
                assert!(a.sigma_rad <= b.sigma_rad, "{a:?} {b:?}");
            }
        }
    }

    /// The inputs kept belong one to one to the frames, and are what the IK was given: a
    /// fresh solver fed them gives the very same joints.
    #[cfg(feature = "simulator")]
    fn check_inputs(solved: &SolvedWithInputs, model: &BodyModel) {
        assert_eq!(solved.inputs.len(), solved.frames.len());
        let mut solver = FrameSolver::new(*model);
        for (f, i) in solved.frames.iter().zip(&solved.inputs) {
            assert_eq!(f.t_secs, i.t_secs);
            assert_eq!(f.gaps, i.gaps);
            let states = SensorStates {
                gaps: i.gaps,
                mag_disturbed: f.mag_disturbed,
                rest: f.rest,
            };
            let again = solver.solve(i.t_secs, &i.world_from_sensor, states);
            assert_eq!(again.joints, f.joints, "at {} s", f.t_secs);
        }
    }

    #[cfg(feature = "simulator")]
    #[test]
    fn a_capture_solved_with_inputs_keeps_what_the_ik_was_given() {
        let (capture, model) = simulated(8.0);
        let window = Some((0.5, 2.5));
        let (frames, outcome) = solve_capture(&capture, &model, window, &mut |_| {});
        let solved = solve_capture_with_inputs(&capture, &model, window, &mut |_| {});
        // Keeping the inputs changes nothing of the solve.
        assert_eq!(solved.frames, frames);
        assert_eq!(solved.calibration, outcome);
        assert!(frames.len() > 1000, "{} frames", frames.len());
        let calibrated = outcome.and_then(|o| o.model).unwrap();
        check_inputs(&solved, &calibrated);
        // The readings, not the solved pose: the forearm sensors' orientations differ from
        // the solved segments' through the mounts, as sensors do.
        let f = &solved.frames[500];
        let i = &solved.inputs[500];
        let s = Segment::ForearmR;
        let through_mount = calibrated.world_from_segment(s, &i.world_from_sensor[s]);
        assert!(through_mount.angle_to(&f.world_from_segment()[s]) < 0.2);
        assert!(i.world_from_sensor[s].angle_to(&f.world_from_segment()[s]) > 0.3);
        // Without being asked, nothing is kept.
        assert!(
            solve_with(&capture, &model, None, false, &mut |_| {})
                .1
                .is_empty()
        );
    }

    #[cfg(feature = "simulator")]
    #[test]
    fn a_parallel_solve_keeps_the_inputs_of_every_piece() {
        let (capture, model) = simulated(4.0 * PARALLEL_WARMUP_SECS * 2.0 + 1.0);
        let (frames, _) = solve_capture_parallel(&capture, &model, None, 2);
        let solved = solve_capture_parallel_with_inputs(&capture, &model, None, 2);
        assert_eq!(solved.frames, frames);
        assert_eq!(solved.inputs.len(), frames.len());
        assert!(solved.inputs.windows(2).all(|w| w[0].t_secs < w[1].t_secs));
        // Each piece's inputs are its frames' (a piece's solver starts cold, so the joints
        // are compared piece by piece in the serial check above, times here).
        for (f, i) in solved.frames.iter().zip(&solved.inputs) {
            assert_eq!(f.t_secs, i.t_secs);
        }
    }

    #[test]
    fn an_opensense_sto_y_up_solves_to_the_joints_that_made_it() {
        let model = BodyModel::from_height(1.7).unwrap();
        // The sensors are strapped at angles the nominal model does not know (the trunk ones
        // straight, which is what the calibration takes the heading from).
        let true_mounts = SegmentMap::from_fn(|s| match s {
            Segment::Pelvis | Segment::Torso => Quat::identity(),
            _ => so3::exp_quat(&Vec3::new(0.3, -0.2 + 0.1 * s.index() as f64, 1.1)),
        });
        let truth_model = model.with_mounts(true_mounts);
        let facing = so3::exp_quat(&Vec3::new(0.0, 0.0, 0.4));
        // ubk's z-up world into OpenSim's y-up ground: y_opensim = z, z_opensim = −y.
        let y_from_z = so3::exp_quat(&Vec3::new(-core::f64::consts::FRAC_PI_2, 0.0, 0.0));
        let mut text = String::from(
            "DataRate=100.000000\nDataType=Quaternion\nversion=3\nOpenSimVersion=4.4\nendheader\n",
        );
        let columns: Vec<&str> = Segment::ALL
            .iter()
            .map(|s| default_sto_column(*s))
            .collect();
        text.push_str(&format!("time\t{}\n", columns.join("\t")));
        let n = 600;
        for i in 0..n {
            let t = i as f64 * 0.01;
            let pose = forward(&truth_model, &facing, &truth_at(t));
            let mut row = format!("{t:.4}");
            for s in Segment::ALL {
                let sensor = truth_model.world_from_sensor(s, &pose.world_from_segment[s]);
                row.push('\t');
                row.push_str(&cell(&(y_from_z * sensor)));
            }
            text.push_str(&row);
            text.push('\n');
        }
        let names = SegmentMap::from_fn(|s| default_sto_column(s).to_string());
        let rows = read_sto(&text, &names, UpAxis::Y).unwrap();
        assert_eq!(rows.len(), n);
        let (frames, outcome) = solve_rows(&rows, &model, Some((0.0, 0.9)), &mut |_| {});
        let outcome = outcome.unwrap();
        assert!(outcome.still);
        assert!(
            (outcome.heading_rad - 0.4).abs() < 1e-6,
            "{}",
            outcome.heading_rad
        );
        let mut worst = 0.0_f64;
        for f in frames.iter().filter(|f| f.t_secs > 1.0) {
            let truth = truth_at(f.t_secs).to_array();
            for (a, b) in f.joints.to_array().iter().zip(truth) {
                worst = worst.max((a - b).abs());
            }
        }
        assert!(worst < 1e-4, "worst joint error {worst} rad");
        // Read as z up, the same file puts gravity sideways: the result is not the truth.
        let wrong = read_sto(&text, &names, UpAxis::Z).unwrap();
        let (frames, outcome) = solve_rows(&wrong, &model, Some((0.0, 0.9)), &mut |_| {});
        assert!(outcome.is_some());
        assert!(frames.iter().all(|f| f.joints.is_finite()));
    }
}
