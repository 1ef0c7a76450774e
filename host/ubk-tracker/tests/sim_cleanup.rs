//! A simulator source leaves no temporary `ubk-sim-*` folder behind once it stops (its own
//! test binary: other tests' simulators would share this process's folder names).
#![allow(clippy::unwrap_used)] // test helpers: a failure should stop the test

use std::time::{Duration, Instant};
use ubk_tracker::app::{RunOptions, TrackerApp};
use ubk_tracker::settings::{Settings, SourceKind};

fn sim_dirs() -> Vec<std::path::PathBuf> {
    let prefix = format!("ubk-sim-{}-", std::process::id());
    std::fs::read_dir(std::env::temp_dir())
        .unwrap()
        .filter_map(Result::ok)
        .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        .map(|e| e.path())
        .collect()
}

#[test]
fn a_stopped_simulator_removes_its_folder() {
    let ctx = egui::Context::default();
    let mut app = TrackerApp::new(&ctx, Settings::default(), RunOptions::default()).unwrap();
    let start = Instant::now();
    while app.frames_received() < 50 {
        assert!(start.elapsed() < Duration::from_secs(60), "no frames");
        app.tick(start.elapsed().as_secs_f64());
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(sim_dirs().len(), 1, "the running simulator has its folder");
    // Switching away stops the simulator (the replay itself fails: no file).
    app.settings.source = SourceKind::Replay;
    app.settings.replay_path = "/nonexistent/take.ubkrec".into();
    app.apply_source();
    while !sim_dirs().is_empty() {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "left behind: {:?}",
            sim_dirs()
        );
        app.tick(start.elapsed().as_secs_f64());
        std::thread::sleep(Duration::from_millis(50));
    }
    // And one stopped when the window closes (eframe's on_exit).
    app.settings.source = SourceKind::Simulator;
    app.apply_source();
    let before = app.frames_received();
    while app.frames_received() < before + 50 || sim_dirs().is_empty() {
        assert!(start.elapsed() < Duration::from_secs(90), "no frames");
        app.tick(start.elapsed().as_secs_f64());
        std::thread::sleep(Duration::from_millis(20));
    }
    app.stop_now();
    assert!(sim_dirs().is_empty(), "left behind: {:?}", sim_dirs());
}
