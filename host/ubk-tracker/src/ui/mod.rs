//! The window's panels. Each panel is a small struct owning the state only it uses; its
//! `ui` method draws it from what it is given (the settings it edits, a [`PanelContext`]
//! of shared read-only data) and returns the [`Action`]s its buttons asked for, which
//! [`crate::app::TrackerApp`] applies in one place. No panel sees the whole app.

mod body_ui;
mod calib_ui;
mod plots_ui;
mod record_ui;
mod sensors_ui;
mod sources_ui;
mod stream_ui;
mod view_ui;
pub use body_ui::BodyPanel;
pub use calib_ui::{CalibrationPanel, board_report_text};
pub use plots_ui::{CONFIDENCE_LABELS, PlotsPanel, confidence_colour};
pub use record_ui::RecordPanel;
pub use sensors_ui::SensorsPanel;
pub use sources_ui::SourcesPanel;
pub use stream_ui::StreamPanel;
pub use view_ui::{VIEW_BACKGROUND, ViewPanel};

use crate::app::{RunOptions, Tab};
use crate::file_dialog::DialogPurpose;
use crate::messages::MessageLog;
use crate::session::{BoardStatus, BodyFrame, RecordingStatus, ReplayStatus, UiWaker};
use crate::settings::Settings;
use egui::{Color32, RichText};
use std::path::{Path, PathBuf};
use ubk_core::model::{BodyModel, Segment};

/// What a panel asks the app to do beyond its own state (the app applies them after the
/// frame's panels are drawn, in order).
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Stop the running source and start the one the settings describe.
    StartSource,
    /// Turn the running session's live smoother on or off as the settings say.
    ApplyLiveSmooth,
    /// Open the file dialog for this field.
    Browse(DialogPurpose),
    /// Control the running replay.
    Replay(ReplayCommand),
    /// Write the body model to the file the settings name.
    SaveBody,
    /// Read the body model from the file the settings name.
    LoadBody,
    /// Start recording to the configured file.
    StartRecording,
    /// Stop the recording (or dismiss the one an error stopped).
    StopRecording,
    /// Switch the source to replaying this recording.
    ReplayRecording(PathBuf),
    /// Export this recording to the configured destination.
    StartExport(PathBuf),
    /// Use board `board` (by index) for `segment`.
    AssignSegment {
        /// The board's index in the session's list.
        board: usize,
        /// The segment it is used for from now on.
        segment: Segment,
    },
    /// Swap the board that moved during "move this sensor" onto `target`.
    SwapMovedBoard {
        /// The segment whose board moved.
        moved: Segment,
        /// The segment that board is for.
        target: Segment,
    },
    /// Start board `board`'s own sensor calibration, turning it for `motion_secs`.
    CalibrateBoardSensors {
        /// The board's index in the session's list.
        board: usize,
        /// How long the board is turned, seconds.
        motion_secs: f64,
    },
    /// Clear every message.
    ClearMessages,
    /// Dismiss the message at this index of the log.
    DismissMessage(usize),
}

/// A replay's transport controls.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ReplayCommand {
    /// Move to this position, seconds from the start.
    Seek(f64),
    /// Pause (`true`) or play.
    SetPaused(bool),
    /// Play at this speed (1 = as recorded).
    SetSpeed(f64),
}

/// What the panels read of the app, shared and read-only, gathered once per frame.
#[derive(Debug, Clone)]
pub struct PanelContext<'a> {
    /// A session is running (not starting, not stopped).
    pub running: bool,
    /// The label of the source being started, while one is.
    pub starting: Option<&'a str>,
    /// The session's boards, in port order.
    pub boards: &'a [BoardStatus],
    /// The replay position, for a replay source.
    pub replay: Option<ReplayStatus>,
    /// The recording in progress (or the one an error stopped).
    pub recording: Option<&'a RecordingStatus>,
    /// The newest solved frame.
    pub latest: Option<&'a BodyFrame>,
    /// The body model of the running session.
    pub model: &'a BodyModel,
    /// Solved frames received since the session started.
    pub frames_received: u64,
    /// The file dialog open now, if any (its field's button waits, the others are off).
    pub dialog_open: Option<DialogPurpose>,
    /// The last recording finished in this run.
    pub last_recording: Option<&'a Path>,
}

impl<'a> PanelContext<'a> {
    /// No session, no data: what the panels see before a source has started.
    pub fn idle(model: &'a BodyModel) -> Self {
        Self {
            running: false,
            starting: None,
            boards: &[],
            replay: None,
            recording: None,
            latest: None,
            model,
            frames_received: 0,
            dialog_open: None,
            last_recording: None,
        }
    }
}

