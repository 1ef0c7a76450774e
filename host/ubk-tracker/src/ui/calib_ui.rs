//! Calibration wizard panel.

use crate::app::TrackerApp;
use crate::session::GyroBiasOutcome;
use crate::wizard::{WizardPose, WizardStep};
use egui::{Color32, RichText};
use ubk_core::model::Segment;

pub(super) fn calib_ui(app: &mut TrackerApp, ui: &mut egui::Ui) {
    let now = app.now_secs;
    if app.wizard.is_running() {
        // The countdown and the progress move on the clock, not only on data.
        ui.ctx()
            .request_repaint_after(std::time::Duration::from_millis(100));
    }
    match app.wizard.step.clone() {
        WizardStep::Idle | WizardStep::Done(_) | WizardStep::Failed(_) => {
            ui.horizontal(|ui| {
                ui.selectable_value(&mut app.wizard.pose, WizardPose::NPose, "N-pose");
                ui.selectable_value(&mut app.wizard.pose, WizardPose::TPose, "T-pose");
            });
            ui.label(app.wizard.pose.instructions());
            if app.wizard.pose == WizardPose::TPose
                && app.settings.source == crate::settings::SourceKind::Simulator
            {
                ui.colored_label(
                    Color32::from_rgb(230, 190, 80),
                    "The simulator's motion scripts include no T-pose: a T-pose calibration of the \
                     simulated subject gives wrong mounts; use the N-pose.",
                );
            }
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
                app.wizard.begin(now, app.settings.calib_countdown_secs);
            }
        }
        WizardStep::Countdown { .. } => {
            let left = app.wizard.countdown_left(now).unwrap_or(0.0);
            ui.label(RichText::new(format!("Get into pose… {:.0}", left.ceil())).size(22.0));
            ui.label(app.wizard.pose.instructions());
            if ui.button("Cancel").clicked() {
                app.wizard.cancel();
            }
        }
        WizardStep::Holding {
            progress, still, ..
        } => {
            ui.label(RichText::new("Hold still").size(22.0));
            ui.add(egui::ProgressBar::new(progress as f32).show_percentage());
            if !still {
                ui.colored_label(Color32::from_rgb(230, 190, 80), "movement detected");
            }
        }
    }
    match &app.wizard.step {
        WizardStep::Failed(msg) => {
            ui.colored_label(
                Color32::from_rgb(255, 110, 100),
                format!("Calibration failed: {msg}"),
            );
        }
        WizardStep::Done(_) => {
            ui.colored_label(
                Color32::from_rgb(110, 210, 110),
                "Calibrated: the session uses the new mounts.",
            );
        }
        _ => {}
    }
    if let Some(r) = &app.wizard.last_report {
        ui.label(format!(
            "Heading {:.1}° · stillness: max {:.1}°/s",
            r.heading_deg, r.max_motion_deg_s
        ));
        // The boards' own gyro-bias capture ran over the same hold; its answers may arrive a
        // moment after the pose result, so they are read live from the board status.
        let boards = app
            .sessions
            .session()
            .map(|session| session.boards())
            .unwrap_or_default();
        egui::Grid::new("mounts").num_columns(3).show(ui, |ui| {
            for s in Segment::ALL {
                ui.label(s.name());
                ui.label(format!(
                    "mount corrected by {:.1}°",
                    r.mount_correction_deg[s]
                ));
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
        Some(GyroBiasOutcome::Acked) => (
            "gyro bias: measured".to_string(),
            Color32::from_rgb(110, 210, 110),
        ),
        Some(other) => (
            format!("gyro bias: {other}"),
            Color32::from_rgb(230, 190, 80),
        ),
    };
    ui.colored_label(colour, text)
        .on_hover_text("The board's own gyro-bias capture during the hold (CalibrateGyroBias)");
}
