//! Calibration panel: the body calibration wizard (poses, functional step) and the Boards
//! step (each board's own sensor calibration).

use crate::app::TrackerApp;
use crate::session::{BoardRunPhase, BoardRunStatus, BoardStatus, GyroBiasOutcome, LinkState};
use crate::wizard::{self, WizardPose, WizardStep};
use egui::{Color32, RichText};
use ubk_core::model::Segment;

const AMBER: Color32 = Color32::from_rgb(230, 190, 80);
const RED: Color32 = Color32::from_rgb(255, 110, 100);
const GREEN: Color32 = Color32::from_rgb(110, 210, 110);

pub(super) fn calib_ui(app: &mut TrackerApp, ui: &mut egui::Ui) {
    let boards = app
        .sessions
        .session()
        .map(|session| session.boards())
        .unwrap_or_default();
    let board_running = boards.iter().any(|b| {
        b.sensor_calibration
            .as_ref()
            .is_some_and(|r| !matches!(r.phase, BoardRunPhase::Done(_) | BoardRunPhase::Failed(_)))
    });
    if app.wizard.is_running() || board_running {
        // The countdown and the progress move on the clock, not only on data.
        ui.ctx()
            .request_repaint_after(std::time::Duration::from_millis(100));
    }
    body_ui(app, ui, &boards);
    ui.separator();
    boards_ui(app, ui, &boards);
}

fn body_ui(app: &mut TrackerApp, ui: &mut egui::Ui, boards: &[BoardStatus]) {
    ui.heading("Body");
    match app.wizard.step.clone() {
        WizardStep::Idle | WizardStep::Done(_) | WizardStep::Failed(_) => {
            ui.horizontal(|ui| {
                ui.selectable_value(&mut app.wizard.pose, WizardPose::NPose, "N-pose");
                ui.selectable_value(&mut app.wizard.pose, WizardPose::NThenT, "N-pose + T-pose");
            });
            ui.checkbox(
                &mut app.wizard.functional,
                "then bend and straighten the elbows (functional step, 10 s)",
            )
            .on_hover_text(
                "Estimates each elbow's hinge axis (the carrying angle) from the motion",
            );
            ui.label(app.wizard.pose.instructions());
            ui.horizontal(|ui| {
                ui.add(
                    egui::DragValue::new(&mut app.settings.calib_countdown_secs)
                        .range(0.0..=10.0)
                        .prefix("countdown ")
                        .suffix(" s"),
                );
                ui.add(
                    egui::DragValue::new(&mut app.settings.calib_hold_secs)
                        .range(0.5..=10.0)
                        .prefix("hold ")
                        .suffix(" s"),
                );
            });
            let enabled = app.sessions.session().is_some();
            if ui
                .add_enabled(enabled, egui::Button::new("Calibrate"))
                .clicked()
            {
                let plan = app.wizard.plan(
                    app.settings.calib_countdown_secs,
                    app.settings.calib_hold_secs,
                );
                app.wizard.begin(plan);
            }
        }
        WizardStep::Starting(_) => {
            ui.label(RichText::new("Starting…").size(20.0));
        }
        WizardStep::Running { state, .. } => running_ui(ui, &state),
    }
    match &app.wizard.step {
        WizardStep::Failed(msg) => {
            ui.colored_label(RED, format!("Calibration failed: {msg}"));
        }
        WizardStep::Done(_) => {
            ui.colored_label(GREEN, "Calibrated: the session uses the new mounts.");
        }
        _ => {}
    }
    if let Some(r) = &app.wizard.last_report {
        ui.label(wizard::heading_text(r));
        ui.label(format!(
            "Stillness: largest drift {:.1}° · max {:.1}°/s",
            r.largest_drift_rad.to_degrees(),
            r.max_motion_rad_s.to_degrees()
        ));
        for line in wizard::functional_lines(r) {
            ui.label(format!("Functional: {line}"));
        }
        // The boards' own gyro-bias capture ran over the first hold; its answers may arrive
        // a moment after the pose result, so they are read live from the board status.
        egui::Grid::new("mounts").num_columns(3).show(ui, |ui| {
            for s in Segment::ALL {
                ui.label(s.name());
                let offset = r.heading_offset_rad[s].to_degrees();
                if offset.abs() > 1e-9 {
                    ui.label(format!(
                        "mount corrected by {:.1}°, heading offset {offset:+.1}°",
                        r.mount_correction_rad[s].to_degrees()
                    ));
                } else {
                    ui.label(format!(
                        "mount corrected by {:.1}°",
                        r.mount_correction_rad[s].to_degrees()
                    ));
                }
                let outcome = boards
                    .iter()
                    .find(|b| b.segment == Some(s))
                    .and_then(|b| b.gyro_bias);
                gyro_bias_label(ui, outcome);
                ui.end_row();
            }
        });
    }
}