/// Every panel of the window, each with its own state.
pub struct Panels {
    /// The Source tab.
    pub sources: SourcesPanel,
    /// The Sensors tab.
    pub sensors: SensorsPanel,
    /// The Calibration tab (it holds the calibration wizard).
    pub calibration: CalibrationPanel,
    /// The Record / export tab's recording and export half (it holds the export job).
    pub record: RecordPanel,
    /// The Record / export tab's "Stream VMC" switch.
    pub stream: StreamPanel,
    /// The Body tab.
    pub body: BodyPanel,
    /// The plots (they hold the plotted history).
    pub plots: PlotsPanel,
    /// The 3D view (its renderer, scene cache and zoom).
    pub view: ViewPanel,
}

impl Panels {
    /// The panels of a new window; `waker` wakes the UI when the sources panel's port
    /// listing comes back, `options` are the view's checks of this run.
    pub fn new(waker: UiWaker, options: &RunOptions) -> Self {
        Self {
            sources: SourcesPanel::new(waker),
            sensors: SensorsPanel::default(),
            calibration: CalibrationPanel::default(),
            record: RecordPanel::default(),
            stream: StreamPanel::default(),
            body: BodyPanel,
            plots: PlotsPanel::default(),
            view: ViewPanel::new(options),
        }
    }

    /// Draws the whole window: the top bar, the messages, the control panel with `tab`
    /// open, the plots and the 3D view. Returns what the panels asked for.
    pub fn show(
        &mut self,
        ui: &mut egui::Ui,
        cx: &PanelContext<'_>,
        settings: &mut Settings,
        tab: &mut Tab,
        messages: &MessageLog,
    ) -> Vec<Action> {
        let mut actions = Vec::new();
        egui::Panel::top("top").show(ui, |ui| top_bar_ui(ui, cx));
        // A fixed height: a new message never moves the view and plots under the cursor.
        // Each row is a button's height (an error has its dismiss button), plus the frame.
        let row_h = ui
            .spacing()
            .interact_size
            .y
            .max(ui.text_style_height(&egui::TextStyle::Body))
            + ui.spacing().item_spacing.y;
        egui::Panel::bottom("messages")
            .exact_size(row_h * (crate::messages::SHOWN_LINES as f32 + 1.0) + 16.0)
            .show(ui, |ui| actions.extend(messages_ui(ui, messages)));
        egui::Panel::left("controls")
            .resizable(true)
            .default_size(CONTROLS_WIDTH)
            .max_size(CONTROLS_MAX_WIDTH)
            .show(ui, |ui| {
                if !settings.guide_dismissed {
                    guide_ui(ui, &mut settings.guide_dismissed);
                }
                ui.horizontal_wrapped(|ui| {
                    for t in Tab::ALL {
                        ui.selectable_value(tab, t, t.label());
                    }
                });
                ui.separator();
                egui::ScrollArea::vertical().show(ui, |ui| {
                    let asked = match *tab {
                        Tab::Source => self.sources.ui(ui, settings, cx),
                        Tab::Sensors => self.sensors.ui(ui, cx),
                        Tab::Calibration => self.calibration.ui(ui, settings, cx),
                        Tab::Record => {
                            let asked = self.record.ui(ui, settings, cx);
                            ui.separator();
                            self.stream.ui(ui, cx.model, settings.body.height_m);
                            asked
                        }
                        Tab::Body => {
                            self.body
                                .ui(ui, &mut settings.body, &mut settings.body_file, cx)
                        }
                    };
                    actions.extend(asked);
                });
            });
        egui::CentralPanel::default().show(ui, |ui| {
            let plots_h = (ui.available_height() * 0.38).clamp(160.0, 360.0);
            egui::Panel::bottom("plots")
                .resizable(true)
                .default_size(plots_h)
                .show(ui, |ui| self.plots.ui(ui, settings, cx.latest));
            egui::CentralPanel::default().show(ui, |ui| {
                self.view
                    .ui(ui, &mut settings.camera, settings.body.height_m, cx)
            });
        });
        actions
    }
}

/// The label of the buttons that open a file dialog for a path field.
pub const BROWSE: &str = "Browse…";

/// The width of a "Browse…" button, points (its text is narrower: the row's layout is
/// known before the button is drawn, so the field beside it never pushes it out of the
/// panel, which would widen the panel and move everything under the pointer).
const BROWSE_WIDTH: f32 = 80.0;

