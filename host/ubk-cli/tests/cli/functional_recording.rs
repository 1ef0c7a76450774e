//! `ubk solve` runs the functional elbow step on recordings, not only on `.sto` files: a
//! simulated take whose subject has a carrying angle the default model lacks, with a still
//! start and then the functional motion (elbows bent and straightened while the upper arms
//! swing). The step must find the true elbow axes, the solve with them must beat the one
//! without, and `--save-model` must write them; a take without elbow motion falls back and
//! says so; an uncalibrated recording says why the step did not run. A take recorded with
//! the boards' raw stream takes the axes from the gyros, which a heading drifting at one
//! board does not touch; one without says that it used the orientations.

use crate::support;
use std::path::Path;
use support::{solve_stderr as solve, workdir};
use ubk_core::model::{BodyModel, Segment, SegmentMap, Side};
use ubk_core::so3;
use ubk_core::types::{Quat, Vec3};
use ubk_host::capture::Capture;
use ubk_proto::{
    Action, Command, Decoder, MAX_FRAME_LEN, Message, Quaternion, Streams, encode_frame,
};
use ubk_sim::motion::{Direction, MotionScript, STATIC_SECS};
use ubk_sim::rig::{Arrival, OfflineRun, Rig, RigConfig};

/// The subject's carrying angle, degrees (the forearm angles away from the body).
const CARRYING_DEG: f64 = 12.0;
/// Seconds of the functional motion after the still start.
const MOTION_SECS: f64 = 10.0;
/// The calibration window, inside the still start.
const WINDOW: &str = "0.5,2.5";

/// The true elbow axis of `side` in the upper-arm frame: the default axis tilted by the
/// carrying angle.
fn true_axis(side: Side) -> Vec3 {
    let carrying = -side.lateral_sign() * CARRYING_DEG.to_radians();
    so3::exp_quat(&Vec3::new(carrying, 0.0, 0.0)) * -Vec3::y()
}

/// The true elbow angle (rad) per side at every simulated tick (200 Hz from 0).
type ElbowTruth = Vec<[f64; 2]>;

/// How a simulated take is recorded beyond its motion.
#[derive(Debug, Clone, Copy, Default)]
struct Recorded {
    /// The boards also stream their raw sensor readings (`ubk record --raw`).
    raw: bool,
    /// The right forearm board's orientations turn about the vertical at this rate from the
    /// end of the still start, °/s (a heading drifting at one board: a disturbed
    /// magnetometer, 6D fusion). Its raw readings are left as they are.
    right_forearm_heading_drift_deg_s: f64,
}

/// One framed message.
fn frame(message: &Message) -> Vec<u8> {
    let mut buf = [0u8; MAX_FRAME_LEN];
    let n = encode_frame(message, &mut buf).expect("encode");
    buf[..n].to_vec()
}

/// `bytes` (whole frames) with every orientation sample turned about the world's vertical
/// by `yaw_rad` first: `R_z(yaw) ⊗ q`.
fn turned_samples(bytes: &[u8], yaw_rad: f64) -> Vec<u8> {
    let (c, s) = ((0.5 * yaw_rad).cos(), (0.5 * yaw_rad).sin());
    let mut decoder = Decoder::new();
    let mut input = bytes;
    let mut out = Vec::new();
    while let Some(m) = decoder.feed(&mut input) {
        let mut m = m.expect("a frame the simulator wrote");
        if let Message::Sample(sample) = &mut m {
            let [w, x, y, z] = sample.world_from_sensor.unpack().to_wxyz().map(f64::from);
            let turned = [c * w - s * z, c * x - s * y, c * y + s * x, c * z + s * w];
            sample.world_from_sensor = Quaternion::from_wxyz(turned.map(|v| v as f32))
                .pack()
                .expect("a unit quaternion");
        }
        out.extend(frame(&m));
    }
    out
}

/// Simulates script (b) (the elbows stay straight) for `secs`, with the functional motion
/// directed from the end of the still start when `elbow_motion`; writes the recording to
/// `path` with the nominal strap orientations as its body model (as `ubk record` on the
/// simulator does) and no calibration. Returns the elbow truth.
fn simulate(path: &Path, secs: f64, elbow_motion: bool) -> ElbowTruth {
    simulate_recorded(path, secs, elbow_motion, Recorded::default()).0
}

