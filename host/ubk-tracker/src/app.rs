//! The tracker's session, the data its panels share, and the logic their actions run
//! ([`TrackerApp::apply`]). The panels, each with its own state, live in [`crate::ui`].

use crate::bench::Bench;
use crate::export::ExportJob;
use crate::history::{History, Sample};
use crate::messages::MessageLog;
use crate::moveid::{MoveDetector, swap_assignments};
use crate::session::{BodyFrame, Message, PortAssignment, SessionManager, SourceConfig, UiWaker};
use crate::settings::{Settings, SourceKind};
use crate::stream::StreamSwitch;
use crate::ui::{Action, PanelContext, Panels, ReplayCommand};
use crate::wizard::{CalibWizard, WizardAction};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use ubk_core::model::{BodyModel, Segment};
use ubk_sim::motion::MotionScript;

/// Options of one run (from the command line), not persisted.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Run this many frames with continuous repaint, print the frame-time JSON, and quit.
    pub bench_frames: Option<u32>,
    /// Print the 3D view's rectangle (physical pixels) to stdout, for the screenshot check.
    pub print_view_rect: bool,
    /// Show this fixed pose instead of starting a source (the screenshot check).
    pub test_pose: Option<crate::test_pose::TestPose>,
    /// Write what the 3D view should show, per pixel, here once it is drawn
    /// ([`crate::view_check`]).
    pub view_reference: Option<PathBuf>,
    /// The most frames a second live data asks for (`crate::repaint::live_repaint_hz` of
    /// the renderer; `None`: [`crate::repaint::LIVE_REPAINT_HZ`]).
    pub live_repaint_hz: Option<f64>,
}

/// The control panel's tabs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum Tab {
    /// Choose and control the source.
    Source,
    /// Boards and their segments (the first screen: what is connected, and what to do).
    #[default]
    Sensors,
    /// The calibration wizard.
    Calibration,
    /// Record and export.
    Record,
    /// Body dimensions.
    Body,
}

impl Tab {
    /// Every tab, in display order.
    pub const ALL: [Tab; 5] = [
        Tab::Source,
        Tab::Sensors,
        Tab::Calibration,
        Tab::Record,
        Tab::Body,
    ];

    /// The tab's title.
    pub fn label(self) -> &'static str {
        match self {
            Tab::Source => "Source",
            Tab::Sensors => "Sensors",
            Tab::Calibration => "Calibration",
            Tab::Record => "Record / export",
            Tab::Body => "Body",
        }
    }
}

/// Frames up to this long after a replay's duration still belong to it, seconds.
const REPLAY_END_SLACK_SECS: f64 = 0.05;

/// How long an ended replay keeps repainting on data after a seek or play, seconds.
const REPLAY_GRACE_SECS: f64 = 1.0;

/// How long a source's first frames are left out of the plots, seconds.
pub const SETTLE_SECS: f64 = 0.5;

