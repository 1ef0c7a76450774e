//! The tracker's handle on `ubk_host::live`: starting and stopping sessions off the UI
//! thread, so that switching source never blocks or restarts the window.

pub use ubk_host::live::{
    BoardRunPhase, BoardRunStatus, BoardStatus, CalibrationPlan, CalibrationPose, CalibrationPoses,
    CalibrationReport, CalibrationState, CalibrationStep, Drift, GyroBiasOutcome, LinkState,
    LiveError, LiveSession, PortAssignment, RecordingStatus, ReplayStatus, SourceConfig,
    TumbleReport,
};
pub use ubk_host::pipeline::BodyFrame;

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender, TryRecvError, channel};
use ubk_core::model::BodyModel;

/// A function that wakes the UI (egui's `request_repaint`).
pub type UiWaker = Arc<dyn Fn() + Send + Sync>;

/// The outcome of something done off the UI thread.
enum Done {
    Started(u64, Box<Result<LiveSession, LiveError>>),
    RecordingStarted(Result<PathBuf, LiveError>),
    RecordingStopped(Result<RecordingStatus, LiveError>),
}

/// What [`SessionManager::poll`] found.
#[derive(Default)]
pub struct Polled {
    /// New solved frames, oldest first.
    pub frames: Vec<BodyFrame>,
    /// Messages to show (errors from the threads, results of operations).
    pub messages: Vec<Message>,
    /// A new session has just started (plots and wizard state should reset).
    pub started: bool,
    /// A recording has just been finished.
    pub recording_finished: Option<RecordingStatus>,
}

/// A message for the user.
#[derive(Debug, Clone, PartialEq)]
pub struct Message {
    /// True for errors.
    pub is_error: bool,
    /// The text.
    pub text: String,
}

impl Message {
    /// An error message.
    pub fn error(text: impl Into<String>) -> Self {
        Self {
            is_error: true,
            text: text.into(),
        }
    }
    /// An informational message.
    pub fn info(text: impl Into<String>) -> Self {
        Self {
            is_error: false,
            text: text.into(),
        }
    }
}

/// Owns the running [`LiveSession`] (if any) and starts the next one in the background.
pub struct SessionManager {
    session: Option<Arc<LiveSession>>,
    /// Generation of the newest start request: an older session that finishes starting late
    /// is dropped.
    generation: u64,
    starting: Option<String>,
    done_tx: Sender<Done>,
    done_rx: Receiver<Done>,
    waker: UiWaker,
    /// While set, the sessions' data does not wake the UI (an ended replay keeps solving).
    data_wakes_muted: Arc<AtomicBool>,
}

impl SessionManager {
    /// A manager with no session; `waker` is installed in every session it starts, and
    /// does nothing while `data_wakes_muted` is set.
    pub fn new(waker: UiWaker, data_wakes_muted: Arc<AtomicBool>) -> Self {
        let (done_tx, done_rx) = channel();
        Self {
            session: None,
            generation: 0,
            starting: None,
            done_tx,
            done_rx,
            waker,
            data_wakes_muted,
        }
    }

    /// Mutes (or unmutes) the session's data wakes: see [`SessionManager::new`].
    pub fn set_data_wakes_muted(&self, muted: bool) {
        self.data_wakes_muted.store(muted, Ordering::Relaxed);
    }

    /// True while the session's data does not wake the UI.
    pub fn data_wakes_muted(&self) -> bool {
        self.data_wakes_muted.load(Ordering::Relaxed)
    }

    /// Stops the running session and waits for it (when the window closes).
    pub fn stop_now(&mut self) {
        self.generation += 1;
        self.starting = None;
        if let Some(s) = self.session.take() {
            drop(s);
        }
    }

    /// The running session.
    pub fn session(&self) -> Option<&LiveSession> {
        self.session.as_deref()
    }

    /// A description of the source being started, while it starts.
    pub fn starting(&self) -> Option<&str> {
        self.starting.as_deref()
    }

