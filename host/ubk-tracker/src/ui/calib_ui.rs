//! Calibration wizard panel.

use crate::app::TrackerApp;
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
        egui::Grid::new("mounts").num_columns(2).show(ui, |ui| {
            for s in Segment::ALL {
                ui.label(s.name());
                ui.label(format!(
                    "mount corrected by {:.1}°",
                    r.mount_correction_deg[s]
                ));
                ui.end_row();
            }
        });
    }
}