/// The tracker application: the session, the data the panels share, and the one place
/// their [`Action`]s are applied ([`TrackerApp::apply`]). Each panel's own state is the
/// panel's ([`crate::ui::Panels`]).
///
/// Outside the crate only the settings are a field; the rest is read through accessors.
/// The `pub(crate)` fields are for the rest of this type's own `impl`, which is split over
/// `bench.rs` (the `--bench-frames` harness), `browse.rs` (the file dialogs) and `lib.rs`
/// (eframe's hooks).
pub struct TrackerApp {
    /// Persisted settings: the user's choices, edited by the panels and saved by eframe
    /// (public: they are what a caller sets up a tracker with and what a test checks).
    pub settings: Settings,
    /// The live session and its background operations.
    pub(crate) sessions: SessionManager,
    /// The newest solved frame.
    pub(crate) latest: Option<BodyFrame>,
    /// The body model of the running session (with calibrated mounts once calibrated).
    model: BodyModel,
    /// The last recording finished in this run (offered for replay and export).
    pub(crate) last_recording: Option<PathBuf>,
    /// Messages shown in the window.
    pub(crate) messages: MessageLog,
    /// Solved frames received since the session started.
    frames_received: u64,
    /// Options of this run.
    pub(crate) options: RunOptions,
    /// Benchmark state, for `--bench-frames`.
    pub(crate) bench: Option<Bench>,
    /// UI clock of the current frame, seconds.
    pub(crate) now_secs: f64,
    /// The control panel's open tab.
    pub(crate) tab: Tab,
    /// The "Browse…" buttons' file dialogs (tests replace the backend).
    pub(crate) dialogs: crate::file_dialog::FileDialogs,
    /// The window's panels, each with its own state.
    pub(crate) panels: Panels,
    /// A replay waits (paused) for its boards to be listed: the fallback segments by board
    /// index, as they were when the last recording was made (see `prepare_replay`).
    pending_replay: Option<Vec<Option<Segment>>>,
    /// Until this UI time, an ended replay still repaints on data: the user has just sought
    /// or pressed play, and the status saying so may be a moment old.
    replay_grace_until_secs: f64,
    ctx: egui::Context,
    /// Frames before this time (session clock) are settling: not plotted.
    settle_until_secs: Option<f64>,
    /// Board segments when the running recording started, by board index.
    recorded_segments: Vec<Option<Segment>>,
    io_results: Arc<Mutex<Vec<IoResult>>>,
    waker: UiWaker,
    pacer: Arc<crate::repaint::RepaintPacer>,
}

/// The outcome of a small file operation done off the UI thread: a message, and body
/// dimensions when a body-model file was loaded.
type IoResult = (Message, Option<crate::body::BodyDims>);

impl TrackerApp {
    /// A tracker using `settings`, starting the configured source at once.
    pub fn new(
        ctx: &egui::Context,
        settings: Settings,
        options: RunOptions,
    ) -> Result<Self, ubk_core::model::ModelError> {
        crate::ui::install_style(ctx);
        let repaint_ctx = ctx.clone();
        // New data (and the threads' other news) asks for a frame through the pacer: the
        // 200 Hz of solved frames make at most `LIVE_REPAINT_HZ` frames a second, paced
        // from the frames themselves (`crate::repaint`).
        let pacer = Arc::new(crate::repaint::RepaintPacer::new(
            options
                .live_repaint_hz
                .unwrap_or(crate::repaint::LIVE_REPAINT_HZ),
        ));
        let data_pacer = Arc::clone(&pacer);
        let waker: UiWaker = Arc::new(move || {
            if let Some(delay) = data_pacer.on_data(std::time::Instant::now()) {
                repaint_ctx.request_repaint_after(delay);
            }
        });
        let bench = options.bench_frames.map(Bench::new);
        // A source that never ends (a data wake is muted only when a replay has ended).
        let data_wakes_muted = Arc::new(AtomicBool::new(false));
        let settings_tab = settings.tab;
        let mut app = Self {
            model: match settings.body.to_model() {
                Ok(m) => m,
                Err(_) => BodyModel::from_height(1.75)?,
            },
            settings,
            sessions: SessionManager::new(Arc::clone(&waker), Arc::clone(&data_wakes_muted)),
            latest: None,
            last_recording: None,
            messages: MessageLog::default(),
            frames_received: 0,
            // The sources panel lists the serial ports at once.
            panels: Panels::new(Arc::clone(&waker), &options),
            options,
            bench,
            now_secs: 0.0,
            tab: settings_tab,
            dialogs: crate::file_dialog::FileDialogs::default(),
            pending_replay: None,
            replay_grace_until_secs: 0.0,
            ctx: ctx.clone(),
            settle_until_secs: None,
            recorded_segments: Vec::new(),
            io_results: Arc::new(Mutex::new(Vec::new())),
            waker,
            pacer,
        };
        if let Some(pose) = app.options.test_pose {
            // One static frame and its camera; no source, so nothing replaces it.
            app.latest = Some(pose.frame(&app.model));
            app.settings.camera = pose.camera();
        } else {
            app.apply_source();
        }
        Ok(app)
    }

