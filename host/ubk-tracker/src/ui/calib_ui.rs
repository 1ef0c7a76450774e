//! Calibration panel: the body calibration wizard (poses, functional step) and the Boards
//! step (each board's own sensor calibration).

use super::{Action, PanelContext};
use crate::session::{
    BoardRunPhase, BoardRunStatus, BoardStatus, CalibrationState, GyroBiasOutcome, LinkState,
};
use crate::settings::Settings;
use crate::wizard::{self, CalibWizard, WizardAction, WizardPose, WizardStep};
use egui::{Color32, RichText};
use ubk_core::model::Segment;

const AMBER: Color32 = Color32::from_rgb(230, 190, 80);
const RED: Color32 = Color32::from_rgb(255, 110, 100);
const GREEN: Color32 = Color32::from_rgb(110, 210, 110);

/// The Calibration tab. It owns the body calibration wizard (whose logic is
/// [`crate::wizard`]'s: this panel draws it and takes its choices).
#[derive(Debug, Default)]
pub struct CalibrationPanel {
    wizard: CalibWizard,
}

impl CalibrationPanel {
    /// The wizard.
    pub fn wizard(&self) -> &CalibWizard {
        &self.wizard
    }

    /// Starts the wizard over (a new source: its calibration is not this one's).
    pub fn reset(&mut self) {
        self.wizard = CalibWizard::default();
    }

    /// Advances the wizard with the session's calibration state; what it returns is for
    /// the session to run.
    pub fn tick(&mut self, state: &CalibrationState) -> Option<WizardAction> {
        self.wizard.tick(state)
    }

    /// The session refused the calibration the wizard asked for.
    pub fn failed(&mut self, why: String) {
        self.wizard.step = WizardStep::Failed(why);
    }

    /// Draws the wizard and the boards' own calibrations; `settings` holds the countdown and
    /// hold times (edited here) and the source kind (a replay has no board to calibrate).
    pub fn ui(
        &mut self,
        ui: &mut egui::Ui,
        settings: &mut Settings,
        cx: &PanelContext<'_>,
    ) -> Vec<Action> {
        let boards = cx.boards;
        let board_running = boards.iter().any(|b| {
            b.sensor_calibration.as_ref().is_some_and(|r| {
                !matches!(r.phase, BoardRunPhase::Done(_) | BoardRunPhase::Failed(_))
            })
        });
        if self.wizard.is_running() || board_running {
            // The countdown and the progress move on the clock, not only on data.
            ui.ctx()
                .request_repaint_after(std::time::Duration::from_millis(100));
        }
        body_ui(&mut self.wizard, ui, settings, cx.running, boards);
        ui.separator();
        let replay = settings.source == crate::settings::SourceKind::Replay;
        boards_ui(&self.wizard, ui, replay, boards)
            .into_iter()
            .collect()
    }
}