/// A one-line path field as wide as the row allows, less `reserve` points (for the buttons
/// after it, and the spacing before each).
fn path_edit(ui: &mut egui::Ui, text: &mut String, reserve: f32) -> egui::Response {
    let spacing = if reserve > 0.0 {
        ui.spacing().item_spacing.x
    } else {
        0.0
    };
    let width = (ui.available_width() - reserve - spacing).max(80.0);
    ui.add(egui::TextEdit::singleline(text).desired_width(width))
}

/// A row with `label`, a path field over `text` and its "Browse…" button for `purpose`;
/// the button's click asks for the dialog.
fn path_row(
    ui: &mut egui::Ui,
    label: &str,
    text: &mut String,
    dialog_open: Option<DialogPurpose>,
    purpose: DialogPurpose,
) -> Option<Action> {
    ui.horizontal(|ui| {
        let label = ui.label(label);
        path_edit(ui, text, BROWSE_WIDTH).labelled_by(label.id);
        browse_button(ui, dialog_open, purpose, BROWSE)
    })
    .inner
}

/// `button` at [`BROWSE_WIDTH`] when it is the "Browse…" one beside a path field.
fn browse_sized<'a>(button: egui::Button<'a>, label: &str) -> egui::Button<'a> {
    if label == BROWSE {
        button.min_size(egui::vec2(BROWSE_WIDTH, 0.0))
    } else {
        button
    }
}

/// A button that opens the file dialog for `purpose` (the typed field beside it stays the
/// other way to give the path). While any dialog is open every such button is disabled, and
/// the one whose dialog it is says it waits (a spinner would repaint the window all along).
fn browse_button(
    ui: &mut egui::Ui,
    dialog_open: Option<DialogPurpose>,
    purpose: DialogPurpose,
    label: &str,
) -> Option<Action> {
    match dialog_open {
        Some(open) if open == purpose => {
            ui.add_enabled(false, browse_sized(egui::Button::new("waiting…"), label))
                .on_disabled_hover_text("The file dialog is open (it may be behind this window)");
            None
        }
        open => ui
            .add_enabled(
                open.is_none(),
                browse_sized(egui::Button::new(label), label),
            )
            .on_hover_text("Choose the file in a dialog (or type its path)")
            .clicked()
            .then_some(Action::Browse(purpose)),
    }
}

/// The panels' background, painted by clearing the frame (see [`install_style`]).
pub fn panel_background(visuals: &egui::Visuals) -> Color32 {
    if visuals.dark_mode {
        Color32::from_gray(27)
    } else {
        Color32::from_gray(248)
    }
}

/// Makes the panels transparent: the frame is cleared to [`panel_background`] instead.
///
/// Why: on a software rasteriser (llvmpipe, as under Xvfb) every filled pixel costs, and
/// the panels' fills cover the whole window. A clear is a memset; drawing the same colour
/// as panel fills shades each pixel again (measured: half the wall-clock frame time).
pub fn install_style(ctx: &egui::Context) {
    ctx.all_styles_mut(|s| s.visuals.panel_fill = Color32::TRANSPARENT);
}

/// The top bar: what runs, its frame count and clock, and the recording's time.
fn top_bar_ui(ui: &mut egui::Ui, cx: &PanelContext<'_>) {
    ui.horizontal(|ui| {
        ui.heading("ubk tracker");
        ui.separator();
        if let Some(label) = cx.starting {
            ui.spinner();
            ui.label(format!("starting {label}…"));
        } else if cx.running {
            ui.label(format!("{} frames", cx.frames_received));
            if let Some(f) = cx.latest {
                ui.label(format!("t = {:.1} s", f.t_secs));
            }
            if cx.replay.is_some_and(|r| r.finished) {
                ui.label(RichText::new("replay ended").strong());
            }
        } else {
            ui.label(RichText::new("no source running").color(Color32::LIGHT_RED));
        }
        if let Some(r) = cx.recording {
            ui.separator();
            let text = if r.error.is_some() {
                format!("REC STOPPED at {:.0} s: see Record", r.elapsed_secs)
            } else {
                format!("REC {:.0} s", r.elapsed_secs)
            };
            ui.label(RichText::new(text).color(Color32::from_rgb(230, 70, 70)));
        }
    });
}

/// The control panel's width at first, and at most (a wide row, such as a serial port's,
/// wraps or scrolls instead of widening the panel for good), points.
const CONTROLS_WIDTH: f32 = 360.0;
const CONTROLS_MAX_WIDTH: f32 = 520.0;

