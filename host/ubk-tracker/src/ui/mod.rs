//! The window's panels. Each `*_ui` function draws one panel and calls [`TrackerApp`]'s
//! methods for anything beyond drawing.

mod body_ui;
mod calib_ui;
mod plots_ui;
mod record_ui;
mod sensors_ui;
mod sources_ui;
mod stream_ui;
mod view_ui;
pub use view_ui::VIEW_BACKGROUND;

use crate::app::{Tab, TrackerApp};
use crate::file_dialog::DialogPurpose;
use egui::{Color32, RichText};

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
fn browse_button(app: &mut TrackerApp, ui: &mut egui::Ui, purpose: DialogPurpose, label: &str) {
    match app.dialogs.waiting_for() {
        Some(open) if open == purpose => {
            ui.add_enabled(false, browse_sized(egui::Button::new("waiting…"), label))
                .on_disabled_hover_text("The file dialog is open (it may be behind this window)");
        }
        open => {
            if ui
                .add_enabled(
                    open.is_none(),
                    browse_sized(egui::Button::new(label), label),
                )
                .on_hover_text("Choose the file in a dialog (or type its path)")
                .clicked()
            {
                app.browse(purpose);
            }
        }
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

/// Draws the whole window.
pub fn app_ui(app: &mut TrackerApp, ui: &mut egui::Ui) {
    egui::Panel::top("top").show(ui, |ui| top_bar_ui(app, ui));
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
        .show(ui, |ui| messages_ui(app, ui));
    egui::Panel::left("controls")
        .resizable(true)
        .default_size(CONTROLS_WIDTH)
        .max_size(CONTROLS_MAX_WIDTH)
        .show(ui, |ui| {
            if !app.settings.guide_dismissed {
                guide_ui(app, ui);
            }
            ui.horizontal_wrapped(|ui| {
                for tab in Tab::ALL {
                    ui.selectable_value(&mut app.tab, tab, tab.label());
                }
            });
            ui.separator();
            egui::ScrollArea::vertical().show(ui, |ui| match app.tab {
                Tab::Source => sources_ui::sources_ui(app, ui),
                Tab::Sensors => sensors_ui::sensors_ui(app, ui),
                Tab::Calibration => calib_ui::calib_ui(app, ui),
                Tab::Record => {
                    record_ui::record_ui(app, ui);
                    ui.separator();
                    stream_ui::stream_ui(app, ui);
                }
                Tab::Body => body_ui::body_ui(app, ui),
            });
        });
    egui::CentralPanel::default().show(ui, |ui| {
        let plots_h = (ui.available_height() * 0.38).clamp(160.0, 360.0);
        egui::Panel::bottom("plots")
            .resizable(true)
            .default_size(plots_h)
            .show(ui, |ui| plots_ui::plots_ui(app, ui));
        egui::CentralPanel::default().show(ui, |ui| view_ui::view_ui(app, ui));
    });
}

fn top_bar_ui(app: &mut TrackerApp, ui: &mut egui::Ui) {
    ui.horizontal(|ui| {
        ui.heading("ubk tracker");
        ui.separator();
        if let Some(label) = app.sessions.starting() {
            ui.spinner();
            ui.label(format!("starting {label}…"));
        } else if app.sessions.session().is_some() {
            ui.label(format!("{} frames", app.frames_received));
            if let Some(f) = &app.latest {
                ui.label(format!("t = {:.1} s", f.t_secs));
            }
            if app
                .sessions
                .session()
                .and_then(|s| s.replay())
                .is_some_and(|r| r.finished)
            {
                ui.label(RichText::new("replay ended").strong());
            }
        } else {
            ui.label(RichText::new("no source running").color(Color32::LIGHT_RED));
        }
        if let Some(r) = app.sessions.session().and_then(|s| s.recording()) {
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

/// What to do first, until closed.
fn guide_ui(app: &mut TrackerApp, ui: &mut egui::Ui) {
    egui::Frame::group(ui.style()).show(ui, |ui| {
        ui.horizontal(|ui| {
            ui.strong("Getting started");
            if ui.small_button("Close").clicked() {
                app.settings.guide_dismissed = true;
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

fn messages_ui(app: &mut TrackerApp, ui: &mut egui::Ui) {
    ui.horizontal(|ui| {
        if app.messages.is_empty() {
            ui.weak("No messages.");
        } else if ui.small_button("Clear all").clicked() {
            app.messages.clear();
        }
    });
    let lines = app.messages.lines();
    let first = lines.len().saturating_sub(crate::messages::SHOWN_LINES);
    let mut dismiss = None;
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
                dismiss = Some(i);
            }
            ui.add(egui::Label::new(RichText::new(line.display_text()).color(colour)).truncate());
        });
    }
    if let Some(i) = dismiss {
        app.messages.dismiss(i);
    }
}