    /// The egui context the tracker runs in.
    pub fn ctx(&self) -> egui::Context {
        self.ctx.clone()
    }

    /// Shows a message in the window.
    pub fn push_message(&mut self, m: Message) {
        self.messages.push(m, self.now_secs);
    }

    /// Draws the window's panels and applies what they asked for.
    pub fn draw(&mut self, ui: &mut egui::Ui) {
        let session = self.sessions.session();
        // Gathered whatever the tab: a click on a tab draws it in this same frame (and an
        // idle window may draw no other). Six small records, copied under one lock.
        let boards = session.map(|s| s.boards()).unwrap_or_default();
        let recording = session.and_then(|s| s.recording());
        let cx = PanelContext {
            running: session.is_some(),
            starting: self.sessions.starting(),
            boards: &boards,
            replay: session.and_then(|s| s.replay()),
            recording: recording.as_ref(),
            latest: self.latest.as_ref(),
            model: &self.model,
            frames_received: self.frames_received,
            dialog_open: self.dialogs.waiting_for(),
            last_recording: self.last_recording.as_deref(),
        };
        let actions = self
            .panels
            .show(ui, &cx, &mut self.settings, &mut self.tab, &self.messages);
        for action in actions {
            self.apply(action);
        }
    }

    /// Does what a panel asked for.
    pub fn apply(&mut self, action: Action) {
        match action {
            Action::StartSource => self.apply_source(),
            Action::ApplyLiveSmooth => self.apply_live_smooth(),
            Action::Browse(purpose) => self.browse(purpose),
            Action::Replay(command) => self.control_replay(command),
            Action::SaveBody => self.save_body(),
            Action::LoadBody => self.load_body(),
            Action::StartRecording => self.start_recording(),
            Action::StopRecording => self.stop_recording(),
            Action::ReplayRecording(path) => self.replay(path),
            Action::StartExport(recording) => self.start_export(recording),
            Action::AssignSegment { board, segment } => self.assign(board, segment),
            Action::SwapMovedBoard { moved, target } => self.swap_moved_board(moved, target),
            Action::CalibrateBoardSensors { board, motion_secs } => {
                if let Some(session) = self.sessions.session()
                    && let Err(e) = session.calibrate_board_sensors(board, motion_secs)
                {
                    self.push_message(Message::error(format!(
                        "Could not start the board's calibration: {e}"
                    )));
                }
            }
            Action::ClearMessages => self.messages.clear(),
            Action::DismissMessage(index) => self.messages.dismiss(index),
        }
    }

    /// Runs a replay's transport control; a seek or a play lets an ended replay repaint
    /// again ([`TrackerApp::replay_control_used`]).
    fn control_replay(&mut self, command: ReplayCommand) {
        let Some(session) = self.sessions.session() else {
            return;
        };
        match command {
            ReplayCommand::Seek(position_secs) => session.seek(position_secs),
            ReplayCommand::SetPaused(paused) => session.set_paused(paused),
            ReplayCommand::SetSpeed(speed) => {
                session.set_speed(speed);
                return;
            }
        }
        self.replay_control_used();
    }

    /// The live session and its background operations.
    pub fn sessions(&self) -> &SessionManager {
        &self.sessions
    }

    /// Stops the running source now, waiting for it (as at exit).
    pub fn stop_now(&mut self) {
        self.sessions.stop_now();
    }

    /// The newest solved frame.
    pub fn latest(&self) -> Option<&BodyFrame> {
        self.latest.as_ref()
    }

    /// The body model of the running session (with calibrated mounts once calibrated).
    pub fn model(&self) -> &BodyModel {
        &self.model
    }

