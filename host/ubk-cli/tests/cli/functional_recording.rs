//! `ubk solve` runs the functional elbow step on recordings, not only on `.sto` files: a
//! simulated take whose subject has a carrying angle the default model lacks, with a still
//! start and then the functional motion (elbows bent and straightened while the upper arms
//! swing). The step must find the true elbow axes, the solve with them must beat the one
//! without, and `--save-model` must write them; a take without elbow motion falls back and
//! says so; an uncalibrated recording says why the step did not run.

use crate::support;
use std::path::Path;
use support::{solve_stderr as solve, workdir};
use ubk_core::model::{BodyModel, Side};
use ubk_core::so3;
use ubk_core::types::Vec3;
use ubk_host::capture::Capture;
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

/// Simulates script (b) (the elbows stay straight) for `secs`, with the functional motion
/// directed from the end of the still start when `elbow_motion`; writes the recording to
/// `path` with the nominal strap orientations as its body model (as `ubk record` on the
/// simulator does) and no calibration. Returns the elbow truth.
fn simulate(path: &Path, secs: f64, elbow_motion: bool) -> ElbowTruth {
    let mut config = RigConfig::realistic(MotionScript::ArmStill, 4);
    config.autostart = true;
    let mut rig = Rig::new(&config).expect("rig");
    let defaults = rig.subject.model;
    for side in Side::ALL {
        rig.subject.model.arms[side].elbow_axis_in_upper_arm = true_axis(side);
    }
    let mut arrivals = Vec::new();
    let mut due = Vec::new();
    for (i, b) in rig.boards.iter_mut().enumerate() {
        b.announce(0.0);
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
    let run = OfflineRun {
        arrivals,
        truth: Vec::new(),
        true_model: rig.subject.model,
    };
    let mut capture = Capture::from_simulation(&run);
    let nominal = ubk_sim::subject::nominal_placements(&defaults);
    capture.body_model = Some(defaults.with_mounts(nominal.map(|_, p| p.segment_from_sensor)));
    capture.write(path).expect("write the recording");
    truth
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
