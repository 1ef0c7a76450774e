//! `ubk record --simulate` with the whole live calibration: the N-pose, the T-pose and the
//! functional step, which the simulated subject follows (it takes each pose asked for and
//! makes the elbow motion). The take records the calibrated model; the report names both
//! poses and each elbow's functional result.

mod support;
use std::process::Command;
use support::workdir;
use ubk_core::model::{BodyModel, Segment, Side};
use ubk_core::types::Vec3;
use ubk_host::capture::Capture;
use ubk_sim::motion::MotionScript;
use ubk_sim::rig::{Rig, RigConfig};

const UBK: &str = env!("CARGO_BIN_EXE_ubk");
const SEED: u64 = 7;

#[test]
fn record_on_the_simulator_with_n_t_and_the_functional_step() {
    let dir = workdir("nt_functional");
    let out = dir.join("take.ubkrec");
    let seed = SEED.to_string();
    let record = Command::new(UBK)
        .args(["record", "--simulate", "b", "--seed", &seed])
        .args(["--calibrate", "1", "--calibration", "nt+functional"])
        .args(["--secs", "2", "--connect-timeout", "10", "--out"])
        .arg(&out)
        .output()
        .expect("ubk record runs");
    let log = String::from_utf8_lossy(&record.stderr);
    assert!(record.status.success(), "ubk record failed:\n{log}");
    // Both poses and the motion, in order, then the result of each.
    let steps = [
        "step 1 of 3 (N-pose)",
        "step 2 of 3 (T-pose)",
        "step 3 of 3 (elbow motion)",
    ];
    let at: Vec<usize> = steps
        .iter()
        .map(|s| log.find(s).unwrap_or_else(|| panic!("no {s:?} in:\n{log}")))
        .collect();
    assert!(at.windows(2).all(|w| w[0] < w[1]), "{log}");
    assert!(log.contains("calibrated: subject heading"), "{log}");
    for arm in ["right", "left"] {
        assert!(
            log.contains(&format!("functional: {arm} elbow axis in the upper arm (")),
            "{log}"
        );
    }

    // The recording carries the calibrated model the report describes: each mount turned
    // from the nominal strap by the correction reported, each elbow on the functional axis
    // reported (not the default one). How close they come to the simulator's truth is
    // bounded by the pose error the virtual subject holds each pose with (5° rms per joint
    // angle by default, drawn from the seed): a few degrees, up to about 10° for an arm
    // whose draw was large.
    let capture = Capture::read(&out).expect("read the recording");
    let nominal = capture.body_model.expect("the model recorded with");
    let calibrated = capture.calibrated_model.expect("a calibrated model");
    let truth = Rig::new(&RigConfig::realistic(MotionScript::ArmStill, SEED))
        .expect("rig")
        .subject
        .model;
    for s in Segment::ALL {
        let reported = number_after(&log, &format!("{:<12} mount corrected by ", s.name()));
        let turned = nominal.segment_from_sensor[s]
            .angle_to(&calibrated.segment_from_sensor[s])
            .to_degrees();
        assert!(
            (turned - reported).abs() < 0.06,
            "{s}: {turned:.2}° vs {reported}°"
        );
        let off = calibrated.segment_from_sensor[s]
            .angle_to(&truth.segment_from_sensor[s])
            .to_degrees();
        assert!(off < 15.0, "{s}: mount {off:.1}° off the truth");
    }
    let default = BodyModel::from_height(1.75).expect("model");
    for (side, arm) in [(Side::Right, "right"), (Side::Left, "left")] {
        let axis = calibrated.arms[side].elbow_axis_in_upper_arm;
        let reported = axis_after(
            &log,
            &format!("functional: {arm} elbow axis in the upper arm ("),
        );
        assert!(
            (axis - reported).amax() < 6e-4,
            "{arm}: {axis:?} vs {reported:?}"
        );
        let want = default.arms[side].elbow_axis_in_upper_arm;
        assert_ne!(
            axis, want,
            "{arm}: the functional step left the default axis"
        );
        let off = axis.angle(&want).to_degrees();
        assert!(off < 15.0, "{arm}: elbow axis {off:.1}° off the truth");
    }

    // Solved offline, the recording's own calibration makes the functional step meaningful.
    let solve = Command::new(UBK)
        .arg("solve")
        .arg(&out)
        .arg("--out")
        .arg(dir.join("take.csv"))
        .output()
        .expect("ubk solve runs");
    let report = String::from_utf8_lossy(&solve.stderr);
    assert!(solve.status.success(), "{report}");
    assert!(!report.contains("functional: not run"), "{report}");
    assert_eq!(report.matches("functional: ").count(), 2, "{report}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The number (degrees) right after `prefix` in `log`.
fn number_after(log: &str, prefix: &str) -> f64 {
    log.split(prefix)
        .nth(1)
        .and_then(|rest| rest.split('°').next())
        .and_then(|x| x.trim().parse().ok())
        .unwrap_or_else(|| panic!("no number after {prefix:?} in:\n{log}"))
}

/// The vector `x, y, z)` right after `prefix` in `log`.
fn axis_after(log: &str, prefix: &str) -> Vec3 {
    let v: Vec<f64> = log
        .split(prefix)
        .nth(1)
        .and_then(|rest| rest.split(')').next())
        .map(|inside| {
            inside
                .split(',')
                .filter_map(|x| x.trim().parse().ok())
                .collect()
        })
        .unwrap_or_default();
    assert_eq!(v.len(), 3, "no axis after {prefix:?} in:\n{log}");
    Vec3::new(v[0], v[1], v[2])
}
