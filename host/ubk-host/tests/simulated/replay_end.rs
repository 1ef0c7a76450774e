//! An ended replay goes quiet: the pipeline stops making frames a moment after the
//! recording's end instead of solving held frames at the full rate for as long as the
//! session stays open (the tracker's idle CPU after a replay).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers: a failure should stop the test

use std::time::{Duration, Instant};
use ubk_core::model::BodyModel;
use ubk_host::capture::Capture;
use ubk_host::live::{LiveSession, SourceConfig};
use ubk_sim::motion::MotionScript;
use ubk_sim::rig::{OfflineRun, RigConfig};

#[test]
fn an_ended_replay_stops_making_frames() {
    let dir = std::env::temp_dir().join(format!("ubk-replay-end-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("take.ubkrec");
    let config = RigConfig::realistic(MotionScript::ArmStill, 3);
    let sim = OfflineRun::generate(&config, Some(2.0)).unwrap();
    let capture = Capture::from_simulation(&sim);
    let duration_secs = capture.duration_secs();
    capture.write(&path).unwrap();

    let model = BodyModel::from_height(1.75).unwrap();
    let s = LiveSession::start(
        SourceConfig::Replay {
            path: path.clone(),
            speed: 4.0,
            start_paused: false,
        },
        model,
    )
    .unwrap();
    // Play to the end, and on well past it (the clock may hold on for a moment).
    let begun = Instant::now();
    let mut during = 0;
    while begun.elapsed() < Duration::from_secs_f64(duration_secs / 4.0 + 2.0) {
        during += s.drain_frames().len();
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(during > 100, "only {during} frames during the replay");
    let status = s.replay().unwrap();
    assert!(status.finished, "{status:?}");
    // Now nothing more may come.
    let mut after = 0;
    let quiet = Instant::now();
    while quiet.elapsed() < Duration::from_secs(1) {
        after += s.drain_frames().len();
        std::thread::sleep(Duration::from_millis(20));
    }
    s.stop();
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(
        after, 0,
        "{after} frames came in the second after the replay ended ({during} during it)"
    );
}
