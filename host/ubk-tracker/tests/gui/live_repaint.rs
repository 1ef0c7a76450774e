//! The live repaint policy with egui_kittest: six simulated boards at 200 Hz ask for one
//! frame per drawn frame, paced from that frame's start, not one per solved frame.
#![allow(clippy::unwrap_used)] // test helpers: a failure should stop the test

use egui_kittest::Harness;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use ubk_tracker::app::{RunOptions, TrackerApp};
use ubk_tracker::repaint::LIVE_REPAINT_HZ;
use ubk_tracker::settings::Settings;

type H = Harness<'static, Option<TrackerApp>>;

/// The app made in the harness's context, so the data threads' asks reach the context
/// observed.
fn harness() -> H {
    let mut h = Harness::builder()
        .with_size(egui::vec2(1280.0, 800.0))
        .build_ui_state(
            move |ui, app: &mut Option<TrackerApp>| {
                if app.is_none() {
                    *app = Some(
                        TrackerApp::new(ui.ctx(), Settings::default(), RunOptions::default())
                            .unwrap(),
                    );
                }
                if let Some(a) = app {
                    a.show(ui);
                }
            },
            None,
        );
    h.step();
    h
}

#[test]
fn live_data_asks_for_one_frame_per_frame_paced_from_its_start() {
    let mut h = harness();
    let start = Instant::now();
    while h.state().as_ref().unwrap().frames_received() < 400 {
        assert!(start.elapsed() < Duration::from_secs(60), "no frames");
        h.step();
        std::thread::sleep(Duration::from_millis(20));
    }
    // Every repaint request from another thread than this one (the UI's: egui's own, the
    // messages' expiry), with when it was made and the delay it asked for.
    let asks: Arc<Mutex<Vec<(Instant, Duration)>>> = Arc::default();
    let seen = Arc::clone(&asks);
    let ui_thread = std::thread::current().id();
    h.ctx.set_repaint_observer(move |info| {
        if std::thread::current().id() != ui_thread {
            seen.lock().unwrap().push((Instant::now(), info.delay));
        }
    });
    let interval = Duration::from_secs_f64(1.0 / LIVE_REPAINT_HZ);
    for _ in 0..3 {
        asks.lock().unwrap().clear();
        let frame_start = Instant::now();
        h.step();
        // No frame for 300 ms: 60 solved frames arrive meanwhile.
        std::thread::sleep(Duration::from_millis(300));
        let got = asks.lock().unwrap().clone();
        assert_eq!(
            got.len(),
            1,
            "the data asked {} times for the next frame: {got:?}",
            got.len()
        );
        let (at, delay) = got[0];
        let due = at + delay;
        assert!(
            due + Duration::from_millis(1) >= frame_start + interval,
            "the next frame is due {:?} after the last one started (at most {LIVE_REPAINT_HZ} Hz)",
            due - frame_start
        );
        assert!(
            delay <= interval,
            "the data waits at most one frame interval: {delay:?}"
        );
    }
}
