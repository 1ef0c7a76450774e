//! Interaction tests with egui_kittest: the real simulator → protocol → pipeline path.
#![allow(clippy::unwrap_used)] // test helpers: a failure should stop the test

use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use std::time::{Duration, Instant};
use ubk_tracker::app::{RunOptions, TrackerApp};
use ubk_tracker::settings::{Settings, SourceKind};
use ubk_tracker::wizard::WizardStep;

fn harness(settings: Settings) -> Harness<'static, TrackerApp> {
    let ctx = egui::Context::default();
    let app = TrackerApp::new(&ctx, settings, RunOptions::default()).unwrap();
    Harness::builder()
        .with_size(egui::vec2(1280.0, 800.0))
        .build_ui_state(|ui, app: &mut TrackerApp| app.show(ui), app)
}

/// Steps the UI until `done` holds (or panics after `secs`), sleeping a little between
/// frames so the session's threads make progress.
fn step_until(
    h: &mut Harness<'static, TrackerApp>,
    secs: f64,
    what: &str,
    done: impl Fn(&TrackerApp) -> bool,
) {
    let start = Instant::now();
    while !done(h.state()) {
        assert!(
            start.elapsed().as_secs_f64() < secs,
            "timed out waiting for {what}; messages: {:?}; frames {}; replay {:?}; boards {:?}",
            h.state().messages().lines(),
            h.state().frames_received(),
            h.state().sessions().session().and_then(|s| s.replay()),
            h.state().sessions().session().map(|s| s.boards())
        );
        h.step();
        std::thread::sleep(Duration::from_millis(20));
    }
    h.step();
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("ubk-tracker-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn starts_on_the_simulator_and_the_joints_move() {
    let settings = Settings {
        script: "random".into(),
        ..Settings::default()
    };
    assert_eq!(settings.source, SourceKind::Simulator);
    let mut h = harness(settings);
    step_until(&mut h, 60.0, "frames", |a| a.history().len() > 100);
    // The script holds still for its first seconds, then moves every joint.
    let spread = |a: &TrackerApp, f: &dyn Fn(&ubk_tracker::history::Sample) -> f64| {
        let v = a.history().series(1e9, usize::MAX, f);
        v.iter().map(|p| p[1]).fold(f64::MIN, f64::max)
            - v.iter().map(|p| p[1]).fold(f64::MAX, f64::min)
    };
    step_until(&mut h, 90.0, "the joints to move", |a| {
        spread(a, &|s| s.angles_deg[4]) > 5.0 && spread(a, &|s| s.wrist_cm[0][2]) > 2.0
    });
    let shown = format!("{:.1}", h.state().history().latest().unwrap().angles_deg[4]);
    assert!(!shown.is_empty());
    // The window shows the sensors and the plots.
    assert!(
        h.query_all_by_label_contains("Hz").count() >= 6,
        "a rate per board"
    );
    assert!(h.query_by_label("Pause plots").is_some());
    assert!(
        !h.state().messages().has_error(),
        "{:?}",
        h.state().messages()
    );
}

#[test]
fn the_calibration_wizard_runs_to_a_result() {
    let settings = Settings {
        script: "b-arm-still".into(),
        calib_countdown_secs: 0.5,
        calib_hold_secs: 1.0,
        ..Settings::default()
    };
    let mut h = harness(settings);
    step_until(&mut h, 60.0, "frames", |a| a.frames_received() > 200);
    h.get_by_label("Calibration").click();
    h.step();
    // The two-pose calibration is offered (the simulated subject follows either).
    h.get_by_label("N-pose + T-pose").click();
    h.step();
    assert!(h.query_by_label_contains("arms straight out").is_some());
    h.get_by_label("N-pose").click();
    h.step();
    h.get_by_label("Calibrate").click();
    h.step();
    assert!(h.state().wizard().is_running());
    step_until(&mut h, 60.0, "the calibration", |a| {
        matches!(a.wizard().step, WizardStep::Done(_) | WizardStep::Failed(_))
    });
    assert!(
        matches!(h.state().wizard().step, WizardStep::Done(_)),
        "{:?}",
        h.state().wizard().step
    );
    assert!(h.state().wizard().last_report.is_some());
    assert!(h.query_by_label_contains("Calibrated").is_some());
    assert_eq!(
        h.query_all_by_label_contains("mount corrected by").count(),
        6
    );
    // Every board was asked to measure its gyro bias over the hold; each answer (or its
    // absence, after the deadline) is shown with the mount.
    step_until(&mut h, 30.0, "the boards' gyro-bias answers", |a| {
        a.sessions().session().is_some_and(|s| {
            s.boards()
                .iter()
                .all(|b| b.gyro_bias.is_some_and(|o| o.is_final()))
        })
    });
    assert_eq!(h.query_all_by_label_contains("gyro bias: ").count(), 6);
    assert_eq!(h.query_all_by_label_contains("measuring").count(), 0);
}

#[test]
fn record_then_replay_then_export_the_file() {
    let dir = temp_dir("record");
    let settings = Settings {
        record_dir: dir.display().to_string(),
        record_name: "take1.ubkrec".into(),
        export_path: dir.join("take1.csv").display().to_string(),
        ..Settings::default()
    };
    let mut h = harness(settings);
    step_until(&mut h, 60.0, "frames", |a| a.frames_received() > 100);
    h.get_by_label("Record / export").click();
    h.step();
    h.get_by_label("Start recording").click();
    step_until(&mut h, 30.0, "the recording to start", |a| {
        a.sessions()
            .session()
            .and_then(|s| s.recording())
            .is_some_and(|r| r.elapsed_secs > 2.5)
    });
    h.get_by_label("Stop recording").click();
    step_until(&mut h, 30.0, "the recording to finish", |a| {
        a.last_recording().is_some()
    });
    let file = dir.join("take1.ubkrec");
    assert_eq!(h.state().last_recording(), Some(file.as_path()));
    assert!(std::fs::metadata(&file).unwrap().len() > 10_000);
    // The recording's header keeps which board was on which segment.
    let capture = ubk_host::capture::Capture::read(&file).unwrap();
    assert_eq!(capture.ports.len(), 6);
    assert!(
        (0..6).all(|i| capture.segment(i).is_some()),
        "{:?}",
        capture.port_info
    );

    h.get_by_label("Replay it").click();
    h.step();
    assert_eq!(h.state().settings.source, SourceKind::Replay);
    step_until(&mut h, 60.0, "replayed frames", |a| {
        a.sessions().session().is_some_and(|s| s.replay().is_some()) && a.frames_received() > 50
    });
    let boards = h.state().sessions().session().unwrap().boards();
    assert!(
        boards.len() == 6 && boards.iter().all(|b| b.segment.is_some()),
        "{boards:?}"
    );
    h.get_by_label("Source").click();
    h.step();
    assert!(
        h.query_by_label("Pause").is_some(),
        "replay controls are shown"
    );
    h.get_by_label("Record / export").click();
    h.step();

    h.get_by_label_contains("Export take1").click();
    h.step();
    step_until(&mut h, 120.0, "the export", |a| a.export().is_none());
    let csv = std::fs::read_to_string(dir.join("take1.csv")).unwrap();
    assert!(csv.lines().count() > 10, "{csv:.200}");
    assert!(
        !h.state().messages().has_error(),
        "{:?}",
        h.state().messages()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn each_joint_shows_its_confidence_and_live_smoothing_can_be_ticked() {
    let mut h = harness(Settings::default());
    step_until(&mut h, 60.0, "frames", |a| a.history().len() > 50);
    for name in ["waist", "shoulder R", "elbow R", "shoulder L", "elbow L"] {
        h.get_by_label(&format!("confidence {name}"));
    }
    let q = h.state().latest().copied().unwrap().quality;
    for j in q.joints() {
        assert!((0.0..=1.0).contains(&j.confidence) && j.sigma_rad.is_finite());
    }
    // The source tab's checkbox turns the live smoother on: frames keep coming.
    assert!(!h.state().settings.live_smooth);
    h.get_by_label("Source").click();
    h.step();
    h.get_by_label("Smooth live joints (adds 20 ms)").click();
    h.step();
    assert!(h.state().settings.live_smooth);
    let before = h.state().frames_received();
    step_until(&mut h, 30.0, "smoothed frames", |a| {
        a.frames_received() > before + 100
    });
}

/// A tab opened by a click shows its data in that same frame: an idle window (an ended
/// replay, no input) may draw no other for a long time.
#[test]
fn the_sensors_tab_shows_its_boards_in_the_frame_it_is_opened() {
    let mut h = harness(Settings {
        tab: ubk_tracker::app::Tab::Source,
        ..Settings::default()
    });
    step_until(&mut h, 60.0, "six boards", |a| {
        a.sessions()
            .session()
            .is_some_and(|s| s.boards().len() == 6)
    });
    h.get_by_label("Sensors").click();
    // One frame: the click is taken and the tab drawn in it.
    h.step();
    assert_eq!(h.state().tab(), ubk_tracker::app::Tab::Sensors);
    assert!(
        h.query_by_label("waiting for boards…").is_none(),
        "the boards were missing in the tab's first frame"
    );
    assert!(h.query_by_label("Move this sensor:").is_some());
    assert_eq!(h.query_all_by_label("segment").count(), 6);
}

/// eframe's settings storage, in memory.
#[derive(Default)]
struct MemoryStorage(std::collections::BTreeMap<String, String>);

impl eframe::Storage for MemoryStorage {
    fn get_string(&self, key: &str) -> Option<String> {
        self.0.get(key).cloned()
    }

    fn set_string(&mut self, key: &str, value: String) {
        self.0.insert(key.to_string(), value);
    }

    fn remove_string(&mut self, key: &str) {
        self.0.remove(key);
    }

    fn flush(&mut self) {}
}

#[test]
fn a_bench_run_leaves_the_users_settings_alone() {
    // The bench replays a recording it makes in a temporary folder: saved as the user's
    // settings, the next ordinary start tried to replay a file that was gone, with no
    // source running, instead of starting on the simulator.
    let bench_settings = Settings {
        source: SourceKind::Replay,
        replay_path: "/tmp/ubk-tracker-bench-1/bench.ubkrec".into(),
        ..Settings::default()
    };
    for (options, saved) in [
        (
            RunOptions {
                bench_frames: Some(10),
                ..RunOptions::default()
            },
            false,
        ),
        (RunOptions::default(), true),
    ] {
        let ctx = egui::Context::default();
        let mut app = TrackerApp::new(&ctx, bench_settings.clone(), options).unwrap();
        let mut storage = MemoryStorage::default();
        eframe::App::save(&mut app, &mut storage);
        assert_eq!(
            storage.0.contains_key(ubk_tracker::SETTINGS_KEY),
            saved,
            "bench run saved its settings: {}",
            !saved
        );
    }
}
