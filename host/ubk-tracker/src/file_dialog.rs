//! Native file dialogs, run off the UI thread, one at a time.
//!
//! A dialog is modal for the user but must not be for the window: the frame loop keeps
//! drawing the live body while it is open. [`FileDialogs::open`] runs a [`DialogBackend`]
//! on its own thread and [`FileDialogs::poll`] picks its answer up in a later frame. The
//! backend is the seam: [`NativeDialog`] asks the desktop, tests pass their own. On Linux
//! and the BSDs the desktop's dialog is a program: `zenity` (GNOME's, on most desktops), else
//! `kdialog` (KDE's); no crate is built for it. On Windows and macOS it is the system's own
//! dialog through the `rfd` crate.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, TryRecvError, channel};

/// What the user is told when the desktop has no file dialog at all.
pub const UNAVAILABLE_MESSAGE: &str = "No file dialog available on this desktop (install \
     zenity or kdialog); type the path instead";

/// Open an existing file, or choose where to save one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DialogKind {
    /// Pick an existing file.
    Open,
    /// Choose a file to write (the dialog may offer an existing one, asking first).
    Save,
}

/// A named set of file extensions the dialog offers (`("CSV", ["csv"])`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Filter {
    /// What the user sees.
    pub name: String,
    /// Extensions without the dot.
    pub extensions: Vec<String>,
}

impl Filter {
    /// A filter named `name` over `extensions`.
    pub fn new(name: &str, extensions: &[&str]) -> Self {
        Self {
            name: name.to_owned(),
            extensions: extensions.iter().map(|e| (*e).to_owned()).collect(),
        }
    }
}

/// One dialog to show.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DialogRequest {
    /// Open or save.
    pub kind: DialogKind,
    /// The dialog's title.
    pub title: String,
    /// Filters, the one offered first first.
    pub filters: Vec<Filter>,
    /// The folder it starts in.
    pub directory: Option<PathBuf>,
    /// The file name it proposes (save dialogs).
    pub file_name: Option<String>,
}

/// What a dialog answered.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DialogOutcome {
    /// The user chose this file.
    Picked(PathBuf),
    /// The user closed the dialog without choosing.
    Cancelled,
    /// No dialog could be shown; the text says why (for the message line).
    Unavailable(String),
}

/// Something that shows a file dialog and waits for its answer (it may block: it runs on a
/// thread of its own).
pub trait DialogBackend: Send + Sync + 'static {
    /// Shows `request` and returns the user's answer.
    fn run(&self, request: &DialogRequest) -> DialogOutcome;
}

/// The path field a dialog's answer goes to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DialogPurpose {
    /// Record / export: the recording's folder and file name.
    Recording,
    /// Record / export: the export destination.
    Export,
    /// Source: the recording to replay.
    Replay,
    /// Body: a body model to load (and load it).
    LoadBody,
    /// Body: where to save the body model (and save it).
    SaveBody,
}

/// An answer on its way from the dialog's thread.
struct Pending {
    purpose: DialogPurpose,
    answer: Receiver<DialogOutcome>,
}

/// Calls its function when dropped.
struct WakeOnDrop<F: Fn()>(F);

impl<F: Fn()> Drop for WakeOnDrop<F> {
    fn drop(&mut self) {
        (self.0)();
    }
}

/// The tracker's file dialogs: at most one open at a time.
pub struct FileDialogs {
    backend: Arc<dyn DialogBackend>,
    pending: Option<Pending>,
}

impl Default for FileDialogs {
    /// The desktop's own dialogs ([`NativeDialog`]).
    fn default() -> Self {
        Self::new(Arc::new(NativeDialog))
    }
}

impl FileDialogs {
    /// Dialogs shown by `backend`.
    pub fn new(backend: Arc<dyn DialogBackend>) -> Self {
        Self {
            backend,
            pending: None,
        }
    }

    /// Shows `request` on a new thread; `wake` is called once it has answered (it should ask
    /// for a frame, which then calls [`Self::poll`]). Refused (false) while another dialog
    /// is open.
    pub fn open(
        &mut self,
        purpose: DialogPurpose,
        request: DialogRequest,
        wake: impl Fn() + Send + 'static,
    ) -> bool {
        if self.pending.is_some() {
            return false;
        }
        let (tx, answer) = channel();
        let backend = Arc::clone(&self.backend);
        let spawned = std::thread::Builder::new()
            .name("file dialog".into())
            .spawn(move || {
                // Woken however the thread ends: a backend that panics still frees the
                // button (`poll` reads the lost answer as unavailable).
                // (Declared after it, the sender goes first: the answer, or its loss, is
                // there when the UI wakes.)
                let _wake = WakeOnDrop(wake);
                let tx = tx;
                let outcome = backend.run(&request);
                let _ = tx.send(outcome);
            });
        match spawned {
            Ok(_) => {
                self.pending = Some(Pending { purpose, answer });
                true
            }
            Err(_) => false,
        }
    }

