//! What the tracker's headless tests share: the app in a harness of its own context (so the
//! session's and the dialogs' wakes reach the context the test steps and checks).
#![allow(dead_code, clippy::unwrap_used)] // each test file uses part; a failure stops the test

use egui_kittest::Harness;
use ubk_tracker::app::{RunOptions, TrackerApp};
use ubk_tracker::settings::Settings;

/// A harness holding the app, made on its first frame.
pub type H = Harness<'static, Option<TrackerApp>>;

/// The app with `settings` in a window of `width` × `height` points, one frame drawn.
pub fn harness_sized(settings: Settings, width: f32, height: f32) -> H {
    let mut h = Harness::builder()
        .with_size(egui::vec2(width, height))
        .build_ui_state(
            move |ui, app: &mut Option<TrackerApp>| {
                if app.is_none() {
                    *app = Some(
                        TrackerApp::new(ui.ctx(), settings.clone(), RunOptions::default()).unwrap(),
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

/// [`harness_sized`] at the window's default 1280 × 800.
pub fn harness(settings: Settings) -> H {
    harness_sized(settings, 1280.0, 800.0)
}

/// The app.
pub fn app(h: &H) -> &TrackerApp {
    h.state().as_ref().unwrap()
}

/// The app, to change.
pub fn app_mut(h: &mut H) -> &mut TrackerApp {
    h.state_mut().as_mut().unwrap()
}