    /// Stops the current session (in the background) and starts `config`, asking live
    /// boards for `streams`.
    pub fn switch(
        &mut self,
        config: SourceConfig,
        model: BodyModel,
        streams: ubk_proto::Streams,
        label: String,
    ) {
        self.generation += 1;
        let generation = self.generation;
        let old = self.session.take();
        self.starting = Some(label);
        let tx = self.done_tx.clone();
        let waker = Arc::clone(&self.waker);
        let muted = Arc::clone(&self.data_wakes_muted);
        muted.store(false, Ordering::Relaxed);
        std::thread::spawn(move || {
            // Stopping joins the old session's threads: never on the UI thread.
            drop(old);
            let result = LiveSession::start_with_streams(config, model, streams);
            if let Ok(s) = &result {
                let w = Arc::clone(&waker);
                s.set_waker(Box::new(move || {
                    if !muted.load(Ordering::Relaxed) {
                        w();
                    }
                }));
            }
            let _ = tx.send(Done::Started(generation, Box::new(result)));
            waker();
        });
    }

    /// Starts recording to `path` (the file is created off the UI thread).
    pub fn start_recording(&self, path: PathBuf) {
        let Some(session) = self.session.clone() else {
            return;
        };
        let tx = self.done_tx.clone();
        let waker = Arc::clone(&self.waker);
        std::thread::spawn(move || {
            let r = path
                .parent()
                .map_or(Ok(()), std::fs::create_dir_all)
                .map_err(LiveError::from)
                .and_then(|()| session.start_recording(&path))
                .map(|()| path);
            let _ = tx.send(Done::RecordingStarted(r));
            waker();
        });
    }

    /// Stops the recording (its file is flushed and closed off the UI thread).
    pub fn stop_recording(&self) {
        let Some(session) = self.session.clone() else {
            return;
        };
        let tx = self.done_tx.clone();
        let waker = Arc::clone(&self.waker);
        std::thread::spawn(move || {
            let r = session.stop_recording();
            let _ = tx.send(Done::RecordingStopped(r));
            waker();
        });
    }

    /// Collects what happened since the last call. Never blocks.
    pub fn poll(&mut self) -> Polled {
        let mut out = Polled::default();
        loop {
            match self.done_rx.try_recv() {
                Ok(Done::Started(generation, result)) => {
                    if generation != self.generation {
                        continue;
                    }
                    let label = self.starting.take().unwrap_or_default();
                    match *result {
                        Ok(s) => {
                            self.session = Some(Arc::new(s));
                            out.started = true;
                            out.messages.push(Message::info(format!("Source: {label}")));
                        }
                        Err(e) => out.messages.push(Message::error(format!("{label}: {e}"))),
                    }
                }
                Ok(Done::RecordingStarted(r)) => out.messages.push(match r {
                    Ok(p) => Message::info(format!("Recording to {}", p.display())),
                    Err(e) => Message::error(format!("Could not start the recording: {e}")),
                }),
                Ok(Done::RecordingStopped(r)) => match r {
                    Ok(status) => {
                        out.messages.push(Message::info(format!(
                            "Recorded {:.1} s, {} to {}",
                            status.elapsed_secs,
                            human_bytes(status.bytes),
                            status.path.display()
                        )));
                        out.recording_finished = Some(status);
                    }
                    Err(e) => out
                        .messages
                        .push(Message::error(format!("Could not stop the recording: {e}"))),
                },
                Err(TryRecvError::Empty | TryRecvError::Disconnected) => break,
            }
        }
        if let Some(s) = &self.session {
            out.frames = s.drain_frames();
            out.messages
                .extend(s.drain_errors().into_iter().map(Message::error));
        }
        out
    }
}

impl Drop for SessionManager {
    fn drop(&mut self) {
        // Joining the session's threads can take a moment: let a thread do it.
        if let Some(s) = self.session.take() {
            let _ = std::thread::Builder::new().spawn(move || drop(s));
        }
    }
}

/// `1.2 MB`-style sizes.
pub fn human_bytes(bytes: u64) -> String {
    let b = bytes as f64;
    if b >= 1e9 {
        format!("{:.2} GB", b / 1e9)
    } else if b >= 1e6 {
        format!("{:.1} MB", b / 1e6)
    } else if b >= 1e3 {
        format!("{:.1} kB", b / 1e3)
    } else {
        format!("{bytes} B")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_read_well() {
        assert_eq!(human_bytes(512), "512 B");
        assert_eq!(human_bytes(1_500), "1.5 kB");
        assert_eq!(human_bytes(2_345_678), "2.3 MB");
    }
}