    /// The field an open dialog will fill, if one is open.
    pub fn waiting_for(&self) -> Option<DialogPurpose> {
        self.pending.as_ref().map(|p| p.purpose)
    }

    /// The open dialog's answer, once it has one. Never blocks.
    pub fn poll(&mut self) -> Option<(DialogPurpose, DialogOutcome)> {
        let pending = self.pending.as_ref()?;
        let outcome = match pending.answer.try_recv() {
            Ok(o) => o,
            Err(TryRecvError::Empty) => return None,
            Err(TryRecvError::Disconnected) => {
                DialogOutcome::Unavailable("the file dialog stopped without an answer".into())
            }
        };
        let purpose = pending.purpose;
        self.pending = None;
        Some((purpose, outcome))
    }
}

/// The desktop's file dialog: `zenity`, else `kdialog` ([`dialog_program`]).
#[cfg(not(any(windows, target_os = "macos")))]
pub struct NativeDialog;

#[cfg(not(any(windows, target_os = "macos")))]
impl DialogBackend for NativeDialog {
    fn run(&self, request: &DialogRequest) -> DialogOutcome {
        for program in [DialogProgram::Zenity, DialogProgram::Kdialog] {
            let output = std::process::Command::new(program.name())
                .args(program.args(request))
                .stdin(std::process::Stdio::null())
                .output();
            match output {
                // Not installed: the next one.
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
                Err(e) => {
                    return DialogOutcome::Unavailable(format!(
                        "{}: {e}; type the path instead",
                        program.name()
                    ));
                }
                Ok(out) => return dialog_program::outcome(program, &out),
            }
        }
        DialogOutcome::Unavailable(UNAVAILABLE_MESSAGE.to_owned())
    }
}

#[cfg(not(any(windows, target_os = "macos")))]
pub use dialog_program::DialogProgram;

/// The dialog programs of the Linux desktops: their command lines and how they answer.
#[cfg(not(any(windows, target_os = "macos")))]
pub mod dialog_program {
    use super::{DialogKind, DialogOutcome, DialogRequest};
    use std::path::PathBuf;

    /// A program that shows a file dialog and prints the chosen path.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub enum DialogProgram {
        /// GNOME's `zenity --file-selection`.
        Zenity,
        /// KDE's `kdialog --getopenfilename` / `--getsavefilename`.
        Kdialog,
    }

    impl DialogProgram {
        /// The program's name (looked up on `PATH`).
        pub fn name(self) -> &'static str {
            match self {
                Self::Zenity => "zenity",
                Self::Kdialog => "kdialog",
            }
        }

        /// Its arguments for `request`.
        pub fn args(self, request: &DialogRequest) -> Vec<String> {
            let start = start_path(request);
            match self {
                Self::Zenity => {
                    let mut args = vec!["--file-selection".to_owned()];
                    if request.kind == DialogKind::Save {
                        // Asks before the user picks a file that exists.
                        args.extend(["--save".to_owned(), "--confirm-overwrite".to_owned()]);
                    }
                    for f in &request.filters {
                        args.push("--file-filter".to_owned());
                        args.push(format!("{} | {}", f.name, patterns(f)));
                    }
                    if let Some(start) = start {
                        args.push("--filename".to_owned());
                        args.push(start);
                    }
                    args.push("--title".to_owned());
                    args.push(request.title.clone());
                    args
                }
                Self::Kdialog => {
                    let verb = match request.kind {
                        DialogKind::Open => "--getopenfilename",
                        DialogKind::Save => "--getsavefilename",
                    };
                    let filters: Vec<String> = request
                        .filters
                        .iter()
                        .map(|f| format!("{} ({})", f.name, patterns(f)))
                        .collect();
                    vec![
                        verb.to_owned(),
                        start.unwrap_or_else(|| ".".to_owned()),
                        filters.join("|"),
                        "--title".to_owned(),
                        request.title.clone(),
                    ]
                }
            }
        }
    }

    /// A filter's glob patterns: `*.ext` each, `*` for the extension `*` (every file, with or
    /// without an extension).
    fn patterns(filter: &super::Filter) -> String {
        let globs: Vec<String> = filter
            .extensions
            .iter()
            .map(|e| {
                if e == "*" {
                    "*".to_owned()
                } else {
                    format!("*.{e}")
                }
            })
            .collect();
        globs.join(" ")
    }

    /// Where the dialog starts: the proposed file in the folder, the folder (with a
    /// trailing `/`, so that it is opened, not proposed as a name), or the file alone.
    fn start_path(request: &DialogRequest) -> Option<String> {
        match (&request.directory, &request.file_name) {
            (Some(dir), Some(name)) => Some(dir.join(name).display().to_string()),
            (Some(dir), None) => Some(format!("{}/", dir.display())),
            (None, Some(name)) => Some(name.clone()),
            (None, None) => None,
        }
    }

    /// What `program`'s exit and output mean: status 0 and a path printed is the choice;
    /// status 1 is a cancel (both programs' convention), unless the program could not reach
    /// a display; anything else is a failure, named.
    pub fn outcome(program: DialogProgram, out: &std::process::Output) -> DialogOutcome {
        let stdout = String::from_utf8_lossy(&out.stdout);
        let stderr = String::from_utf8_lossy(&out.stderr);
        let path = stdout.lines().next().unwrap_or("").trim_end_matches('\r');
        match out.status.code() {
            Some(0) if !path.is_empty() => DialogOutcome::Picked(PathBuf::from(path)),
            Some(0) => DialogOutcome::Cancelled,
            Some(1) if !stderr.to_lowercase().contains("display") => DialogOutcome::Cancelled,
            status => {
                let why = stderr
                    .lines()
                    .map(str::trim)
                    .rfind(|l| !l.is_empty())
                    .unwrap_or("no message");
                let code = status.map_or_else(|| "a signal".to_owned(), |c| c.to_string());
                DialogOutcome::Unavailable(format!(
                    "{} failed (exit {code}: {why}); type the path instead",
                    program.name()
                ))
            }
        }
    }
}

