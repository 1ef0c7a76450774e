//! The "Browse…" buttons through the tracker's own Linux path, headless: a stub `zenity`
//! first on PATH, which records its arguments and answers what the test wrote into it. Its
//! own test binary with a single test: it changes PATH, which no other test may see change.
#![allow(clippy::unwrap_used)] // test helpers: a failure should stop the test
#![cfg(target_os = "linux")]

use egui_kittest::kittest::{NodeT, Queryable};
use std::path::Path;
use std::time::{Duration, Instant};
use ubk_tracker::app::{Tab, TrackerApp};
use ubk_tracker::body::BodyDims;
use ubk_tracker::file_dialog::UNAVAILABLE_MESSAGE;
use ubk_tracker::settings::{Settings, SourceKind};
use ubk_tracker::ui::BROWSE;

mod support;
use support::{H, app, app_mut, harness};

/// Steps frames (the UI thread never waits for the dialog) until `done`.
fn step_until(h: &mut H, what: &str, done: impl Fn(&TrackerApp) -> bool) {
    let start = Instant::now();
    while !done(app(h)) {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "timed out waiting for {what}; messages: {:?}",
            app(h).messages().lines()
        );
        h.step();
        std::thread::sleep(Duration::from_millis(10));
    }
    h.step();
}

/// Clicks the `nth` "Browse…" button of the open tab and waits for the dialog's answer.
fn browse(h: &mut H, nth: usize) {
    h.query_all_by_label(BROWSE).nth(nth).unwrap().click();
    h.step();
    step_until(h, "the dialog's answer", |a| {
        a.dialogs().waiting_for().is_none()
    });
}

/// Writes the stub `zenity`: it appends its arguments to `calls` and prints `answer` with
/// `status` (exit status 1 with nothing printed is a cancel); with `hold`, it
/// first waits until that file exists.
fn stub_zenity(bin: &Path, calls: &Path, answer: &str, status: i32, hold: Option<&Path>) {
    let wait = hold.map_or(String::new(), |f| {
        format!("while [ ! -e '{}' ]; do sleep 0.02; done\n", f.display())
    });
    let script = format!(
        "#!/bin/sh\n{wait}printf '%s\\n' \"$*\" >> '{}'\nprintf '%s' '{answer}'\nexit {status}\n",
        calls.display()
    );
    let path = bin.join("zenity");
    std::fs::write(&path, script).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
}

fn calls(path: &Path) -> Vec<String> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .map(str::to_owned)
        .collect()
}

fn has_message(a: &TrackerApp, text: &str) -> bool {
    a.messages()
        .lines()
        .iter()
        .any(|l| l.display_text().contains(text))
}

