//! The "Browse…" buttons: which dialog each path field asks for, and how the chosen file
//! fills the field. The typed field stays the way to give a path; a dialog only fills it.
//! The dialogs themselves run off the UI thread ([`crate::file_dialog`]).

use crate::app::TrackerApp;
use crate::file_dialog::{DialogKind, DialogOutcome, DialogPurpose, DialogRequest, Filter};
use crate::session::Message;
use std::path::{Path, PathBuf};

/// The export formats, as the save dialog offers them (by the destination's extension).
const EXPORT_FILTERS: [(&str, &str); 4] = [
    ("CSV", "csv"),
    ("OpenSim motion (.mot)", "mot"),
    ("OpenSense (.sto)", "sto"),
    ("BVH", "bvh"),
];

/// The extension a picked export destination gets when the user typed none.
const DEFAULT_EXPORT_EXTENSION: &str = "csv";

impl TrackerApp {
    /// Opens the file dialog for `purpose`; its answer fills the field in a later frame.
    /// Nothing happens while another dialog is open.
    pub fn browse(&mut self, purpose: DialogPurpose) {
        let request = self.dialog_request(purpose);
        let ctx = self.ctx();
        if !self
            .dialogs
            .open(purpose, request, move || ctx.request_repaint())
        {
            self.push_message(Message::info("A file dialog is already open"));
        }
    }

    /// The dialog `purpose` shows: its filters, and the folder and name the field holds now.
    pub fn dialog_request(&self, purpose: DialogPurpose) -> DialogRequest {
        let s = &self.settings;
        let recording = Filter::new("ubk recording", &[crate::files::RECORDING_EXTENSION]);
        let toml = Filter::new("Body model (TOML)", &["toml"]);
        let (kind, title, filters, typed) = match purpose {
            DialogPurpose::Recording => (
                DialogKind::Save,
                "Record to",
                vec![recording],
                s.record_path(),
            ),
            DialogPurpose::Export => (
                DialogKind::Save,
                "Export to",
                export_filters(&export_extension(s.export_path.trim())),
                PathBuf::from(s.export_path.trim()),
            ),
            DialogPurpose::Replay => (
                DialogKind::Open,
                "Recording to replay",
                vec![recording, Filter::new("All files", &["*"])],
                if s.replay_path.trim().is_empty() {
                    // Where the recordings go: the likeliest place to find one.
                    s.record_path()
                } else {
                    PathBuf::from(s.replay_path.trim())
                },
            ),
            DialogPurpose::LoadBody => (
                DialogKind::Open,
                "Load a body model",
                vec![toml],
                PathBuf::from(s.body_file.trim()),
            ),
            DialogPurpose::SaveBody => (
                DialogKind::Save,
                "Save the body model as",
                vec![toml],
                PathBuf::from(s.body_file.trim()),
            ),
        };
        let typed = crate::files::absolute(&typed);
        DialogRequest {
            kind,
            title: title.to_owned(),
            filters,
            directory: typed.parent().filter(|d| d.is_dir()).map(Path::to_path_buf),
            file_name: (kind == DialogKind::Save)
                .then(|| typed.file_name().map(|n| n.to_string_lossy().into_owned()))
                .flatten(),
        }
    }

    /// Takes the open dialog's answer, if it has come: a chosen file fills its field (and
    /// for the body model is loaded or saved); a cancel changes nothing.
    pub fn poll_dialogs(&mut self) {
        let Some((purpose, outcome)) = self.dialogs.poll() else {
            return;
        };
        match outcome {
            DialogOutcome::Picked(path) => self.use_picked(purpose, path),
            DialogOutcome::Cancelled => {}
            DialogOutcome::Unavailable(why) => self.push_message(Message::error(why)),
        }
    }

    fn use_picked(&mut self, purpose: DialogPurpose, path: PathBuf) {
        match purpose {
            DialogPurpose::Recording => {
                if let Some(name) = path.file_name() {
                    self.settings.record_name = name.to_string_lossy().into_owned();
                    self.settings.record_dir = path
                        .parent()
                        .map(|d| d.display().to_string())
                        .unwrap_or_default();
                }
                self.say_if_taken(&path, "a recording");
            }
            DialogPurpose::Export => {
                // A save dialog returns the name as typed: with no extension the format
                // would be unknown, so it gets the one the field had.
                let path = if path.extension().is_none() {
                    path.with_extension(export_extension(self.settings.export_path.trim()))
                } else {
                    path
                };
                self.settings.export_path = path.display().to_string();
                self.say_if_taken(&path, "an export");
            }
            DialogPurpose::Replay => self.settings.replay_path = path.display().to_string(),
            DialogPurpose::LoadBody => {
                self.settings.body_file = path.display().to_string();
                self.load_body();
            }
            DialogPurpose::SaveBody => {
                // The save dialog has asked before offering an existing file: replacing
                // it is what the user chose (the message says so).
                self.settings.body_file = path.display().to_string();
                self.save_body();
            }
        }
    }