/// [`simulate`], recorded as `recorded` says; also returns the true mounts
/// (`segment_from_sensor`).
fn simulate_recorded(
    path: &Path,
    secs: f64,
    elbow_motion: bool,
    recorded: Recorded,
) -> (ElbowTruth, SegmentMap<Quat>) {
    let mut config = RigConfig::realistic(MotionScript::ArmStill, 4);
    // With the raw stream the boards wait for the recorder's command, as `ubk record --raw`
    // sends it.
    config.autostart = !recorded.raw;
    let mut rig = Rig::new(&config).expect("rig");
    let defaults = rig.subject.model;
    for side in Side::ALL {
        rig.subject.model.arms[side].elbow_axis_in_upper_arm = true_axis(side);
    }
    let mounts = rig.subject.placements.map(|_, p| p.segment_from_sensor);
    let mut arrivals = Vec::new();
    let mut due = Vec::new();
    let start = Message::Command(Command {
        id: 1,
        action: Action::StartStreaming {
            rate_hz: 200,
            streams: Streams::ORIENTATION | Streams::RAW | Streams::STATUS,
        },
    });
    for (i, b) in rig.boards.iter_mut().enumerate() {
        b.announce(0.0);
        if recorded.raw {
            b.receive(&frame(&start), 0.0);
        }
        b.take_due(f64::INFINITY, &mut due);
        arrivals.extend(due.drain(..).map(|frame| Arrival { board: i, frame }));
    }
    let mut truth = Vec::new();
    let mut directed = !elbow_motion;
    while rig.now_secs() < secs {
        if !directed && rig.now_secs() >= STATIC_SECS {
            rig.direct(Direction::ElbowMotion { secs: MOTION_SECS });
            directed = true;
        }
        let (t, _) = rig.tick();
        truth.push([t.pose.joints.elbow_rad.right, t.pose.joints.elbow_rad.left]);
    }
    for (i, b) in rig.boards.iter_mut().enumerate() {
        b.take_due(f64::INFINITY, &mut due);
        arrivals.extend(due.drain(..).map(|frame| Arrival { board: i, frame }));
    }
    arrivals.sort_by(|a, b| a.frame.at_secs.total_cmp(&b.frame.at_secs));
    let drift = recorded.right_forearm_heading_drift_deg_s.to_radians();
    if drift != 0.0 {
        for a in &mut arrivals {
            let t = a.frame.at_secs - STATIC_SECS;
            if a.board == Segment::ForearmR.index() && t > 0.0 {
                a.frame.bytes = turned_samples(&a.frame.bytes, drift * t);
            }
        }
    }
    let run = OfflineRun {
        arrivals,
        truth: Vec::new(),
        true_model: rig.subject.model,
    };
    let mut capture = Capture::from_simulation(&run);
    let nominal = ubk_sim::subject::nominal_placements(&defaults);
    capture.body_model = Some(defaults.with_mounts(nominal.map(|_, p| p.segment_from_sensor)));
    capture.write(path).expect("write the recording");
    (truth, mounts)
}

/// RMS elbow-angle error (deg) of a solved CSV over the functional motion.
fn elbow_rms_deg(csv: &Path, truth: &ElbowTruth) -> f64 {
    let text = std::fs::read_to_string(csv).expect("read csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("no column {name}"))
    };
    let (t_col, right, left) = (col("time_s"), col("elbow_r_rad"), col("elbow_l_rad"));
    // The host's clock runs the link's mean delay behind the subject's.
    let lag = RigConfig::realistic(MotionScript::ArmStill, 4)
        .link
        .delay_mean_secs;
    let (mut sq, mut n) = (0.0, 0usize);
    for line in lines {
        let v: Vec<f64> = line
            .split(',')
            .map(|x| x.parse().unwrap_or(f64::NAN))
            .collect();
        let t = v[t_col] - lag;
        // The motion blends in over a second and out over the last one.
        if !(STATIC_SECS + 1.0..STATIC_SECS + MOTION_SECS - 1.0).contains(&t) {
            continue;
        }
        let Some(truth) = truth.get((t / ubk_sim::board::SENSOR_PERIOD_SECS).round() as usize)
        else {
            continue;
        };
        sq += (v[right] - truth[0]).powi(2) + (v[left] - truth[1]).powi(2);
        n += 2;
    }
    assert!(n > 1000, "only {n} elbow samples compared");
    (sq / n as f64).sqrt().to_degrees()
}

