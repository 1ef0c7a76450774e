//! `ubk solve` smooths offline input by default; `--per-frame` gives exactly what the live
//! pipeline (the library's per-frame solve, exported) gives, for `.sto` files and recordings.

use crate::support;
use support::{solve_ok as solve, workdir};
use ubk_core::kinematics::{JointVariables, forward};
use ubk_core::model::{BodyModel, Segment, SegmentMap, Sides};
use ubk_core::so3;
use ubk_core::types::Vec3;
use ubk_host::capture::Capture;
use ubk_host::export::export_file;
use ubk_host::offline::{solve_capture, solve_rows};
use ubk_host::sto::{UpAxis, default_sto_column, read_sto};
use ubk_sim::motion::MotionScript;
use ubk_sim::rig::{OfflineRun, RigConfig};
use ubk_sim::rng::SimRng;

/// A 100 Hz OpenSense `.sto` (y up) of a smooth motion with 2° of white orientation noise.
fn noisy_sto(model: &BodyModel) -> String {
    let mut rng = SimRng::new(21);
    let y_from_z = so3::exp_quat(&Vec3::new(-std::f64::consts::FRAC_PI_2, 0.0, 0.0));
    let columns: Vec<&str> = Segment::ALL
        .iter()
        .map(|s| default_sto_column(*s))
        .collect();
    let mut text = format!(
        "DataRate=100.000000\nDataType=Quaternion\nversion=3\nOpenSimVersion=4.4\nendheader\ntime\t{}\n",
        columns.join("\t")
    );
    for k in 0..800 {
        let t = k as f64 * 0.01;
        let q = JointVariables {
            waist: Vec3::new(0.1 * t.sin(), 0.1, 0.0),
            shoulder: Sides::from_fn(|_| Vec3::new(0.3 * (0.9 * t).sin(), -0.5, 0.2)),
            elbow_rad: Sides::from_fn(|_| 1.0 + 0.6 * (1.3 * t).sin()),
        };
        let pose = forward(model, &ubk_core::types::Quat::identity(), &q);
        text.push_str(&format!("{t:.4}"));
        for s in Segment::ALL {
            let w = model.world_from_sensor(s, &pose.world_from_segment[s])
                * so3::exp_quat(&rng.normal3(2f64.to_radians()));
            let w = y_from_z * w;
            text.push_str(&format!("\t{:.9},{:.9},{:.9},{:.9}", w.w, w.i, w.j, w.k));
        }
        text.push('\n');
    }
    text
}

#[test]
fn per_frame_sto_is_the_library_solve_bit_for_bit_and_the_default_smooths() {
    let dir = workdir("sto");
    let model = BodyModel::from_height(1.75).unwrap();
    let input = dir.join("take.sto");
    std::fs::write(&input, noisy_sto(&model)).unwrap();
    let (per_frame, smoothed) = (dir.join("per_frame.csv"), dir.join("smoothed.csv"));
    solve(&input, &per_frame, &["--per-frame"]);
    let result = solve(&input, &smoothed, &[]);
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(stderr.contains("smoother: 800 frames smoothed"), "{stderr}");

    // What `ubk solve` did before the smoother: read, solve every row, export.
    let text = std::fs::read_to_string(&input).unwrap();
    let names = SegmentMap::from_fn(|s| default_sto_column(s).to_string());
    let rows = read_sto(&text, &names, UpAxis::Y).unwrap();
    let (frames, _) = solve_rows(&rows, &model, None, &mut |_| {});
    let expected = dir.join("expected.csv");
    export_file(&expected, &frames, &model, &mut |_| {}).unwrap();
    assert_eq!(
        std::fs::read(&per_frame).unwrap(),
        std::fs::read(&expected).unwrap()
    );
    let (a, b) = (
        std::fs::read_to_string(&per_frame).unwrap(),
        std::fs::read_to_string(&smoothed).unwrap(),
    );
    assert_ne!(a, b);
    assert_eq!(a.lines().count(), b.lines().count());
}

#[test]
fn per_frame_recording_is_the_library_solve_bit_for_bit() {
    let dir = workdir("recording");
    let config = RigConfig::realistic(MotionScript::ForearmRaise, 12);
    let run = OfflineRun::generate(&config, Some(6.0)).expect("simulated run");
    let input = dir.join("take.ubkrec");
    Capture::from_simulation(&run).write(&input).unwrap();
    let (per_frame, smoothed) = (dir.join("per_frame.csv"), dir.join("smoothed.csv"));
    solve(&input, &per_frame, &["--per-frame", "--threads", "1"]);
    let result = solve(&input, &smoothed, &[]);
    assert!(String::from_utf8_lossy(&result.stderr).contains("smoother: "));

    let capture = Capture::read(&input).unwrap();
    let model = capture
        .calibrated_model
        .or(capture.body_model)
        .unwrap_or_else(|| BodyModel::from_height(1.75).unwrap());
    let (frames, _) = solve_capture(&capture, &model, None, &mut |_| {});
    let expected = dir.join("expected.csv");
    export_file(&expected, &frames, &model, &mut |_| {}).unwrap();
    assert_eq!(
        std::fs::read(&per_frame).unwrap(),
        std::fs::read(&expected).unwrap()
    );
    let b = std::fs::read_to_string(&smoothed).unwrap();
    let a = std::fs::read_to_string(&per_frame).unwrap();
    assert_eq!(a.lines().count(), b.lines().count());
    // Times are kept as solved.
    let first_column = |s: &str| -> Vec<String> {
        s.lines()
            .map(|l| l.split(',').next().unwrap_or("").to_string())
            .collect()
    };
    assert_eq!(first_column(&a), first_column(&b));
}
