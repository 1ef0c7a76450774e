//! Record and export panel.

use super::{Action, PanelContext};
use crate::export::{ExportDone, ExportJob};
use crate::file_dialog::DialogPurpose;
use crate::session::human_bytes;
use crate::settings::Settings;
use egui::{Color32, RichText};
use std::path::{Path, PathBuf};

/// The Record / export tab's recording and export part. It owns the running export.
#[derive(Default)]
pub struct RecordPanel {
    export: Option<ExportJob>,
}

impl RecordPanel {
    /// The running export, if any.
    pub fn export(&self) -> Option<&ExportJob> {
        self.export.as_ref()
    }

    /// Follows `job` until it finishes ([`RecordPanel::poll_export`]).
    pub fn set_export(&mut self, job: ExportJob) {
        self.export = Some(job);
    }

    /// The running export's outcome once it has finished (the panel then offers a new
    /// one); `None` while it runs, or when none does.
    pub fn poll_export(&mut self) -> Option<Result<ExportDone, String>> {
        let r = self.export.as_ref()?.try_finish()?;
        self.export = None;
        Some(r)
    }

    /// Draws the recording's file, its switch and controls, and the export's destination and
    /// button.
    pub fn ui(
        &mut self,
        ui: &mut egui::Ui,
        settings: &mut Settings,
        cx: &PanelContext<'_>,
    ) -> Vec<Action> {
        let mut actions = Vec::new();
        ui.horizontal(|ui| {
            let label = ui.label("Folder");
            ui.text_edit_singleline(&mut settings.record_dir)
                .labelled_by(label.id);
        });
        actions.extend(super::path_row(
            ui,
            "File",
            &mut settings.record_name,
            cx.dialog_open,
            DialogPurpose::Recording,
        ));
        let recording = cx.recording;
        if recording.is_none() {
            let wanted = crate::files::absolute(&settings.record_path());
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
        actions.extend(raw_switch_ui(ui, settings, recording.is_some()));
        match recording {
            Some(r) if r.error.is_some() => {
                ui.label(
                    RichText::new(r.error.clone().unwrap_or_default())
                        .color(Color32::from_rgb(255, 110, 100)),
                );
                if ui.button("Dismiss").clicked() {
                    actions.push(Action::StopRecording);
                }
            }
            Some(r) => {
                ui.horizontal(|ui| {
                    if ui.button("Stop recording").clicked() {
                        actions.push(Action::StopRecording);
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
                if ui
                    .add_enabled(cx.running, egui::Button::new("Start recording"))
                    .clicked()
                {
                    actions.push(Action::StartRecording);
                }
            }
        }
        if let Some(last) = cx.last_recording {
            ui.horizontal(|ui| {
                ui.label(format!("Last: {}", last.display()))
                    .on_hover_text(last.display().to_string());
                if ui.button("Replay it").clicked() {
                    actions.push(Action::ReplayRecording(last.to_path_buf()));
                }
            });
        }
        ui.separator();
        actions.extend(super::path_row(
            ui,
            "Export to",
            &mut settings.export_path,
            cx.dialog_open,
            DialogPurpose::Export,
        ));
        ui.weak(".csv, .mot or .sto (OpenSim) or .bvh, by the extension");
        if self.export.is_none()
            && let Some(dest) = crate::app::export_destination(&settings.export_path)
        {
            let typed = crate::files::absolute(Path::new(settings.export_path.trim()));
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
        if let Some(job) = &self.export {
            ui.add(
                egui::ProgressBar::new(job.progress())
                    .show_percentage()
                    .text(format!("exporting {}", job.out.display())),
            );
        } else {
            let source = cx.last_recording.map(Path::to_path_buf).or_else(|| {
                (!settings.replay_path.trim().is_empty())
                    .then(|| PathBuf::from(settings.replay_path.trim()))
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
                actions.push(Action::StartExport(p));
            }
        }
        actions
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
fn raw_switch_ui(ui: &mut egui::Ui, settings: &mut Settings, recording: bool) -> Option<Action> {
    let mut raw = settings.record_raw;
    let live = settings.source != crate::settings::SourceKind::Replay;
    let mut action = None;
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
        settings.record_raw = raw;
        if live {
            action = Some(Action::StartSource);
        }
    }
    if settings.record_raw && !live {
        ui.weak("a replay plays what was recorded: raw data comes from live boards only");
    }
    action
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ui::testing;
    use egui_kittest::kittest::Queryable;
    use ubk_core::model::BodyModel;

    /// The panel with a source running (or not), `last` the last recording.
    fn harness(
        running: bool,
        last: Option<PathBuf>,
    ) -> egui_kittest::Harness<'static, ((RecordPanel, Settings), Vec<Action>)> {
        let dir =
            std::env::temp_dir().join(format!("ubk-tracker-record-ui-{}", std::process::id()));
        let settings = Settings {
            record_dir: dir.display().to_string(),
            export_path: dir.join("out.csv").display().to_string(),
            ..Settings::default()
        };
        testing::harness(
            (RecordPanel::default(), settings),
            move |ui, (panel, settings)| {
                let model = BodyModel::default();
                let cx = PanelContext {
                    running,
                    last_recording: last.as_deref(),
                    ..PanelContext::idle(&model)
                };
                panel.ui(ui, settings, &cx)
            },
        )
    }

    #[test]
    fn start_recording_asks_to_record_only_while_a_source_runs() {
        let mut h = harness(true, None);
        h.get_by_label("Start recording").click();
        h.run();
        assert_eq!(h.state().1, [Action::StartRecording]);

        let mut h = harness(false, None);
        h.get_by_label("Start recording").click();
        h.run();
        assert!(h.state().1.is_empty(), "{:?}", h.state().1);
    }

    #[test]
    fn the_last_recording_is_offered_for_export_and_replay_and_nothing_is_before_one() {
        let last = PathBuf::from("/tmp/walk.ubkrec");
        let mut h = harness(true, Some(last.clone()));
        h.get_by_label("Export walk.ubkrec").click();
        h.run();
        h.get_by_label("Replay it").click();
        h.run();
        assert_eq!(
            h.state().1,
            [
                Action::StartExport(last.clone()),
                Action::ReplayRecording(last)
            ]
        );

        let mut h = harness(true, None);
        h.get_by_label("Export (record something first)").click();
        h.run();
        assert!(h.state().1.is_empty(), "{:?}", h.state().1);
    }

    #[test]
    fn record_raw_restarts_a_live_source_but_not_a_replay() {
        let mut h = harness(true, None);
        h.get_by_label("Record raw sensor data").click();
        h.run();
        assert!(h.state().0.1.record_raw);
        assert_eq!(h.state().1, [Action::StartSource]);

        let mut h = harness(true, None);
        h.state_mut().0.1.source = crate::settings::SourceKind::Replay;
        h.get_by_label("Record raw sensor data").click();
        h.run();
        assert!(h.state().0.1.record_raw);
        assert!(h.state().1.is_empty(), "{:?}", h.state().1);
    }
}