    /// The recording and export rule: a file is never replaced. A save dialog lets the
    /// user pick an existing file (after asking); the tracker still writes the next free
    /// name, and says so here as well as under the field.
    fn say_if_taken(&mut self, picked: &Path, what: &str) {
        if picked.symlink_metadata().is_err() {
            return;
        }
        let text = match crate::files::next_free_path(picked) {
            Some(next) => format!(
                "{} exists and {what} never replaces a file: it will go to {}",
                picked.display(),
                next.display()
            ),
            None => format!(
                "{} and every numbered name after it exist: choose another name",
                picked.display()
            ),
        };
        self.push_message(Message::info(text));
    }
}

/// The export filters, the one of `extension` first (so the dialog shows that format).
fn export_filters(extension: &str) -> Vec<Filter> {
    let mut filters: Vec<Filter> = EXPORT_FILTERS
        .iter()
        .map(|(name, ext)| Filter::new(name, &[ext]))
        .collect();
    if let Some(i) = EXPORT_FILTERS
        .iter()
        .position(|(_, e)| e.eq_ignore_ascii_case(extension))
    {
        filters[..=i].rotate_right(1);
    }
    filters
}

/// The export format's extension in `typed`, lower case (the default if it has none the
/// exporter knows).
fn export_extension(typed: &str) -> String {
    Path::new(typed)
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .filter(|e| EXPORT_FILTERS.iter().any(|(_, known)| known == e))
        .unwrap_or_else(|| DEFAULT_EXPORT_EXTENSION.to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::app::RunOptions;
    use crate::file_dialog::{DialogBackend, FileDialogs, UNAVAILABLE_MESSAGE};
    use crate::settings::{Settings, SourceKind};
    use std::sync::Arc;

    /// A dialog that always answers `0`.
    struct Answers(DialogOutcome);

    impl DialogBackend for Answers {
        fn run(&self, _: &DialogRequest) -> DialogOutcome {
            self.0.clone()
        }
    }

    /// A tracker with no source (an empty replay), its dialogs answered by `backend`.
    fn app_answering(outcome: DialogOutcome) -> TrackerApp {
        let ctx = egui::Context::default();
        let settings = Settings {
            source: SourceKind::Replay,
            ..Settings::default()
        };
        let mut app = TrackerApp::new(&ctx, settings, RunOptions::default()).unwrap();
        app.messages.clear();
        app.dialogs = FileDialogs::new(Arc::new(Answers(outcome)));
        app
    }

    /// Opens the export's dialog and ticks until its answer has been taken.
    fn browse_export(app: &mut TrackerApp) {
        app.browse(DialogPurpose::Export);
        let start = std::time::Instant::now();
        while app.dialogs.waiting_for().is_some() {
            assert!(start.elapsed().as_secs() < 10, "no answer");
            std::thread::sleep(std::time::Duration::from_millis(5));
            app.tick(0.0);
        }
    }

    #[test]
    fn no_dialog_says_so_once_and_a_cancel_says_nothing_both_keep_the_typed_path() {
        let mut app = app_answering(DialogOutcome::Unavailable(UNAVAILABLE_MESSAGE.into()));
        app.settings.export_path = "typed.bvh".into();
        browse_export(&mut app);
        assert_eq!(app.settings.export_path, "typed.bvh");
        let lines = app.messages.lines();
        assert_eq!(lines.len(), 1, "{lines:?}");
        assert!(lines[0].message.is_error);
        assert!(lines[0].message.text.contains("type the path instead"));
        // Asking again repeats the same line (counted), not a second one.
        browse_export(&mut app);
        assert_eq!(app.messages.lines().len(), 1);

        let mut app = app_answering(DialogOutcome::Cancelled);
        app.settings.export_path = "typed.bvh".into();
        browse_export(&mut app);
        assert_eq!(app.settings.export_path, "typed.bvh");
        assert!(app.messages.is_empty(), "{:?}", app.messages.lines());
    }

    #[test]
    fn the_typed_format_is_offered_first_and_unknown_ones_fall_back_to_csv() {
        let first = |typed: &str| export_filters(&export_extension(typed))[0].extensions[0].clone();
        assert_eq!(first("walk.bvh"), "bvh");
        assert_eq!(first("walk.STO"), "sto");
        assert_eq!(first("walk"), "csv");
        assert_eq!(first("walk.txt"), "csv");
        // Every format stays on offer.
        let all = export_filters("mot");
        assert_eq!(all.len(), 4);
        assert_eq!(
            all.iter()
                .map(|f| f.extensions[0].as_str())
                .collect::<Vec<_>>(),
            ["mot", "csv", "sto", "bvh"]
        );
    }
}