#[test]
fn browse_fills_the_fields_through_zenity_and_a_cancel_or_no_dialog_changes_nothing() {
    let dir = std::env::temp_dir().join(format!("ubk-tracker-dialogs-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let bin = dir.join("bin");
    let empty_bin = dir.join("no-zenity");
    std::fs::create_dir_all(&bin).unwrap();
    std::fs::create_dir_all(&empty_bin).unwrap();
    let log = dir.join("zenity-calls.txt");
    let old_path = std::env::var_os("PATH").unwrap_or_default();
    let with_stub =
        std::env::join_paths(std::iter::once(bin.clone()).chain(std::env::split_paths(&old_path)))
            .unwrap();
    // SAFETY: this binary's only test sets it before it starts any thread of its own.
    unsafe {
        std::env::set_var("PATH", &with_stub);
    }
    // A replay of nothing: no source threads, only the panels.
    let settings = Settings {
        source: SourceKind::Replay,
        record_dir: dir.join("recordings").display().to_string(),
        body_file: dir.join("body-model.toml").display().to_string(),
        ..Settings::default()
    };
    let mut h = harness(settings);
    // (The empty replay's "choose a recording" error: not what is checked here.)
    app_mut(&mut h).clear_messages();
    app_mut(&mut h).set_tab(Tab::Record);
    h.step();
    // The buttons fit beside their fields in the control panel (360 points wide at first):
    // a row wider than the panel widens it, moving everything under the pointer.
    for b in h.query_all_by_label(BROWSE) {
        let right = b.accesskit_node().bounding_box().unwrap().x1;
        assert!(right <= 360.0, "a Browse… button ends at x = {right}");
    }

    // Export: a save dialog offering the field's format first, proposing its name. The
    // stub answers a name without an extension: it gets the field's (`.csv`).
    let hold = dir.join("release");
    stub_zenity(
        &bin,
        &log,
        &dir.join("walk").display().to_string(),
        0,
        Some(&hold),
    );
    h.query_all_by_label(BROWSE).nth(1).unwrap().click();
    h.step();
    // While the dialog is open the window keeps drawing, the button says it waits and no
    // second dialog can be opened.
    for _ in 0..5 {
        h.step();
    }
    assert!(h.query_by_label("waiting…").is_some());
    assert!(
        h.query_all_by_label(BROWSE)
            .all(|b| b.accesskit_node().is_disabled()),
        "one dialog at a time"
    );
    assert_eq!(
        app(&h).settings.export_path,
        "session.csv",
        "not filled yet"
    );
    std::fs::write(&hold, b"").unwrap();
    step_until(&mut h, "the export dialog's answer", |a| {
        a.dialogs().waiting_for().is_none()
    });
    let walk = dir.join("walk.csv");
    assert_eq!(app(&h).settings.export_path, walk.display().to_string());
    let c = calls(&log);
    assert_eq!(c.len(), 1, "{c:?}");
    // The proposed name in the folder the typed (relative) path resolves to.
    let proposed = std::env::current_dir().unwrap().join("session.csv");
    assert!(
        c[0].contains("--file-selection --save --confirm-overwrite")
            && c[0].contains("--file-filter CSV | *.csv --file-filter OpenSim")
            && c[0].contains(&format!("--filename {}", proposed.display())),
        "{c:?}"
    );
    assert!(
        h.query_by_label(&format!("will write {}", walk.display()))
            .is_some()
    );

    // Cancel (zenity exits 1, prints nothing): the recording's fields stay as they were.
    stub_zenity(&bin, &log, "", 1, None);
    let before = app(&h).settings.clone();
    browse(&mut h, 0);
    assert_eq!(calls(&log).len(), 2, "the stub ran");
    assert_eq!(app(&h).settings.record_dir, before.record_dir);
    assert_eq!(app(&h).settings.record_name, before.record_name);
    assert!(
        app(&h).messages().is_empty(),
        "{:?}",
        app(&h).messages().lines()
    );

    // Recording: an existing file picked in the save dialog (which asked) fills folder and
    // name; the tracker still never replaces it, and says where it will write instead.
    let picked_dir = dir.join("takes");
    std::fs::create_dir_all(&picked_dir).unwrap();
    let taken = picked_dir.join("walk.ubkrec");
    std::fs::write(&taken, b"an earlier take").unwrap();
    stub_zenity(&bin, &log, &taken.display().to_string(), 0, None);
    browse(&mut h, 0);
    let s = &app(&h).settings;
    assert_eq!(
        (s.record_dir.as_str(), s.record_name.as_str()),
        (picked_dir.display().to_string().as_str(), "walk.ubkrec")
    );
    let next = picked_dir.join("walk-2.ubkrec");
    assert!(
        has_message(app(&h), &format!("will go to {}", next.display())),
        "{:?}",
        app(&h).messages().lines()
    );
    assert!(
        calls(&log)[2].contains("--file-filter ubk recording | *.ubkrec"),
        "{:?}",
        calls(&log)
    );
    assert_eq!(std::fs::read(&taken).unwrap(), b"an earlier take");

    // Replay: an open dialog; its answer fills the field (starting it stays a button).
    app_mut(&mut h).set_tab(Tab::Source);
    h.step();
    stub_zenity(&bin, &log, &taken.display().to_string(), 0, None);
    browse(&mut h, 0);
    assert_eq!(app(&h).settings.replay_path, taken.display().to_string());
    let open_call = calls(&log)[3].clone();
    assert!(
        open_call.contains("--file-selection") && !open_call.contains("--save"),
        "{open_call}"
    );

    // Body: "Open…" picks a model and loads it.
    let tall = dir.join("tall.toml");
    std::fs::write(&tall, BodyDims::from_height(2.05).to_toml().unwrap()).unwrap();
    app_mut(&mut h).set_tab(Tab::Body);
    h.step();
    stub_zenity(&bin, &log, &tall.display().to_string(), 0, None);
    h.get_by_label("Open…").click();
    h.step();
    step_until(&mut h, "the loaded body model", |a| {
        (a.settings.body.height_m - 2.05).abs() < 1e-9
    });
    assert_eq!(app(&h).settings.body_file, tall.display().to_string());

    // Neither zenity nor kdialog: one clear message, the typed path untouched and still used.
    // SAFETY: as above, no thread of this test reads the environment meanwhile (the dialog
    // thread of the last step has ended: its answer was taken).
    unsafe { std::env::set_var("PATH", &empty_bin) };
    app_mut(&mut h).set_tab(Tab::Record);
    h.step();
    let export_before = app(&h).settings.export_path.clone();
    browse(&mut h, 1);
    assert!(
        has_message(app(&h), UNAVAILABLE_MESSAGE),
        "{:?}",
        app(&h).messages().lines()
    );
    assert_eq!(app(&h).settings.export_path, export_before);
    assert_eq!(calls(&log).len(), 5, "the stub was not on PATH");
    app_mut(&mut h).settings.export_path = dir.join("typed.bvh").display().to_string();
    h.step();
    assert!(
        h.query_by_label(&format!("will write {}", dir.join("typed.bvh").display()))
            .is_some()
    );
    unsafe { std::env::set_var("PATH", &old_path) };
    let _ = std::fs::remove_dir_all(&dir);
}