    /// The plots' data.
    pub fn history(&self) -> &History {
        self.panels.plots.history()
    }

    /// The calibration wizard.
    pub fn wizard(&self) -> &CalibWizard {
        self.panels.calibration.wizard()
    }

    /// A running "move this sensor" identification.
    pub fn move_detector(&self) -> Option<&MoveDetector> {
        self.panels.sensors.move_detector()
    }

    /// A running export.
    pub fn export(&self) -> Option<&ExportJob> {
        self.panels.record.export()
    }

    /// The last recording finished in this run.
    pub fn last_recording(&self) -> Option<&Path> {
        self.last_recording.as_deref()
    }

    /// The messages shown in the window.
    pub fn messages(&self) -> &MessageLog {
        &self.messages
    }

    /// Clears every message.
    pub fn clear_messages(&mut self) {
        self.messages.clear();
    }

    /// Solved frames received since the session started.
    pub fn frames_received(&self) -> u64 {
        self.frames_received
    }

    /// Options of this run.
    pub fn options(&self) -> &RunOptions {
        &self.options
    }

    /// The control panel's open tab.
    pub fn tab(&self) -> Tab {
        self.tab
    }

    /// Opens `tab` in the control panel.
    pub fn set_tab(&mut self, tab: Tab) {
        self.tab = tab;
    }

    /// The "Stream VMC" switch and its sender.
    pub fn stream(&self) -> &StreamSwitch {
        self.panels.stream.switch()
    }

    /// The "Stream VMC" switch, to change (its address).
    pub fn stream_mut(&mut self) -> &mut StreamSwitch {
        self.panels.stream.switch_mut()
    }

    /// The "Browse…" buttons' file dialogs.
    pub fn dialogs(&self) -> &crate::file_dialog::FileDialogs {
        &self.dialogs
    }

    /// The 3D view's rectangle in the last frame, points.
    pub fn view_rect(&self) -> Option<egui::Rect> {
        self.panels.view.view_rect()
    }

    /// The session configuration the settings describe, and a label for it.
    pub fn source_config(&self) -> Result<(SourceConfig, String), String> {
        source_config(&self.settings)
    }

    /// Stops the running source and starts the one the settings describe (in the
    /// background: the window keeps running).
    pub fn apply_source(&mut self) {
        let model = match self.settings.body.to_model() {
            Ok(m) => m,
            Err(e) => {
                self.push_message(Message::error(format!(
                    "Body model: {e}; keeping the previous one"
                )));
                self.model
            }
        };
        match self.source_config() {
            Ok((config, label)) => {
                self.model = model;
                self.pending_replay = matches!(config, SourceConfig::Replay { .. })
                    .then(|| self.recorded_segments.clone());
                let streams = if self.settings.record_raw {
                    ubk_host::serial::DEFAULT_STREAMS | ubk_proto::Streams::RAW
                } else {
                    ubk_host::serial::DEFAULT_STREAMS
                };
                self.sessions.switch(config, model, streams, label);
            }
            Err(e) => self.push_message(Message::error(e)),
        }
    }

    /// Lists serial ports on a background thread (the Source panel shows them).
    pub fn refresh_ports(&self) {
        self.panels.sources.refresh_ports();
    }