fn body_ui(
    wizard: &mut CalibWizard,
    ui: &mut egui::Ui,
    settings: &mut Settings,
    running: bool,
    boards: &[BoardStatus],
) {
    ui.heading("Body");
    match wizard.step.clone() {
        WizardStep::Idle | WizardStep::Done(_) | WizardStep::Failed(_) => {
            ui.horizontal(|ui| {
                ui.selectable_value(&mut wizard.pose, WizardPose::NPose, "N-pose");
                ui.selectable_value(&mut wizard.pose, WizardPose::NThenT, "N-pose + T-pose");
            });
            ui.checkbox(
                &mut wizard.functional,
                "then bend and straighten the elbows (functional step, 10 s)",
            )
            .on_hover_text(
                "Estimates each elbow's hinge axis (the carrying angle) from the motion",
            );
            ui.label(wizard.pose.instructions());
            ui.horizontal(|ui| {
                ui.add(
                    egui::DragValue::new(&mut settings.calib_countdown_secs)
                        .range(0.0..=10.0)
                        .prefix("countdown ")
                        .suffix(" s"),
                );
                ui.add(
                    egui::DragValue::new(&mut settings.calib_hold_secs)
                        .range(0.5..=10.0)
                        .prefix("hold ")
                        .suffix(" s"),
                );
            });
            if ui
                .add_enabled(running, egui::Button::new("Calibrate"))
                .clicked()
            {
                // The wizard starts it at the app's next tick.
                let plan = wizard.plan(settings.calib_countdown_secs, settings.calib_hold_secs);
                wizard.begin(plan);
            }
        }
        WizardStep::Starting(_) => {
            ui.label(RichText::new("Starting…").size(20.0));
        }
        WizardStep::Running { state, .. } => running_ui(ui, &state),
    }
    match &wizard.step {
        WizardStep::Failed(msg) => {
            ui.colored_label(RED, format!("Calibration failed: {msg}"));
        }
        WizardStep::Done(_) => {
            ui.colored_label(GREEN, "Calibrated: the session uses the new mounts.");
        }
        _ => {}
    }
    if let Some(r) = &wizard.last_report {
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

/// Each board's own sensor calibration; a board's button asks for its run.
fn boards_ui(
    wizard: &CalibWizard,
    ui: &mut egui::Ui,
    replay: bool,
    boards: &[BoardStatus],
) -> Option<Action> {
    ui.heading("Boards");
    ui.label(format!(
        "Each board's own sensor calibration (magnetometer iron, accelerometer): hold the board \
         away from metal and turn it slowly in every direction for {:.0} s, pausing with each \
         face up. The board keeps it.",
        wizard.board_motion_secs
    ));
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
                    start = Some(Action::CalibrateBoardSensors {
                        board: i,
                        motion_secs: wizard.board_motion_secs,
                    });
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
    start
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::settings::SourceKind;
    use crate::ui::testing;
    use egui_kittest::kittest::Queryable;
    use ubk_core::model::BodyModel;

    /// The panel over `boards` of a running source of kind `source`.
    fn harness(
        source: SourceKind,
        boards: Vec<BoardStatus>,
    ) -> egui_kittest::Harness<'static, ((CalibrationPanel, Settings), Vec<Action>)> {
        let settings = Settings {
            source,
            ..Settings::default()
        };
        testing::harness(
            (CalibrationPanel::default(), settings),
            move |ui, (panel, settings)| {
                let model = BodyModel::default();
                let cx = PanelContext {
                    running: true,
                    boards: &boards,
                    ..PanelContext::idle(&model)
                };
                panel.ui(ui, settings, &cx)
            },
        )
    }

    #[test]
    fn a_live_boards_button_asks_for_its_sensor_calibration() {
        let boards = vec![
            testing::board("/dev/ttyUSB0"),
            testing::board("/dev/ttyUSB1"),
        ];
        let mut h = harness(SourceKind::Serial, boards);
        h.get_all_by_label("Calibrate sensors")
            .nth(1)
            .unwrap()
            .click();
        h.run();
        let motion_secs = CalibWizard::default().board_motion_secs;
        assert_eq!(
            h.state().1,
            [Action::CalibrateBoardSensors {
                board: 1,
                motion_secs
            }]
        );
    }

    #[test]
    fn a_replays_boards_and_a_lost_board_cannot_be_calibrated() {
        let mut lost = testing::board("/dev/ttyUSB0");
        lost.link = LinkState::Lost;
        let mut h = harness(SourceKind::Serial, vec![lost]);
        h.get_by_label("Calibrate sensors").click();
        h.run();
        assert!(h.state().1.is_empty(), "{:?}", h.state().1);

        let replayed = testing::board("replay:0");
        let mut h = harness(SourceKind::Replay, vec![replayed]);
        h.get_by_label("Calibrate sensors").click();
        h.run();
        assert!(h.state().1.is_empty(), "{:?}", h.state().1);
    }

    #[test]
    fn calibrate_starts_the_wizard_only_while_a_source_runs() {
        let mut h = harness(SourceKind::Simulator, Vec::new());
        h.get_by_label("Calibrate").click();
        h.run();
        assert!(
            matches!(h.state().0.0.wizard().step, WizardStep::Starting(_)),
            "{:?}",
            h.state().0.0.wizard().step
        );
        assert!(
            h.state().1.is_empty(),
            "the wizard starts it at the app's tick"
        );
    }
}
