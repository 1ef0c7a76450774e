//! Native file dialogs, run off the UI thread, one at a time.
//!
//! A dialog is modal for the user but must not be for the window: the frame loop keeps
//! drawing the live body while it is open. [`FileDialogs::open`] runs a [`DialogBackend`]
//! on its own thread and [`FileDialogs::poll`] picks its answer up in a later frame. The
//! backend is the seam: [`NativeDialog`] asks the desktop (rfd: the XDG desktop portal over
//! D-Bus, else the `zenity` program, on Linux), tests pass their own.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, TryRecvError, channel};

/// What the user is told when the desktop has no file dialog at all.
pub const UNAVAILABLE_MESSAGE: &str = "No file dialog available on this desktop (install \
     xdg-desktop-portal or zenity); type the path instead";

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

/// The desktop's file dialog (rfd). On Linux: the XDG desktop portal, else `zenity`.
pub struct NativeDialog;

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
        let watch = rfd_failures::Watch::start();
        let answer = match request.kind {
            DialogKind::Open => pollster::block_on(dialog.pick_file()),
            DialogKind::Save => pollster::block_on(dialog.save_file()),
        };
        match answer {
            Some(file) => DialogOutcome::Picked(file.path().to_path_buf()),
            None if watch.no_dialog_shown() => {
                DialogOutcome::Unavailable(UNAVAILABLE_MESSAGE.to_owned())
            }
            None => DialogOutcome::Cancelled,
        }
    }
}

/// Telling "cancelled" from "no dialog could be shown": rfd answers `None` to both. It logs
/// (`log::error!`) each backend that failed, on the thread that drives the dialog, so a
/// logger that counts rfd's errors on that thread tells them apart: the portal failing and
/// then `zenity` failing means nothing was shown.
mod rfd_failures {
    use std::cell::Cell;
    use std::sync::OnceLock;

    thread_local! {
        /// rfd's "… with zenity" errors logged on this thread.
        static ZENITY_FAILURES: Cell<u32> = const { Cell::new(0) };
    }

    struct RfdLogger;

    impl log::Log for RfdLogger {
        fn enabled(&self, metadata: &log::Metadata) -> bool {
            metadata.level() == log::Level::Error && metadata.target().starts_with("rfd")
        }

        fn log(&self, record: &log::Record) {
            // rfd's last resort on Linux is zenity; its failure is logged "… with zenity: …"
            // (an error from the portal alone is followed by the zenity dialog).
            if self.enabled(record.metadata()) && record.args().to_string().contains("zenity") {
                ZENITY_FAILURES.with(|n| n.set(n.get().saturating_add(1)));
            }
        }

        fn flush(&self) {}
    }

    static LOGGER: RfdLogger = RfdLogger;

    /// True once the logger is installed (false if another one was first).
    fn installed() -> bool {
        static INSTALLED: OnceLock<bool> = OnceLock::new();
        *INSTALLED.get_or_init(|| {
            let ok = log::set_logger(&LOGGER).is_ok();
            if ok {
                log::set_max_level(log::LevelFilter::Error);
            }
            ok
        })
    }

    /// Failures counted from its start, on the current thread.
    pub(super) struct Watch {
        counting: bool,
        before: u32,
    }

    impl Watch {
        pub(super) fn start() -> Self {
            Self {
                counting: installed(),
                before: ZENITY_FAILURES.with(Cell::get),
            }
        }

        /// True if rfd showed nothing since [`Self::start`]. Without the logger (another
        /// one was installed first): true when there is neither `zenity` nor a D-Bus
        /// session to reach a portal on.
        pub(super) fn no_dialog_shown(&self) -> bool {
            if self.counting {
                ZENITY_FAILURES.with(Cell::get) != self.before
            } else {
                !super::on_path("zenity") && !super::session_bus_possible()
            }
        }
    }
}

/// True if a file named `program` is in a folder of `PATH` (where `Command` looks).
fn on_path(program: &str) -> bool {
    std::env::var_os("PATH").is_some_and(|paths| {
        std::env::split_paths(&paths).any(|dir| {
            let p = dir.join(program);
            p.metadata().is_ok_and(|m| m.is_file())
        })
    })
}

/// True if a D-Bus session bus may be there (its address is set, or its usual socket exists).
fn session_bus_possible() -> bool {
    std::env::var_os("DBUS_SESSION_BUS_ADDRESS").is_some()
        || std::env::var_os("XDG_RUNTIME_DIR")
            .is_some_and(|d| PathBuf::from(d).join("bus").exists())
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

    #[test]
    fn path_lookup_finds_only_executable_files_by_name() {
        // `sh` is on every PATH this builds on; a name nobody uses is not.
        assert!(on_path("sh"));
        assert!(!on_path("ubk-no-such-program-anywhere"));
    }
}
