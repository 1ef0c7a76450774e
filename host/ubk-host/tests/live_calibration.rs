//! The live session's calibration commands on the simulator, in real time: a calibration
//! plan the virtual subject follows (N-pose, N+T-pose with the functional step), one it
//! does not follow (it fails while the window runs, naming the sensor that moved), and a
//! board's sensor calibration run over the session's own port.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers: a failure should stop the test

use std::time::{Duration, Instant};
use ubk_core::model::BodyModel;
use ubk_host::calibration::ElbowHeading;
use ubk_host::live::{
    BoardRunPhase, CalibrationPlan, CalibrationPoses, CalibrationState, LinkState, LiveSession,
    SourceConfig,
};
use ubk_sim::motion::MotionScript;

fn start(script: MotionScript, seed: u64) -> LiveSession {
    let model = BodyModel::from_height(1.75).unwrap();
    let s = LiveSession::start(SourceConfig::Simulator { script, seed }, model).unwrap();
    let begun = Instant::now();
    while !s.boards().iter().all(|b| b.link == LinkState::Ok) || s.boards().len() < 6 {
        assert!(
            begun.elapsed() < Duration::from_secs(20),
            "{:?}",
            s.boards()
        );
        s.drain_frames();
        std::thread::sleep(Duration::from_millis(50));
    }
    s
}

/// Waits for the calibration to end; also returns the states seen on the way.
fn wait(s: &LiveSession, secs: f64) -> (CalibrationState, Vec<CalibrationState>) {
    let begun = Instant::now();
    let mut seen = Vec::new();
    loop {
        s.drain_frames();
        let state = s.calibration();
        if matches!(
            state,
            CalibrationState::Done(_) | CalibrationState::Failed(_)
        ) {
            return (state, seen);
        }
        seen.push(state);
        assert!(begun.elapsed().as_secs_f64() < secs, "{:?}", seen.last());
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn the_simulated_subject_follows_an_n_pose_calibration_while_its_script_moves() {
    // The random script never stands still: without the subject following, the window
    // would see it move.
    let s = start(MotionScript::Random { seed: 3 }, 5);
    let mut plan = CalibrationPlan::parse_steps("n").unwrap();
    plan.countdown_secs = 0.5;
    s.calibrate_plan(plan).unwrap();
    let (state, seen) = wait(&s, 20.0);
    let CalibrationState::Done(report) = state else {
        panic!("{state:?}");
    };
    assert!(report.heading_from_trunk_sensors);
    assert!(report.largest_drift_rad < 4f64.to_radians());
    assert!(report.functional.is_none());
    assert!(
        seen.iter()
            .any(|st| matches!(st, CalibrationState::Countdown { .. }))
    );
    assert!(
        seen.iter()
            .any(|st| matches!(st, CalibrationState::Collecting { .. }))
    );
}

#[test]
fn the_functional_step_after_an_n_pose_gives_both_elbow_axes_and_the_heading() {
    let s = start(MotionScript::ArmStill, 7);
    let mut plan = CalibrationPlan::parse_steps("n+functional").unwrap();
    plan.countdown_secs = 1.5;
    plan.functional_secs = 10.0;
    assert_eq!(plan.poses, CalibrationPoses::NPose);
    s.calibrate_plan(plan).unwrap();
    let (state, _) = wait(&s, 40.0);
    let CalibrationState::Done(report) = state else {
        panic!("{state:?}");
    };
    let functional = report.functional.expect("the functional step ran");
    for side in ubk_core::model::Side::ALL {
        let r = functional[side].as_ref().expect("an axis per elbow");
        assert!(r.axes.off_axis_ratio < 0.5, "{side:?}: {r:?}");
    }
    // The heading from both elbows: the simulated subject faces 40° (its trunk straps are
    // worn about 2° rms off, its boards' headings a degree or two apart).
    let Some(ElbowHeading::FromElbows { heading_rad, .. }) = report.functional_heading else {
        panic!("{:?}", report.functional_heading);
    };
    assert_eq!(report.heading_rad, heading_rad);
    assert!(
        (heading_rad.to_degrees() - 40.0).abs() < 4.0,
        "{}",
        heading_rad.to_degrees()
    );
    assert!(report.heading_source().contains("elbow axes"));
    // The model in use has the estimated elbow axes.
    let m = s.body_model();
    let right = functional.right.unwrap().calibration.axis_in_upper_arm;
    assert!((m.arms.right.elbow_axis_in_upper_arm - right).norm() < 1e-12);
}

#[test]
fn a_subject_that_does_not_follow_fails_during_the_hold_naming_the_sensor() {
    let s = start(MotionScript::Random { seed: 3 }, 5);
    s.set_subject_follows_calibration(false).unwrap();
    let plan = CalibrationPlan::single(ubk_host::live::CalibrationPose::Neutral, 8.0);
    let begun = Instant::now();
    s.calibrate(ubk_host::live::CalibrationPose::Neutral, plan.hold_secs)
        .unwrap();
    let (state, _) = wait(&s, 20.0);
    let CalibrationState::Failed(why) = state else {
        panic!("{state:?}");
    };
    assert!(
        begun.elapsed().as_secs_f64() < 6.0,
        "failed only after {:.1} s",
        begun.elapsed().as_secs_f64()
    );
    assert!(why.contains("sensor moved"), "{why}");
    assert!(
        ["pelvis", "torso", "upper-arm", "forearm"]
            .iter()
            .any(|n| why.contains(n)),
        "{why}"
    );
}

#[test]
fn a_board_sensor_calibration_runs_over_the_sessions_port() {
    let s = start(MotionScript::ArmStill, 11);
    s.calibrate_board_sensors(
        2,
        ubk_host::board_calibration::tumble_run::DEFAULT_MOTION_SECS,
    )
    .unwrap();
    let begun = Instant::now();
    let report = loop {
        s.drain_frames();
        let run = s.boards()[2].sensor_calibration.clone();
        match run.map(|r| r.phase) {
            Some(BoardRunPhase::Done(report)) => break report,
            Some(BoardRunPhase::Failed(why)) => panic!("{why}"),
            _ => {}
        }
        assert!(begun.elapsed() < Duration::from_secs(60));
        std::thread::sleep(Duration::from_millis(50));
    };
    // The simulated hand's tumble is seeded from the board's clock, so its path (and the
    // number of the 26 directions it passes, 16–22 seen) differs from run to run: hold it
    // to the fit's own acceptance limit, not to one run's coverage. Coverage on fixed
    // tumbles is tested in board_calibration_tumble.rs.
    let q = report.fit.mag.quality;
    let limits = ubk_host::board_calibration::mag::MagFitLimits::default();
    assert!(
        q.directions_covered >= limits.min_directions_covered,
        "{q:?}"
    );
    assert!(q.samples >= 500, "{q:?}");
    assert!(q.norm_spread_after_pct <= q.norm_spread_before_pct, "{q:?}");
    // The board streams its orientations again afterwards.
    let begun = Instant::now();
    while s.boards()[2].link != LinkState::Ok {
        assert!(
            begun.elapsed() < Duration::from_secs(5),
            "{:?}",
            s.boards()[2]
        );
        s.drain_frames();
        std::thread::sleep(Duration::from_millis(50));
    }
}
