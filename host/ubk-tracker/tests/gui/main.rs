//! The tracker's headless tests, one module per file (one test executable: each one links the
//! whole GUI stack again). calibration_wizard (real time), file_dialogs (it changes PATH) and
//! sim_cleanup (it counts the process's virtual boards) stay executables of their own.

#[path = "../support/mod.rs"]
mod support;

mod live_repaint;
mod stream_ui;
mod ui;
mod usability;
mod view3d;
