//! The calibration tab on the simulator, headless with egui_kittest: with its default
//! settings the wizard succeeds for the N-pose and for N + T-pose (the virtual subject
//! follows it), a subject that does not follow fails while the window runs with the moved
//! sensor named, and the Boards step calibrates a simulated board's sensors.
#![allow(clippy::unwrap_used)] // test helpers: a failure should stop the test

use egui_kittest::kittest::Queryable;
use std::time::{Duration, Instant};
use ubk_tracker::app::TrackerApp;
use ubk_tracker::settings::Settings;
use ubk_tracker::wizard::WizardStep;

mod support;
use support::{H, app};

/// The app in a window tall enough for the calibration tab.
fn harness(settings: Settings) -> H {
    support::harness_sized(settings, 1280.0, 900.0)
}

fn step_until(h: &mut H, secs: f64, what: &str, done: impl Fn(&TrackerApp) -> bool) {
    let start = Instant::now();
    while !done(app(h)) {
        assert!(
            start.elapsed().as_secs_f64() < secs,
            "timed out waiting for {what}; wizard {:?}; messages: {:?}",
            app(h).wizard().step,
            app(h).messages().lines()
        );
        h.step();
        std::thread::sleep(Duration::from_millis(20));
    }
    h.step();
}

/// Opens the calibration tab once frames arrive.
fn calibration_tab(settings: Settings) -> H {
    let mut h = harness(settings);
    step_until(&mut h, 60.0, "frames", |a| a.frames_received() > 200);
    h.get_by_label("Calibration").click();
    h.step();
    h
}

fn finished(a: &TrackerApp) -> bool {
    matches!(a.wizard().step, WizardStep::Done(_) | WizardStep::Failed(_))
}

#[test]
fn the_default_n_pose_calibration_succeeds_on_the_simulator() {
    // The default script moves the right arm from the start of its loop: the subject has to
    // follow the wizard for the hold to be still.
    let mut h = calibration_tab(Settings::default());
    h.get_by_label("Calibrate").click();
    h.step();
    // The countdown says what comes and what to do.
    step_until(&mut h, 10.0, "the countdown", |a| {
        matches!(&a.wizard().step, WizardStep::Running { state, .. }
            if matches!(state.as_ref(), ubk_host::live::CalibrationState::Countdown { .. }))
    });
    assert!(h.query_by_label_contains("get ready").is_some());
    step_until(&mut h, 30.0, "the calibration", finished);
    assert!(
        matches!(app(&h).wizard().step, WizardStep::Done(_)),
        "{:?}",
        app(&h).wizard().step
    );
    // It says which heading it used.
    assert!(
        h.query_by_label_contains("from the pelvis and torso sensors")
            .is_some()
    );
}

#[test]
fn the_default_n_and_t_pose_calibration_succeeds_on_the_simulator() {
    let mut h = calibration_tab(Settings::default());
    h.get_by_label("N-pose + T-pose").click();
    h.step();
    h.get_by_label("Calibrate").click();
    h.step();
    step_until(&mut h, 40.0, "the T-pose step", |a| {
        matches!(&a.wizard().step, WizardStep::Running { state, .. }
            if matches!(state.as_ref(), ubk_host::live::CalibrationState::Countdown { index: 1, .. }))
    });
    assert!(h.query_by_label_contains("T-pose").is_some());
    step_until(&mut h, 40.0, "the calibration", finished);
    let WizardStep::Done(report) = app(&h).wizard().step.clone() else {
        panic!("{:?}", app(&h).wizard().step);
    };
    assert_eq!(report.poses, ubk_host::live::CalibrationPoses::NThenT);
    assert!(h.query_all_by_label_contains("heading offset").count() >= 4);
}

#[test]
fn a_subject_that_moves_fails_live_naming_the_sensor() {
    let settings = Settings {
        calib_hold_secs: 8.0,
        ..Settings::default()
    };
    let mut h = calibration_tab(settings);
    // This subject ignores the wizard and keeps moving its right arm.
    app(&h)
        .sessions()
        .session()
        .unwrap()
        .set_subject_follows_calibration(false)
        .unwrap();
    h.get_by_label("Calibrate").click();
    h.step();
    let begun = Instant::now();
    step_until(&mut h, 30.0, "the calibration", finished);
    let WizardStep::Failed(why) = app(&h).wizard().step.clone() else {
        panic!("{:?}", app(&h).wizard().step);
    };
    // Countdown 3 s, then a hold of 8 s: the failure comes during the hold, not after it.
    assert!(
        begun.elapsed().as_secs_f64() < 3.0 + 8.0,
        "failed after {:.1} s",
        begun.elapsed().as_secs_f64()
    );
    assert!(why.contains("sensor moved"), "{why}");
    assert!(
        h.query_by_label_contains("sensor moved").is_some(),
        "the reason is shown"
    );
}

#[test]
fn the_boards_step_calibrates_a_simulated_boards_sensors() {
    let mut h = calibration_tab(Settings::default());
    assert_eq!(h.query_all_by_label("Calibrate sensors").count(), 6);
    h.query_all_by_label("Calibrate sensors")
        .next()
        .unwrap()
        .click();
    h.step();
    step_until(&mut h, 15.0, "the motion", |a| {
        a.sessions().session().is_some_and(|s| {
            s.boards()[0].sensor_calibration.as_ref().is_some_and(|r| {
                matches!(r.phase, ubk_host::live::BoardRunPhase::Collecting { .. })
            })
        })
    });
    assert!(h.query_by_label_contains("turn the board").is_some());
    step_until(&mut h, 60.0, "the board's calibration", |a| {
        a.sessions().session().is_some_and(|s| {
            s.boards()[0].sensor_calibration.as_ref().is_some_and(|r| {
                matches!(
                    r.phase,
                    ubk_host::live::BoardRunPhase::Done(_)
                        | ubk_host::live::BoardRunPhase::Failed(_)
                )
            })
        })
    });
    let run = app(&h)
        .sessions()
        .session()
        .and_then(|s| s.boards()[0].sensor_calibration.clone());
    assert!(
        h.query_by_label_contains("directions covered").is_some()
            && h.query_by_label_contains("field-norm spread").is_some(),
        "{run:?}"
    );
}
