//! Record and export panel.

use crate::app::TrackerApp;
use crate::file_dialog::DialogPurpose;
use crate::session::human_bytes;
use egui::{Color32, RichText};
use std::path::PathBuf;

pub(super) fn record_ui(app: &mut TrackerApp, ui: &mut egui::Ui) {
    ui.horizontal(|ui| {
        let label = ui.label("Folder");
        ui.text_edit_singleline(&mut app.settings.record_dir)
            .labelled_by(label.id);
    });
    ui.horizontal(|ui| {
        let label = ui.label("File");
        super::path_edit(ui, &mut app.settings.record_name, super::BROWSE_WIDTH)
            .labelled_by(label.id);
        super::browse_button(app, ui, DialogPurpose::Recording, super::BROWSE);
    });
    let recording = app.sessions.session().and_then(|s| s.recording());
    if recording.is_none() {
        let wanted = crate::files::absolute(&app.settings.record_path());
        match crate::files::next_free_path(&wanted) {
            Some(p) if p == wanted => ui.weak(format!("will write {}", p.display())),
            Some(p) => ui.weak(format!(
                "{} exists: will write {}",
                file_name(&wanted),
                p.display()
            )),
            None => ui.colored_label(
                Color32::from_rgb(255, 110, 100),
                format!("{} and its numbered names are taken", wanted.display()),
            ),
        };
    }
    raw_switch_ui(app, ui, recording.is_some());
    match recording {
        Some(r) if r.error.is_some() => {
            ui.label(
                RichText::new(r.error.clone().unwrap_or_default())
                    .color(Color32::from_rgb(255, 110, 100)),
            );
            if ui.button("Dismiss").clicked() {
                app.stop_recording();
            }
        }
        Some(r) => {
            ui.horizontal(|ui| {
                if ui.button("Stop recording").clicked() {
                    app.stop_recording();
                }
                ui.label(format!(
                    "{:.1} s · {}",
                    r.elapsed_secs,
                    human_bytes(r.bytes)
                ));
            });
            ui.weak(r.path.display().to_string());
        }
        None => {
            let enabled = app.sessions.session().is_some();
            if ui
                .add_enabled(enabled, egui::Button::new("Start recording"))
                .clicked()
            {
                app.start_recording();
            }
        }
    }
    if let Some(last) = app.last_recording.clone() {
        ui.horizontal(|ui| {
            ui.label(format!("Last: {}", last.display()))
                .on_hover_text(last.display().to_string());
            if ui.button("Replay it").clicked() {
                app.replay(last.clone());
            }
        });
    }
    ui.separator();
    ui.horizontal(|ui| {
        let label = ui.label("Export to");
        super::path_edit(ui, &mut app.settings.export_path, super::BROWSE_WIDTH)
            .labelled_by(label.id);
        super::browse_button(app, ui, DialogPurpose::Export, super::BROWSE);
    });
    ui.weak(".csv, .mot or .sto (OpenSim) or .bvh, by the extension");
    if app.export.is_none()
        && let Some(dest) = app.export_destination()
    {
        let typed = crate::files::absolute(std::path::Path::new(app.settings.export_path.trim()));
        if dest == typed {
            ui.weak(format!("will write {}", dest.display()));
        } else {
            ui.weak(format!(
                "{} exists: will write {}",
                file_name(&typed),
                dest.display()
            ));
        }
    }
    if let Some(job) = &app.export {
        ui.add(
            egui::ProgressBar::new(job.progress())
                .show_percentage()
                .text(format!("exporting {}", job.out.display())),
        );
    } else {
        let source = app.last_recording.clone().or_else(|| {
            (!app.settings.replay_path.trim().is_empty())
                .then(|| PathBuf::from(app.settings.replay_path.trim()))
        });
        let label = source
            .as_ref()
            .map_or("Export (record something first)".to_owned(), |p| {
                format!("Export {}", file_name(p))
            });
        if ui
            .add_enabled(source.is_some(), egui::Button::new(label))
            .clicked()
            && let Some(p) = source
        {
            app.start_export(p);
        }
    }
}

/// The last component of `path`, for short labels (the full path is shown beside it).
fn file_name(path: &std::path::Path) -> String {
    path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// "Record raw": live boards also send their raw sensor stream (as `ubk record --raw`), so
/// that the recording can be re-fused offline. The boards are asked when the source starts,
/// so switching restarts a live source (not while recording).
fn raw_switch_ui(app: &mut TrackerApp, ui: &mut egui::Ui, recording: bool) {
    let mut raw = app.settings.record_raw;
    let live = app.settings.source != crate::settings::SourceKind::Replay;
    let switch = ui
        .add_enabled(
            !recording,
            egui::Checkbox::new(&mut raw, "Record raw sensor data"),
        )
        .on_hover_text(
            "The boards also send raw accelerometer, gyroscope and magnetometer readings, so \
             `ubk solve --refuse` can re-fuse the recording. Restarts a live source.",
        );
    if switch.changed() {
        app.settings.record_raw = raw;
        if live {
            app.apply_source();
        }
    }
    if app.settings.record_raw && !live {
        ui.weak("a replay plays what was recorded: raw data comes from live boards only");
    }
}