/// The running calibration: the step, the instructions, the progress and, while a pose is
/// held, which sensor drifts most.
fn running_ui(ui: &mut egui::Ui, state: &crate::session::CalibrationState) {
    use crate::session::CalibrationState;
    if let Some((headline, instructions)) = wizard::live_text(state) {
        ui.label(RichText::new(headline).size(20.0));
        ui.label(instructions);
    }
    if let CalibrationState::Collecting {
        progress,
        still,
        step,
        drift,
        ..
    } = state
    {
        ui.add(egui::ProgressBar::new(*progress as f32).show_percentage());
        if matches!(step, crate::session::CalibrationStep::Pose(_)) {
            let text = wizard::drift_text(*drift);
            if *still {
                ui.label(text);
            } else {
                ui.colored_label(AMBER, text);
            }
        }
    }
}

fn boards_ui(app: &mut TrackerApp, ui: &mut egui::Ui, boards: &[BoardStatus]) {
    ui.heading("Boards");
    ui.label(format!(
        "Each board's own sensor calibration (magnetometer iron, accelerometer): hold the board \
         away from metal and turn it slowly in every direction for {:.0} s, pausing with each \
         face up. The board keeps it.",
        app.wizard.board_motion_secs
    ));
    let replay = app.settings.source == crate::settings::SourceKind::Replay;
    let mut start = None;
    egui::Grid::new("boards_calibration")
        .num_columns(3)
        .show(ui, |ui| {
            for (i, b) in boards.iter().enumerate() {
                let who = b
                    .segment
                    .map_or_else(|| format!("board {i}"), |s| s.name().to_string());
                ui.label(who);
                let running = b.sensor_calibration.as_ref().is_some_and(|r| {
                    !matches!(r.phase, BoardRunPhase::Done(_) | BoardRunPhase::Failed(_))
                });
                let enabled = !replay && !running && b.link == LinkState::Ok;
                if ui
                    .add_enabled(enabled, egui::Button::new("Calibrate sensors"))
                    .clicked()
                {
                    start = Some(i);
                }
                match &b.sensor_calibration {
                    Some(run) => board_run_ui(ui, run),
                    None => {
                        ui.label("");
                    }
                }
                ui.end_row();
            }
        });
    if let (Some(i), Some(session)) = (start, app.sessions.session())
        && let Err(e) = session.calibrate_board_sensors(i, app.wizard.board_motion_secs)
    {
        app.push_message(crate::session::Message::error(format!(
            "Could not start the board's calibration: {e}"
        )));
    }
}

/// One board's run: its progress, its report or why it failed.
fn board_run_ui(ui: &mut egui::Ui, run: &BoardRunStatus) {
    match &run.phase {
        BoardRunPhase::Identify => {
            ui.label("asking the board who it is…");
        }
        BoardRunPhase::ReadBefore => {
            ui.label("reading its calibration…");
        }
        BoardRunPhase::StartMotion => {
            ui.label("starting the motion…");
        }
        BoardRunPhase::Collecting { .. } => {
            ui.add(
                egui::ProgressBar::new(run.motion_progress as f32)
                    .text(format!("turn the board: {} samples", run.samples)),
            );
        }
        BoardRunPhase::Writing => {
            ui.label("writing the calibration…");
        }
        BoardRunPhase::Verifying => {
            ui.label("reading it back…");
        }
        BoardRunPhase::Done(report) => {
            ui.colored_label(GREEN, board_report_text(report));
        }
        BoardRunPhase::Failed(why) => {
            ui.colored_label(RED, format!("sensor calibration failed: {why}"));
        }
    }
}

/// A finished board calibration in one line: coverage, residual, field-norm spread.
pub fn board_report_text(report: &crate::session::TumbleReport) -> String {
    let q = report.fit.mag.quality;
    format!(
        "calibrated: {} of {} directions covered · residual {:.2} % · field-norm spread {:.1} % before, {:.2} % after{}",
        q.directions_covered,
        ubk_host::board_calibration::mag::DIRECTION_BINS,
        q.residual_pct,
        q.norm_spread_before_pct,
        q.norm_spread_after_pct,
        if report.volatile {
            " (kept in RAM only: lost at power-off)"
        } else {
            ""
        }
    )
}

/// One board's gyro-bias outcome: green when the board applies a new bias, amber when it kept
/// its old one (the fusion's running estimate still corrects it).
fn gyro_bias_label(ui: &mut egui::Ui, outcome: Option<GyroBiasOutcome>) {
    let (text, colour) = match outcome {
        None => (
            "gyro bias: not asked".to_string(),
            ui.visuals().weak_text_color(),
        ),
        Some(GyroBiasOutcome::Measuring) => (
            "gyro bias: measuring…".to_string(),
            ui.visuals().text_color(),
        ),
        Some(GyroBiasOutcome::Acked) => ("gyro bias: measured".to_string(), GREEN),
        Some(other) => (format!("gyro bias: {other}"), AMBER),
    };
    ui.colored_label(colour, text)
        .on_hover_text("The board's own gyro-bias capture during the hold (CalibrateGyroBias)");
}