/// The system's file dialog (rfd: the Windows and macOS dialogs).
#[cfg(any(windows, target_os = "macos"))]
pub struct NativeDialog;

#[cfg(any(windows, target_os = "macos"))]
impl DialogBackend for NativeDialog {
    fn run(&self, request: &DialogRequest) -> DialogOutcome {
        let mut dialog = rfd::AsyncFileDialog::new().set_title(&request.title);
        for f in &request.filters {
            dialog = dialog.add_filter(&f.name, &f.extensions);
        }
        if let Some(dir) = &request.directory {
            dialog = dialog.set_directory(dir);
        }
        if let Some(name) = &request.file_name {
            dialog = dialog.set_file_name(name);
        }
        // The system dialog is always there: `None` is a cancel.
        let answer = match request.kind {
            DialogKind::Open => pollster::block_on(dialog.pick_file()),
            DialogKind::Save => pollster::block_on(dialog.save_file()),
        };
        match answer {
            Some(file) => DialogOutcome::Picked(file.path().to_path_buf()),
            None => DialogOutcome::Cancelled,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::time::{Duration, Instant};

    /// Answers what it was given, after its gate opens; counts the calls.
    struct Scripted {
        answer: DialogOutcome,
        calls: AtomicUsize,
        gate: Mutex<()>,
    }

    impl DialogBackend for Scripted {
        fn run(&self, _: &DialogRequest) -> DialogOutcome {
            let _open = self.gate.lock();
            self.calls.fetch_add(1, Ordering::SeqCst);
            self.answer.clone()
        }
    }

    fn request() -> DialogRequest {
        DialogRequest {
            kind: DialogKind::Save,
            title: "Export to".into(),
            filters: vec![Filter::new("CSV", &["csv"])],
            directory: None,
            file_name: Some("session.csv".into()),
        }
    }

    fn wait_for(d: &mut FileDialogs) -> (DialogPurpose, DialogOutcome) {
        let start = Instant::now();
        loop {
            if let Some(a) = d.poll() {
                return a;
            }
            assert!(start.elapsed() < Duration::from_secs(10), "no answer");
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    #[test]
    fn one_dialog_at_a_time_and_its_answer_arrives_with_its_purpose() {
        let backend = Arc::new(Scripted {
            answer: DialogOutcome::Picked("/tmp/x.csv".into()),
            calls: AtomicUsize::new(0),
            gate: Mutex::new(()),
        });
        let mut d = FileDialogs::new(backend.clone());
        let woken = Arc::new(AtomicUsize::new(0));
        let gate = backend.gate.lock();
        let w = Arc::clone(&woken);
        assert!(d.open(DialogPurpose::Export, request(), move || {
            w.fetch_add(1, Ordering::SeqCst);
        }));
        assert_eq!(d.waiting_for(), Some(DialogPurpose::Export));
        assert!(
            !d.open(DialogPurpose::Replay, request(), || {}),
            "a second dialog is refused while one is open"
        );
        assert_eq!(d.poll(), None, "no answer before the dialog returns");
        drop(gate);
        assert_eq!(
            wait_for(&mut d),
            (
                DialogPurpose::Export,
                DialogOutcome::Picked("/tmp/x.csv".into())
            )
        );
        assert_eq!(d.waiting_for(), None);
        assert_eq!(backend.calls.load(Ordering::SeqCst), 1);
        assert_eq!(woken.load(Ordering::SeqCst), 1, "the UI is woken once");
        assert!(
            d.open(DialogPurpose::Replay, request(), || {}),
            "free again"
        );
    }

    #[test]
    fn a_backend_that_dies_reads_as_unavailable() {
        struct Dies;
        impl DialogBackend for Dies {
            fn run(&self, _: &DialogRequest) -> DialogOutcome {
                panic!("the dialog library crashed");
            }
        }
        let mut d = FileDialogs::new(Arc::new(Dies));
        let woken = Arc::new(AtomicUsize::new(0));
        let w = Arc::clone(&woken);
        assert!(d.open(DialogPurpose::LoadBody, request(), move || {
            w.fetch_add(1, Ordering::SeqCst);
        }));
        let (purpose, outcome) = wait_for(&mut d);
        assert_eq!(purpose, DialogPurpose::LoadBody);
        assert!(
            matches!(outcome, DialogOutcome::Unavailable(_)),
            "{outcome:?}"
        );
        assert_eq!(woken.load(Ordering::SeqCst), 1, "woken despite the panic");
    }

    #[cfg(not(any(windows, target_os = "macos")))]
    #[test]
    fn the_dialog_programs_get_the_request_on_their_command_lines() {
        let save = DialogRequest {
            kind: DialogKind::Save,
            title: "Export to".into(),
            filters: vec![
                Filter::new("CSV", &["csv"]),
                Filter::new("BVH", &["bvh"]),
                Filter::new("All files", &["*"]),
            ],
            directory: Some("/data/takes".into()),
            file_name: Some("walk.csv".into()),
        };
        assert_eq!(
            DialogProgram::Zenity.args(&save).join(" "),
            "--file-selection --save --confirm-overwrite --file-filter CSV | *.csv \
             --file-filter BVH | *.bvh --file-filter All files | * \
             --filename /data/takes/walk.csv --title Export to"
        );
        assert_eq!(
            DialogProgram::Kdialog.args(&save),
            [
                "--getsavefilename",
                "/data/takes/walk.csv",
                "CSV (*.csv)|BVH (*.bvh)|All files (*)",
                "--title",
                "Export to"
            ]
        );
        let open = DialogRequest {
            kind: DialogKind::Open,
            file_name: None,
            filters: vec![],
            ..save
        };
        assert_eq!(
            DialogProgram::Zenity.args(&open).join(" "),
            "--file-selection --filename /data/takes/ --title Export to"
        );
        assert_eq!(
            DialogProgram::Kdialog.args(&open)[..2],
            ["--getopenfilename", "/data/takes/"]
        );
    }

    #[cfg(not(any(windows, target_os = "macos")))]
    #[test]
    fn a_dialog_program_s_exit_reads_as_a_choice_a_cancel_or_a_named_failure() {
        use std::os::unix::process::ExitStatusExt;
        let out = |code: i32, stdout: &str, stderr: &str| std::process::Output {
            status: std::process::ExitStatus::from_raw(code << 8),
            stdout: stdout.as_bytes().to_vec(),
            stderr: stderr.as_bytes().to_vec(),
        };
        let z = DialogProgram::Zenity;
        assert_eq!(
            dialog_program::outcome(z, &out(0, "/data/walk.csv\n", "Gtk-WARNING: x")),
            DialogOutcome::Picked("/data/walk.csv".into())
        );
        assert_eq!(
            dialog_program::outcome(z, &out(1, "", "")),
            DialogOutcome::Cancelled
        );
        let DialogOutcome::Unavailable(no_display) =
            dialog_program::outcome(z, &out(1, "", "cannot open display: :9"))
        else {
            panic!("no display is not a cancel");
        };
        assert!(no_display.contains("zenity failed (exit 1: cannot open display: :9)"));
        let DialogOutcome::Unavailable(odd) =
            dialog_program::outcome(DialogProgram::Kdialog, &out(5, "", ""))
        else {
            panic!("exit 5 is not a choice");
        };
        assert!(
            odd.starts_with("kdialog failed (exit 5: no message)"),
            "{odd}"
        );
    }
}