    /// A function a background thread calls with its outcome (it wakes the UI).
    pub fn io_result_slot(
        &self,
    ) -> impl Fn(Message, Option<crate::body::BodyDims>) + Send + 'static {
        let slot = Arc::clone(&self.io_results);
        let waker = Arc::clone(&self.waker);
        move |m, dims| {
            slot.lock()
                .unwrap_or_else(|p| p.into_inner())
                .push((m, dims));
            waker();
        }
    }

    /// Writes the body-model TOML to the file in the Body panel, on a background thread.
    /// Saving over an existing file is what Save means (and what a save dialog asked
    /// about): the message says the file was replaced.
    pub fn save_body(&mut self) {
        let path = PathBuf::from(self.settings.body_file.trim());
        match self.settings.body.to_toml() {
            Ok(text) => {
                let result = self.io_result_slot();
                std::thread::spawn(move || {
                    let replaced = path.exists();
                    let r = match std::fs::write(&path, text) {
                        Ok(()) if replaced => Message::info(format!(
                            "Saved the body model to {} (replaced the file there)",
                            path.display()
                        )),
                        Ok(()) => {
                            Message::info(format!("Saved the body model to {}", path.display()))
                        }
                        Err(e) => Message::error(format!("Saving {}: {e}", path.display())),
                    };
                    result(r, None);
                });
            }
            Err(e) => self.push_message(Message::error(e.to_string())),
        }
    }

    /// Reads the body-model TOML named in the Body panel, on a background thread.
    pub fn load_body(&mut self) {
        let path = PathBuf::from(self.settings.body_file.trim());
        let result = self.io_result_slot();
        std::thread::spawn(move || {
            match std::fs::read_to_string(&path)
                .map_err(|e| e.to_string())
                .and_then(|t| crate::body::BodyDims::from_toml(&t).map_err(|e| e.to_string()))
            {
                Ok(dims) => result(
                    Message::info(format!("Loaded the body model from {}", path.display())),
                    Some(dims),
                ),
                Err(e) => result(
                    Message::error(format!("Loading {}: {e}", path.display())),
                    None,
                ),
            }
        });
    }

    /// Polls the session and advances everything that depends on new data. Called once per
    /// frame before drawing.
    pub fn tick(&mut self, now_secs: f64) {
        // Before the data is taken: what arrives from now on asks for the next frame.
        self.pacer.frame_started(std::time::Instant::now());
        self.now_secs = now_secs;
        let mut polled = self.sessions.poll();
        self.follow_replay_end(&mut polled.frames);
        if polled.started {
            self.apply_live_smooth();
            self.panels.plots.clear();
            self.latest = None;
            self.frames_received = 0;
            self.panels.calibration.reset();
            self.panels.sensors.cancel_identification();
        }
        for m in polled.messages {
            self.push_message(m);
        }
        self.poll_dialogs();
        let io: Vec<IoResult> =
            std::mem::take(&mut *self.io_results.lock().unwrap_or_else(|p| p.into_inner()));
        for (m, dims) in io {
            if let Some(d) = dims {
                self.settings.body = d;
            }
            self.push_message(m);
        }
        if let Some(done) = polled.recording_finished {
            self.last_recording = Some(done.path);
        }
        if polled.started {
            self.settle_until_secs = None;
        }
        let settled = self.drop_settling_frames(&mut polled.frames);
        self.frames_received += polled.frames.len() as u64;
        if let Some(b) = self.bench.as_mut()
            && b.started_secs.is_some()
        {
            b.body_frames += polled.frames.len() as u64;
        }
        for f in &polled.frames[settled..] {
            self.panels.plots.push(Sample::of(f));
        }
        for f in &polled.frames {
            self.panels.sensors.push_frame(f);
        }
        if let Some(f) = polled.frames.last() {
            self.latest = Some(*f);
            let stream = self.panels.stream.switch_mut();
            if stream.is_on() {
                let calibrated = self.sessions.session().is_some_and(|s| {
                    matches!(s.calibration(), ubk_host::live::CalibrationState::Done(_))
                });
                stream.publish(f, calibrated);
            }
        }
        self.prepare_replay();
        if let Some(session) = self.sessions.session() {
            self.model = session.body_model();
            let state = session.calibration();
            if let Some(WizardAction::StartCalibration(plan)) = self.panels.calibration.tick(&state)
                && let Err(e) = session.calibrate_plan(plan)
            {
                self.panels.calibration.failed(e.to_string());
            }
        }
        if let Some(swap) = self.panels.sensors.take_identified() {
            self.apply(swap);
        }
        if let Some(r) = self.panels.record.poll_export() {
            self.push_message(match r {
                Ok(done) => Message::info(format!(
                    "Exported {} frames to {}",
                    done.frames,
                    done.path.display()
                )),
                Err(e) => Message::error(format!("Export failed: {e}")),
            });
        }
        self.messages.expire(self.now_secs);
        if let Some(at) = self.messages.next_expiry_secs() {
            // The line goes away on its own, without waiting for input.
            let wait = (at - self.now_secs).max(0.0) + 0.05;
            self.ctx
                .request_repaint_after(std::time::Duration::from_secs_f64(wait));
        }
    }

    /// An ended replay: its worker keeps solving past the end (holding the last samples), so
    /// frames after the recording's duration are dropped (the clock, the frame counter and
    /// the plots stop), and its data no longer wakes the window (idle is idle).
    /// Turns the running session's live smoother on or off as [`Settings::live_smooth`]
    /// says.
    ///
    /// [`Settings::live_smooth`]: crate::settings::Settings::live_smooth
    pub fn apply_live_smooth(&mut self) {
        let lag = self
            .settings
            .live_smooth
            .then_some(crate::settings::LIVE_SMOOTH_LAG_FRAMES);
        if let Some(s) = self.sessions.session()
            && let Err(e) = s.set_smooth_lag(lag)
        {
            self.push_message(Message::error(format!("live smoothing: {e}")));
        }
    }

    fn follow_replay_end(&mut self, frames: &mut Vec<BodyFrame>) {
        let status = self.sessions.session().and_then(|s| s.replay());
        let ended = status.is_some_and(|r| r.finished);
        if let Some(r) = status {
            frames.retain(|f| f.t_secs <= r.duration_secs + REPLAY_END_SLACK_SECS);
        }
        self.sessions
            .set_data_wakes_muted(ended && self.now_secs >= self.replay_grace_until_secs);
    }

    /// Lets an ended replay repaint on data for a moment (after a seek or play: the status
    /// that says it is running again may lag).
    pub fn replay_control_used(&mut self) {
        self.replay_grace_until_secs = self.now_secs + REPLAY_GRACE_SECS;
        self.sessions.set_data_wakes_muted(false);
    }

    /// A source's first frames come before the boards' fusion has settled (the trunk's axial
    /// rotation starts anywhere in ±180°): they are drawn in the 3D view but left out of the
    /// plots, whose autoscale they would stretch for the whole window. Returns how many of
    /// `frames` (oldest first) are still settling.
    fn drop_settling_frames(&mut self, frames: &mut [BodyFrame]) -> usize {
        let Some(first) = frames.first() else {
            return 0;
        };
        let until = *self
            .settle_until_secs
            .get_or_insert(first.t_secs + SETTLE_SECS);
        frames.iter().take_while(|f| f.t_secs < until).count()
    }

    /// A replay starts paused until its boards are listed. The recording's header carries
    /// each port's segment, so they normally come up assigned; a board without one (a
    /// recording from before the header carried them: its hellos were sent before the
    /// recording started) gets the segment it had when this run recorded it, else index
    /// order. Then playing starts.
    fn prepare_replay(&mut self) {
        let Some(wanted) = &self.pending_replay else {
            return;
        };
        let Some(session) = self.sessions.session() else {
            return;
        };
        if session.replay().is_none() {
            return;
        }
        let boards = session.boards();
        if boards.is_empty() {
            return;
        }
        for (i, b) in boards.iter().enumerate() {
            if b.segment.is_none() {
                let segment = wanted.get(i).copied().flatten().or(Segment::from_index(i));
                if let Some(segment) = segment {
                    let _ = session.assign_segment(i, segment);
                }
            }
        }
        session.set_paused(false);
        self.pending_replay = None;
    }

    /// Starts "move this sensor" for `target`.
    pub fn identify_sensor(&mut self, target: Segment) {
        self.panels.sensors.identify_sensor(target);
    }

    /// "Move this sensor" found that the board on `moved` is the one for `target`: the two
    /// boards swap segments.
    fn swap_moved_board(&mut self, moved: Segment, target: Segment) {
        let Some(session) = self.sessions.session() else {
            return;
        };
        let boards: Vec<_> = session.boards().iter().map(|b| b.segment).collect();
        let mut result = Ok(());
        for (board, segment) in swap_assignments(&boards, moved, target) {
            result = result.and(session.assign_segment(board, segment));
        }
        let msg = match result {
            Ok(()) => Message::info(format!("The moved board is now on {target}")),
            Err(e) => Message::error(format!("Could not reassign the board: {e}")),
        };
        self.push_message(msg);
    }

    /// Assigns a board to a segment.
    pub fn assign(&mut self, board: usize, segment: Segment) {
        if let Some(s) = self.sessions.session()
            && let Err(e) = s.assign_segment(board, segment)
        {
            self.push_message(Message::error(format!("Could not assign the board: {e}")));
        }
    }

    /// Starts recording to the configured file, or to the next free number after it when
    /// that file exists (a recording never replaces another).
    pub fn start_recording(&mut self) {
        let wanted = crate::files::absolute(&self.settings.record_path());
        let Some(path) = crate::files::next_free_path(&wanted) else {
            self.push_message(Message::error(format!(
                "Not recording: {} and every numbered name after it exist; choose another \
                 file name in Record / export",
                wanted.display()
            )));
            return;
        };
        if let Some(s) = self.sessions.session() {
            self.recorded_segments = s.boards().iter().map(|b| b.segment).collect();
        }
        self.sessions.start_recording(path);
    }

    /// Where an export to the configured destination goes ([`export_destination`]).
    pub fn export_destination(&self) -> Option<PathBuf> {
        export_destination(&self.settings.export_path)
    }

    /// Stops the recording.
    pub fn stop_recording(&mut self) {
        self.sessions.stop_recording();
    }

    /// Switches to replaying `path`.
    pub fn replay(&mut self, path: PathBuf) {
        self.settings.replay_path = path.display().to_string();
        self.settings.source = SourceKind::Replay;
        self.apply_source();
    }

    /// Exports `recording` to the configured destination, off the UI thread.
    pub fn start_export(&mut self, recording: PathBuf) {
        if self.panels.record.export().is_some() {
            return;
        }
        let Some(out) = self.export_destination() else {
            self.push_message(Message::error(format!(
                "Export: {} and every numbered name after it exist; choose another file name",
                self.settings.export_path.trim()
            )));
            return;
        };
        let segments = self.recorded_segments.clone();
        match ExportJob::spawn(
            recording,
            out,
            self.model,
            segments,
            Arc::clone(&self.waker),
        ) {
            Ok(job) => self.panels.record.set_export(job),
            Err(e) => self.push_message(Message::error(format!("Export: {e}"))),
        }
    }
}