/// The report line of one arm's functional step.
fn line<'a>(report: &'a str, arm: &str) -> &'a str {
    report
        .lines()
        .find(|l| l.starts_with(&format!("functional: {arm} elbow")))
        .unwrap_or_else(|| panic!("no functional line for the {arm} arm:\n{report}"))
}

#[test]
fn a_recording_with_elbow_motion_recovers_the_carrying_angle() {
    let dir = workdir("motion");
    let rec = dir.join("take.ubkrec");
    let truth = simulate(&rec, STATIC_SECS + MOTION_SECS + 1.0, true);

    let without = dir.join("without.csv");
    let report = solve(
        &rec,
        &without,
        &["--calibrate", WINDOW, "--no-functional", "--per-frame"],
    );
    assert!(!report.contains("functional:"), "{report}");
    let without_deg = elbow_rms_deg(&without, &truth);

    let with = dir.join("with.csv");
    let saved = dir.join("estimated.toml");
    let report = solve(
        &rec,
        &with,
        &[
            "--calibrate",
            WINDOW,
            "--per-frame",
            "--save-model",
            saved.to_str().expect("path"),
        ],
    );
    let with_deg = elbow_rms_deg(&with, &truth);
    for arm in ["right", "left"] {
        let l = line(&report, arm);
        assert!(l.contains("elbow axis in the upper arm ("), "{report}");
        // Recorded without the raw stream: from the orientations, and it says why.
        assert!(
            l.contains("; from the orientations: in the upper-arm sensor (")
                && l.contains("no raw gyro stream"),
            "{l}"
        );
        // One clean sentence (the line once carried the source's indentation).
        assert!(!l.contains("  "), "{l:?}");
        // "…), 12.3° from the model's": the carrying angle, found.
        let change: f64 = l
            .split("), ")
            .nth(1)
            .and_then(|rest| rest.split('°').next())
            .and_then(|x| x.parse().ok())
            .unwrap_or_else(|| panic!("no angle in {l:?}"));
        assert!(
            (change - CARRYING_DEG).abs() < 3.0,
            "{arm}: {change}° from the model's axis, the truth is {CARRYING_DEG}°"
        );
    }
    assert!(
        with_deg < without_deg,
        "elbow RMS {with_deg:.2}° with the functional step, {without_deg:.2}° without"
    );
    eprintln!("elbow RMS {with_deg:.2}° with the functional step, {without_deg:.2}° without");

    // The saved model carries the estimated axes.
    let text = std::fs::read_to_string(&saved).expect("saved model");
    let file: ubk_core::model::file::BodyModelFile = toml::from_str(&text).expect("toml");
    let model = file.to_model().expect("model");
    let default = BodyModel::from_height(1.75).expect("model");
    for side in Side::ALL {
        let got = model.arms[side].elbow_axis_in_upper_arm;
        // The static pose's arm mounts carry each board's few degrees of heading offset
        // (9D fusion), and the axis is expressed through them: a few degrees remain.
        let off = got.angle(&true_axis(side)).to_degrees();
        let default_off = default.arms[side]
            .elbow_axis_in_upper_arm
            .angle(&true_axis(side))
            .to_degrees();
        eprintln!("{side:?}: saved axis {off:.1}° off the truth (the default {default_off:.1}°)");
        assert!(
            off < 4.0 && off < 0.4 * default_off,
            "{side:?}: saved axis {got:?}, {off:.1}° off the truth (the default {default_off:.1}°)"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_recording_without_elbow_motion_keeps_the_model_and_says_so() {
    let dir = workdir("still");
    let rec = dir.join("take.ubkrec");
    simulate(&rec, 8.0, false);
    let out = dir.join("out.csv");
    let saved = dir.join("model.toml");
    let report = solve(
        &rec,
        &out,
        &[
            "--calibrate",
            WINDOW,
            "--per-frame",
            "--save-model",
            saved.to_str().expect("path"),
        ],
    );
    for arm in ["right", "left"] {
        let l = line(&report, arm);
        assert!(
            l.contains("keeps the model's axis and the static mounts")
                && l.contains("moved too little"),
            "{l}"
        );
    }
    let text = std::fs::read_to_string(&saved).expect("saved model");
    let file: ubk_core::model::file::BodyModelFile = toml::from_str(&text).expect("toml");
    let model = file.to_model().expect("model");
    let default = BodyModel::from_height(1.75).expect("model");
    for side in Side::ALL {
        assert!(
            (model.arms[side].elbow_axis_in_upper_arm - default.arms[side].elbow_axis_in_upper_arm)
                .norm()
                < 1e-9
        );
    }

    // Without any calibration the step has no static mounts to start from: it says so.
    let report = solve(&rec, &out, &["--per-frame"]);
    assert!(
        report.contains("functional: not run: the mounts are not calibrated"),
        "{report}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The three numbers of the first `(x, y, z)` after `label` in `l`.
fn vector_after(l: &str, label: &str) -> Vec3 {
    let v: Vec<f64> = l
        .split(label)
        .nth(1)
        .and_then(|rest| rest.strip_prefix('('))
        .and_then(|rest| rest.split(')').next())
        .map(|x| x.split(',').filter_map(|c| c.trim().parse().ok()).collect())
        .unwrap_or_default();
    assert_eq!(v.len(), 3, "no vector after {label:?} in {l:?}");
    Vec3::new(v[0], v[1], v[2])
}

/// The largest error (deg) of the axes an arm's line reports in its two sensors' frames
/// against the truth, their common sign free (the report pairs them: a flip of one alone
/// is an error of about 180°).
fn sensor_axes_error_deg(l: &str, side: Side, mounts: &SegmentMap<Quat>) -> f64 {
    let got_a = vector_after(l, "in the upper-arm sensor ");
    let got_b = vector_after(l, "in the forearm sensor ");
    let want_a = mounts[side.upper_arm()].inverse() * true_axis(side);
    let want_b = mounts[side.forearm()].inverse() * true_axis(side);
    let sign = got_a.dot(&want_a).signum();
    got_a
        .angle(&(want_a * sign))
        .max(got_b.angle(&(want_b * sign)))
        .to_degrees()
}

/// The gyro form recovers the true elbow axis in both sensors' frames within this (deg).
/// What limits it is the simulator's realistic gyro: each axis's own scale error (2 % rms,
/// which turns a measured rate by up to a degree or two), 1.2 °/s quantisation, noise and
/// residual bias, and the pairing of two boards' readings taken at different instants.
/// Seed 4 gives 1.0° (right) and 2.2° (left).
const GYRO_AXIS_TOLERANCE_DEG: f64 = 3.0;

#[test]
fn a_recording_with_the_raw_stream_takes_the_axes_from_the_gyros() {
    let dir = workdir("raw");
    let rec = dir.join("take.ubkrec");
    let (_, mounts) = simulate_recorded(
        &rec,
        STATIC_SECS + MOTION_SECS + 1.0,
        true,
        Recorded {
            raw: true,
            ..Recorded::default()
        },
    );
    let out = dir.join("out.csv");
    let report = solve(&rec, &out, &["--calibrate", WINDOW, "--per-frame"]);
    for side in Side::ALL {
        let l = line(&report, if side == Side::Right { "right" } else { "left" });
        assert!(l.contains("; from the gyros: "), "{l}");
        let error = sensor_axes_error_deg(l, side, &mounts);
        eprintln!("{side:?}: gyro axes {error:.2}° off the truth: {l}");
        assert!(
            error < GYRO_AXIS_TOLERANCE_DEG,
            "{side:?}: {error:.2}°: {l}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_heading_drifting_at_one_board_leaves_the_gyro_axes_true() {
    let dir = workdir("drift");
    let rec = dir.join("take.ubkrec");
    let (_, mounts) = simulate_recorded(
        &rec,
        STATIC_SECS + MOTION_SECS + 1.0,
        true,
        Recorded {
            raw: true,
            right_forearm_heading_drift_deg_s: 4.0,
        },
    );
    let out = dir.join("out.csv");
    let report = solve(&rec, &out, &["--calibrate", WINDOW, "--per-frame"]);
    let l = line(&report, "right");
    assert!(l.contains("; from the gyros: "), "{l}");
    let error = sensor_axes_error_deg(l, Side::Right, &mounts);
    assert!(error < GYRO_AXIS_TOLERANCE_DEG, "{error:.2}°: {l}");
    // The orientation form, from the same take, is far off (or gives no axis at all).
    let orientation_off: f64 = l
        .split("(the orientations' estimate is ")
        .nth(1)
        .and_then(|rest| rest.split('°').next())
        .and_then(|x| x.parse().ok())
        .unwrap_or(f64::INFINITY);
    eprintln!("gyro axes {error:.2}° off the truth, the orientations' {orientation_off:.1}°");
    assert!(
        orientation_off > 5.0 || l.contains("(the orientations gave no estimate)"),
        "{l}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
