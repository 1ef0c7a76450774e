//! `ubk solve --calibrate` on an OpenSense-style `.sto` as a new user would make one: six
//! sensors at arbitrary mounts, a 2 s still neutral pose, an elbow with a carrying angle and
//! 0–5° of orientation noise per sample at 100 Hz. The solve from segment lengths alone (no
//! mounts, the default elbow axis) must come within 10 % (plus 0.2° / 0.2 cm for the
//! noise-free case) of the solve given the true mounts and axis.

use crate::support;
use std::path::Path;
use std::process::Command;
use support::{solve_stderr as solve, workdir};
use ubk_core::kinematics::{JointVariables, forward};
use ubk_core::model::{BodyModel, Segment, SegmentMap, Side, Sides};
use ubk_core::so3;
use ubk_core::types::{Quat, Vec3};
use ubk_sim::rng::Lcg;

const RATE_HZ: f64 = 100.0;
const TAKE_SECS: f64 = 14.0;
const STILL_SECS: f64 = 2.0;

/// The true subject: default lengths, a carrying angle, arbitrary mounts.
fn truth_model() -> BodyModel {
    let mut m = BodyModel::from_height(1.75).expect("model");
    for side in Side::ALL {
        // The forearm angles away from the body when straight: the axis tilts about x.
        let carrying = -side.lateral_sign() * 12f64.to_radians();
        m.arms[side].elbow_axis_in_upper_arm =
            so3::exp_quat(&Vec3::new(carrying, 0.0, 0.05)) * -Vec3::y();
    }
    let mut rng = Lcg(77);
    let mounts = SegmentMap::from_fn(|_| rng.rotation(2.0));
    m.with_mounts(mounts)
}

/// Still for [`STILL_SECS`], then arm and trunk motion with elbows bending 10–120°.
fn joints_at(t: f64) -> JointVariables {
    let m = (t - STILL_SECS).max(0.0);
    let ramp = (m / 1.0).min(1.0);
    JointVariables {
        waist: Vec3::new(
            0.08 * (0.5 * m).sin(),
            0.1 * (0.3 * m).sin(),
            0.15 * (0.4 * m).sin(),
        ) * ramp,
        shoulder: Sides::from_fn(|side| {
            let k = side.lateral_sign();
            Vec3::new(
                k * 0.5 * (1.0 - (0.6 * m).cos()),
                -0.7 * (0.45 * m).sin(),
                0.3 * (0.35 * m).sin(),
            ) * ramp
        }),
        elbow_rad: Sides::from_fn(|side| {
            let f = if side == Side::Right { 1.1 } else { 0.9 };
            ramp * 1.0 * (1.0 - (f * m).cos())
        }),
    }
}

/// Writes the `.sto` (OpenSim y-up ground, the subject facing +X) with `noise_deg` rms of
/// orientation noise per sample.
fn write_sto(path: &Path, model: &BodyModel, noise_deg: f64) {
    write_sto_pronating(path, model, noise_deg, 0.0);
}

/// The forearm's long axis in its segment frame: towards the wrist.
fn long_axis(model: &BodyModel, side: Side) -> Vec3 {
    model.arms[side].wrist_in_forearm_m.normalize()
}