/// Where an export to `export_path` (as typed) goes: the path, made absolute, or the next
/// free number after it when that file exists (an export never replaces a file silently).
pub fn export_destination(export_path: &str) -> Option<PathBuf> {
    let wanted = crate::files::absolute(Path::new(export_path.trim()));
    crate::files::next_free_path(&wanted)
}

/// The session configuration the settings describe, and a label for it.
pub fn source_config(s: &Settings) -> Result<(SourceConfig, String), String> {
    match s.source {
        SourceKind::Simulator => {
            let script = MotionScript::parse(&s.script)
                .ok_or_else(|| format!("unknown motion script `{}`", s.script))?;
            Ok((
                SourceConfig::Simulator {
                    script,
                    seed: s.sim_seed,
                },
                format!("simulator, script {}", script.name()),
            ))
        }
        SourceKind::Serial => {
            let ports: Vec<_> = s
                .ports
                .iter()
                .filter(|p| !p.path.trim().is_empty())
                .map(|p| PortAssignment {
                    path: PathBuf::from(p.path.trim()),
                    segment: p.segment,
                })
                .collect();
            if ports.is_empty() {
                return Err("choose at least one serial port".into());
            }
            let n = ports.len();
            Ok((
                SourceConfig::Serial {
                    ports,
                    baud: s.baud,
                },
                format!("{n} serial port(s) at {} Bd", s.baud),
            ))
        }
        SourceKind::Replay => {
            if s.replay_path.trim().is_empty() {
                return Err("choose a recording to replay".into());
            }
            let path = PathBuf::from(s.replay_path.trim());
            let label = format!("replay of {}", path.display());
            // Paused until its boards have segments (see `TrackerApp::prepare_replay`).
            Ok((
                SourceConfig::Replay {
                    path,
                    speed: s.replay_speed,
                    start_paused: true,
                },
                label,
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::settings::PortChoice;

    /// A tracker with no source running (a replay of no file), its start-up message cleared.
    fn idle_app() -> TrackerApp {
        let settings = Settings {
            source: SourceKind::Replay,
            ..Settings::default()
        };
        let mut app =
            TrackerApp::new(&egui::Context::default(), settings, RunOptions::default()).unwrap();
        app.clear_messages();
        app
    }

    #[test]
    fn the_panels_actions_reach_what_they_name() {
        let mut app = idle_app();
        app.push_message(Message::error("first"));
        app.push_message(Message::error("second"));
        app.apply(Action::DismissMessage(0));
        let texts: Vec<_> = app
            .messages()
            .lines()
            .iter()
            .map(|l| l.message.text.clone())
            .collect();
        assert_eq!(texts, ["second"]);
        app.apply(Action::ClearMessages);
        assert!(app.messages().is_empty());

        app.apply(Action::ReplayRecording(PathBuf::from(
            "/nonexistent/take.ubkrec",
        )));
        assert_eq!(app.settings.source, SourceKind::Replay);
        assert_eq!(app.settings.replay_path, "/nonexistent/take.ubkrec");
        app.stop_now();
    }

    #[test]
    fn an_action_that_needs_a_session_does_nothing_without_one() {
        let mut app = idle_app();
        app.apply(Action::Replay(ReplayCommand::Seek(1.0)));
        app.apply(Action::CalibrateBoardSensors {
            board: 0,
            motion_secs: 1.0,
        });
        app.apply(Action::AssignSegment {
            board: 0,
            segment: Segment::Torso,
        });
        assert!(app.messages().is_empty(), "{:?}", app.messages().lines());
        assert!(app.sessions().session().is_none());
    }

    #[test]
    fn the_default_source_is_the_simulator_and_bad_choices_are_errors() {
        let mut s = Settings::default();
        assert!(matches!(
            source_config(&s),
            Ok((SourceConfig::Simulator { .. }, _))
        ));
        s.script = "no-such-script".into();
        assert!(source_config(&s).is_err());
        s.source = SourceKind::Serial;
        assert!(source_config(&s).is_err(), "no port chosen");
        s.ports.push(PortChoice {
            path: "/dev/ttyUSB0".into(),
            segment: Some(Segment::Torso),
        });
        let Ok((SourceConfig::Serial { ports, baud }, _)) = source_config(&s) else {
            panic!()
        };
        assert_eq!(
            (ports.len(), baud, ports[0].segment),
            (1, 115_200, Some(Segment::Torso))
        );
        s.source = SourceKind::Replay;
        assert!(source_config(&s).is_err(), "no file chosen");
        s.replay_path = "take.ubkrec".into();
        assert!(matches!(
            source_config(&s),
            Ok((
                SourceConfig::Replay {
                    start_paused: true,
                    ..
                },
                _
            ))
        ));
    }
}