/// What to do first, until closed (`dismissed`).
fn guide_ui(ui: &mut egui::Ui, dismissed: &mut bool) {
    egui::Frame::group(ui.style()).show(ui, |ui| {
        ui.horizontal(|ui| {
            ui.strong("Getting started");
            if ui.small_button("Close").clicked() {
                *dismissed = true;
            }
        });
        ui.label(
            "1. Source: the simulator runs at start; choose Serial ports for real boards, or a \
             recording to replay.",
        );
        ui.label("2. Sensors: check each board is on its segment (Move this sensor finds one).");
        ui.label("3. Calibration: stand in the N-pose and hold still.");
        ui.label("4. Record / export: record, replay, export CSV, OpenSim or BVH.");
        ui.weak("3D view: drag to orbit, right-drag to pan, scroll to zoom.");
    });
    ui.add_space(4.0);
}

/// The message lines, newest first: "Clear all", and a dismiss button on each error.
fn messages_ui(ui: &mut egui::Ui, messages: &MessageLog) -> Option<Action> {
    let mut action = None;
    ui.horizontal(|ui| {
        if messages.is_empty() {
            ui.weak("No messages.");
        } else if ui.small_button("Clear all").clicked() {
            action = Some(Action::ClearMessages);
        }
    });
    let lines = messages.lines();
    let first = lines.len().saturating_sub(crate::messages::SHOWN_LINES);
    for (i, line) in lines.iter().enumerate().skip(first).rev() {
        let colour = if line.message.is_error {
            Color32::from_rgb(255, 110, 100)
        } else {
            ui.visuals().text_color()
        };
        ui.horizontal(|ui| {
            if line.message.is_error
                && ui
                    .small_button("x")
                    .on_hover_text("Dismiss this message")
                    .clicked()
            {
                action = Some(Action::DismissMessage(i));
            }
            ui.add(egui::Label::new(RichText::new(line.display_text()).color(colour)).truncate());
        });
    }
    action
}

/// What the panels' unit tests share: a panel alone in a harness, its actions collected.
#[cfg(test)]
pub(crate) mod testing {
    use super::Action;
    use egui_kittest::Harness;

    /// A harness drawing `panel` with `draw`, which returns the frame's actions; they are
    /// collected, oldest first, in the state's second half.
    pub fn harness<P: 'static>(
        panel: P,
        draw: impl FnMut(&mut egui::Ui, &mut P) -> Vec<Action> + 'static,
    ) -> Harness<'static, (P, Vec<Action>)> {
        let mut draw = draw;
        let mut h = Harness::builder()
            .with_size(egui::vec2(500.0, 700.0))
            .build_ui_state(
                move |ui, (panel, actions): &mut (P, Vec<Action>)| {
                    let asked = draw(ui, panel);
                    actions.extend(asked);
                },
                (panel, Vec::new()),
            );
        h.run();
        h
    }

    /// A board on `port`, linked, on no segment.
    pub fn board(port: &str) -> crate::session::BoardStatus {
        crate::session::BoardStatus {
            port: port.into(),
            board_id: None,
            name: None,
            segment: None,
            link: crate::session::LinkState::Ok,
            rate_hz: 200.0,
            packet_loss: 0.0,
            received_samples: 0,
            lost_samples: 0,
            crc_errors: 0,
            framing_errors: 0,
            bad_messages: 0,
            reconnects: 0,
            clock_restarts: 0,
            error: None,
            last_seen_secs_ago: None,
            battery_mv: None,
            mag_disturbed: false,
            clock_offset_secs: None,
            clock_drift_ppm: 0.0,
            gyro_bias: None,
            sensor_calibration: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::MessageLog;
    use crate::session::Message;
    use egui_kittest::kittest::Queryable;

    #[test]
    fn clear_all_and_dismiss_ask_for_their_actions_and_no_messages_offers_neither() {
        let mut log = MessageLog::default();
        log.push(Message::info("saved"), 0.0);
        log.push(Message::error("board 3 went silent"), 0.0);
        let mut h = testing::harness(log, |ui, log| messages_ui(ui, log).into_iter().collect());
        h.get_by_label("x").click();
        h.run();
        h.get_by_label("Clear all").click();
        h.run();
        assert_eq!(
            h.state().1,
            [Action::DismissMessage(1), Action::ClearMessages]
        );

        let mut h = testing::harness(MessageLog::default(), |ui, log| {
            messages_ui(ui, log).into_iter().collect()
        });
        assert!(h.query_by_label("Clear all").is_none());
        assert!(h.query_by_label("x").is_none());
        h.run();
        assert!(h.state().1.is_empty());
    }
}