/// [`write_sto`] with each forearm also turning about its long axis (pronation and
/// supination) by up to `pronation_deg` after the still start, at a frequency of its own.
fn write_sto_pronating(path: &Path, model: &BodyModel, noise_deg: f64, pronation_deg: f64) {
    let columns: Vec<&str> = Segment::ALL
        .iter()
        .map(|s| ubk_host::sto::default_sto_column(*s))
        .collect();
    let mut text = format!(
        "DataType=Quaternion\nendheader\ntime\t{}\n",
        columns.join("\t")
    );
    // ubk's z-up world into OpenSim's y-up ground: a −90° turn about x.
    let opensim_from_ubk = so3::exp_quat(&Vec3::new(-std::f64::consts::FRAC_PI_2, 0.0, 0.0));
    let mut rng = Lcg(5);
    let n = (TAKE_SECS * RATE_HZ) as usize;
    for k in 0..n {
        let t = k as f64 / RATE_HZ;
        let body = forward(model, &Quat::identity(), &joints_at(t));
        let mut pose = body.world_from_sensor(model);
        let m = (t - STILL_SECS).max(0.0);
        for (side, w) in [(Side::Right, 0.7), (Side::Left, 1.6)] {
            let fa = side.forearm();
            let beta = pronation_deg.to_radians() * (w * m).sin();
            pose[fa] = body.world_from_segment[fa]
                * so3::exp_quat(&(long_axis(model, side) * beta))
                * model.segment_from_sensor[fa];
        }
        text.push_str(&format!("{t:.2}"));
        for s in Segment::ALL {
            let q = opensim_from_ubk * pose[s] * rng.rotation(noise_deg.to_radians());
            text.push_str(&format!("\t{:.9},{:.9},{:.9},{:.9}", q.w, q.i, q.j, q.k));
        }
        text.push('\n');
    }
    std::fs::write(path, text).expect("write sto");
}

/// RMS elbow-angle error (deg) and wrist error (cm) of a solved CSV against the truth, from
/// the end of the still window.
fn errors(csv: &Path, model: &BodyModel) -> (f64, f64) {
    let text = std::fs::read_to_string(csv).expect("read csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("no column {name}"))
    };
    let (t_col, er, el) = (col("time_s"), col("elbow_r_rad"), col("elbow_l_rad"));
    let wr = [col("wrist_r_x_m"), col("wrist_r_y_m"), col("wrist_r_z_m")];
    let wl = [col("wrist_l_x_m"), col("wrist_l_y_m"), col("wrist_l_z_m")];
    let (mut elbow_sq, mut wrist_sq, mut n) = (0.0, 0.0, 0usize);
    for line in lines {
        let v: Vec<f64> = line
            .split(',')
            .map(|x| x.parse().unwrap_or(f64::NAN))
            .collect();
        let t = v[t_col];
        if t < STILL_SECS {
            continue;
        }
        let q = joints_at(t);
        let pose = forward(model, &Quat::identity(), &q);
        elbow_sq += (v[er] - q.elbow_rad.right).powi(2) + (v[el] - q.elbow_rad.left).powi(2);
        for (cols, side) in [(wr, Side::Right), (wl, Side::Left)] {
            let w = Vec3::new(v[cols[0]], v[cols[1]], v[cols[2]]);
            wrist_sq += (w - pose.wrist_in_world_m[side]).norm_squared();
        }
        n += 2;
    }
    assert!(n > 100, "too few frames compared");
    (
        (elbow_sq / n as f64).sqrt().to_degrees(),
        100.0 * (wrist_sq / n as f64).sqrt(),
    )
}

fn check(noise_deg: f64) {
    let dir = workdir(&format!("noise_{noise_deg}"));
    let truth = truth_model();
    let input = dir.join("take.sto");
    write_sto(&input, &truth, noise_deg);
    // The reference: the true mounts and elbow axes in a model file.
    let model_path = dir.join("truth.toml");
    let file = ubk_core::model::file::BodyModelFile::from_model(1.75, &truth);
    std::fs::write(&model_path, toml::to_string(&file).expect("toml")).expect("write model");
    let reference_out = dir.join("reference.csv");
    solve(
        &input,
        &reference_out,
        &[
            "--model",
            model_path.to_str().expect("path"),
            "--no-functional",
        ],
    );
    let (ref_elbow, ref_wrist) = errors(&reference_out, &truth);
    // The new user: segment lengths only, calibrate from the still start.
    let calibrated_out = dir.join("calibrated.csv");
    let saved = dir.join("estimated.toml");
    let report = solve(
        &input,
        &calibrated_out,
        &[
            "--calibrate",
            "0,2",
            "--save-model",
            saved.to_str().expect("path"),
        ],
    );
    assert!(report.contains("calibration: ok"), "{report}");
    assert!(report.contains("functional: right elbow axis"), "{report}");
    assert!(report.contains("functional: left elbow axis"), "{report}");
    // A hinge-only take: no two-axis part in the report.
    assert!(!report.contains("pronation"), "{report}");
    assert!(saved.exists());
    let (elbow, wrist) = errors(&calibrated_out, &truth);
    eprintln!(
        "noise {noise_deg}°: reference elbow {ref_elbow:.2}° wrist {ref_wrist:.2} cm; \
         calibrated elbow {elbow:.2}° wrist {wrist:.2} cm"
    );
    assert!(
        elbow <= 1.1 * ref_elbow + 0.2,
        "elbow {elbow} vs {ref_elbow}"
    );
    assert!(
        wrist <= 1.1 * ref_wrist + 0.2,
        "wrist {wrist} vs {ref_wrist}"
    );
}

