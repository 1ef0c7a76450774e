//! Issue 17's faults, each checked headless with egui_kittest: the start-up spike, the
//! message area, file numbering, a replay's end state and its idle repaint policy, glyphs.
#![allow(clippy::unwrap_used)] // test helpers: a failure should stop the test

use egui_kittest::kittest::Queryable;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use ubk_tracker::app::{Tab, TrackerApp};
use ubk_tracker::session::Message;
use ubk_tracker::settings::Settings;

use crate::support;
use support::{H, app, app_mut, harness};

fn step_until(h: &mut H, secs: f64, what: &str, done: impl Fn(&TrackerApp) -> bool) {
    let start = Instant::now();
    while !done(app(h)) {
        assert!(
            start.elapsed().as_secs_f64() < secs,
            "timed out waiting for {what}; messages: {:?}",
            app(h).messages().lines()
        );
        h.step();
        std::thread::sleep(Duration::from_millis(20));
    }
    h.step();
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ubk-tracker-usab-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn a_source_start_does_not_stretch_the_angle_plot() {
    let mut h = harness(Settings::default());
    step_until(&mut h, 60.0, "a second of plotted frames", |a| {
        a.history().len() > 200
    });
    // The default script stands facing forward: the trunk hardly turns.
    let axial = app(&h)
        .history()
        .series(1e9, usize::MAX, |s| s.angles_deg[2]);
    let worst = axial.iter().map(|p| p[1].abs()).fold(0.0, f64::max);
    assert!(worst < 45.0, "trunk axial rotation reached {worst:.0}°");
}

#[test]
fn identical_messages_merge_and_the_layout_holds_still() {
    let mut h = harness(Settings {
        tab: Tab::Source,
        ..Settings::default()
    });
    // The panels settle their sizes over the first frames.
    for _ in 0..5 {
        h.step();
    }
    let view_before = app(&h).view_rect().unwrap();
    for _ in 0..3 {
        app_mut(&mut h).push_message(Message::error("Board 3 went silent"));
    }
    app_mut(&mut h).push_message(Message::info("Saved the body model"));
    app_mut(&mut h).push_message(Message::info("Recording to /tmp/x.ubkrec"));
    h.step();
    h.step();
    assert!(h.query_by_label("Board 3 went silent (×3)").is_some());
    assert_eq!(
        app(&h)
            .messages()
            .lines()
            .iter()
            .filter(|l| l.message.text == "Board 3 went silent")
            .count(),
        1
    );
    assert_eq!(
        app(&h).view_rect().unwrap(),
        view_before,
        "the 3D view moved when messages arrived"
    );
}

/// Records about `secs` of the simulator into `dir` (whose `take.ubkrec` and `take.csv`
/// may already exist); returns the recording's path.
fn record(h: &mut H, secs: f64) -> PathBuf {
    step_until(h, 60.0, "frames", |a| a.frames_received() > 100);
    h.get_by_label("Record / export").click();
    h.step();
    h.get_by_label("Start recording").click();
    step_until(h, 30.0, "the recording to start", |a| {
        a.sessions()
            .session()
            .and_then(|s| s.recording())
            .is_some_and(|r| r.elapsed_secs > secs)
    });
    h.get_by_label("Stop recording").click();
    step_until(h, 30.0, "the recording to finish", |a| {
        a.last_recording().is_some()
    });
    app(h).last_recording().unwrap().to_path_buf()
}

#[test]
fn a_taken_name_is_numbered_never_overwritten_and_an_ended_replay_goes_quiet() {
    let dir = temp_dir("files");
    std::fs::write(dir.join("take.ubkrec"), b"an older take").unwrap();
    std::fs::write(dir.join("take.csv"), b"an older export").unwrap();
    let settings = Settings {
        record_dir: dir.display().to_string(),
        record_name: "take.ubkrec".into(),
        export_path: dir.join("take.csv").display().to_string(),
        replay_speed: 4.0,
        ..Settings::default()
    };
    let mut h = harness(settings);
    let file = record(&mut h, 1.5);
    assert_eq!(file, dir.join("take-2.ubkrec"));
    assert_eq!(
        std::fs::read(dir.join("take.ubkrec")).unwrap(),
        b"an older take"
    );

    // The export goes next to the older one, numbered, and says where in full.
    assert!(
        h.query_by_label_contains(&format!("will write {}", dir.join("take-2.csv").display()))
            .is_some()
    );
    h.get_by_label_contains("Export take-2.ubkrec").click();
    h.step();
    step_until(&mut h, 120.0, "the export", |a| a.export().is_none());
    assert_eq!(
        std::fs::read(dir.join("take.csv")).unwrap(),
        b"an older export"
    );
    assert!(
        std::fs::read_to_string(dir.join("take-2.csv"))
            .unwrap()
            .lines()
            .count()
            > 10
    );

    // Replay to the end: the button, the clock, the counter and the plots stop.
    h.get_by_label("Replay it").click();
    step_until(&mut h, 60.0, "the replay to end", |a| {
        a.sessions()
            .session()
            .and_then(|s| s.replay())
            .is_some_and(|r| r.finished)
    });
    app_mut(&mut h).set_tab(Tab::Source);
    for _ in 0..5 {
        h.step();
        std::thread::sleep(Duration::from_millis(50));
    }
    let duration = app(&h)
        .sessions()
        .session()
        .unwrap()
        .replay()
        .unwrap()
        .duration_secs;
    assert!(h.query_by_label("Play again").is_some());
    assert!(h.query_by_label("Pause").is_none());
    let (frames, t) = (
        app(&h).frames_received(),
        app(&h).latest().copied().unwrap().t_secs,
    );
    assert!(t <= duration + 0.1, "t = {t} for a {duration} s file");
    // Idle is idle: the ended replay's worker keeps solving, but nothing asks for a frame
    // (info messages ask for one when they expire: none are left for this check).
    app_mut(&mut h).clear_messages();
    h.step();
    std::thread::sleep(Duration::from_millis(1200));
    h.step();
    std::thread::sleep(Duration::from_millis(300));
    assert!(
        !h.ctx.has_requested_repaint(),
        "an ended replay still asks for frames"
    );
    h.step();
    assert_eq!(
        app(&h).frames_received(),
        frames,
        "the frame counter ran on"
    );
    assert_eq!(
        app(&h).latest().copied().unwrap().t_secs,
        t,
        "the clock ran on"
    );
    // Sensors shows the recording's boards, not the old simulator ports as silent.
    app_mut(&mut h).set_tab(Tab::Sensors);
    h.step();
    assert!(
        h.query_all_by_label("replay ended").count() >= 6,
        "each board says so"
    );
    assert!(h.query_by_label("silent").is_none());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_fonts_have_every_symbol_the_window_uses() {
    let mut h = harness(Settings::default());
    h.step();
    for s in ["×", "…", "°", "·", "—", "±"] {
        let ok = h
            .ctx
            .fonts_mut(|f| f.has_glyphs(&egui::FontId::proportional(14.0), s));
        assert!(ok, "no glyph for {s}");
    }
}