#[test]
fn a_noise_free_sto_calibrates_to_the_true_solve() {
    check(0.0);
}

#[test]
fn an_sto_with_two_degrees_of_noise_calibrates_to_within_ten_percent() {
    check(2.0);
}

#[test]
fn an_sto_with_five_degrees_of_noise_calibrates_to_within_ten_percent() {
    check(5.0);
}

#[test]
fn a_pronating_forearm_in_an_sto_gets_the_functional_steps_pronation_line() {
    let dir = workdir("pronating");
    let truth = truth_model();
    let input = dir.join("take.sto");
    write_sto_pronating(&input, &truth, 1.0, 60.0);
    let out = dir.join("out.csv");
    let report = solve(&input, &out, &["--calibrate", "0,2"]);
    for (arm, side) in [("right", Side::Right), ("left", Side::Left)] {
        let line = report
            .lines()
            .find(|l| l.contains(&format!("functional: {arm} elbow axis")))
            .unwrap_or_else(|| panic!("no {arm} line: {report}"));
        // The elbow axis the step found, against the true one.
        let found: Vec<f64> = line
            .split_once("elbow axis in the upper arm (")
            .and_then(|(_, rest)| rest.split_once(')'))
            .map(|(v, _)| v.split(", ").filter_map(|x| x.parse().ok()).collect())
            .unwrap_or_default();
        assert_eq!(found.len(), 3, "{line}");
        let found = Vec3::new(found[0], found[1], found[2]);
        let want = truth.arms[side].elbow_axis_in_upper_arm;
        let error_deg = found.angle(&want).to_degrees();
        assert!(error_deg < 1.0, "{arm}: {error_deg}° {line}");
        assert!(
            line.contains("the forearm turned about its long axis too")
                && line.contains("pronation axis in the forearm sensor (")
                && line.contains("° from the flexion axis"),
            "{line}"
        );
    }
    assert!(out.exists());
}

#[test]
fn without_the_functional_step_the_carrying_angle_costs_accuracy() {
    // The test above can fail: without the functional step the same data miss by more.
    let dir = workdir("no_functional");
    let truth = truth_model();
    let input = dir.join("take.sto");
    write_sto(&input, &truth, 0.0);
    let out = dir.join("out.csv");
    solve(&input, &out, &["--calibrate", "0,2", "--no-functional"]);
    let (elbow, _) = errors(&out, &truth);
    assert!(
        elbow > 0.5,
        "elbow error {elbow}° without the functional step"
    );
}

#[test]
fn a_moving_calibration_window_is_refused_unless_overridden() {
    let dir = workdir("moving");
    let truth = truth_model();
    let input = dir.join("take.sto");
    write_sto(&input, &truth, 3.0);
    let out = dir.join("out.csv");
    let result = Command::new(env!("CARGO_BIN_EXE_ubk"))
        .args(["solve", input.to_str().expect("path"), "--out"])
        .arg(&out)
        .args(["--calibrate", "1.5,4"])
        .output()
        .expect("run ubk");
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert_eq!(result.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("1.5–4.0 s rejected: the subject moved"),
        "{stderr}"
    );
    assert!(!out.exists());
    let report = solve(&input, &out, &["--calibrate", "1.5,4", "--allow-motion"]);
    assert!(report.contains("used despite motion"), "{report}");
}
