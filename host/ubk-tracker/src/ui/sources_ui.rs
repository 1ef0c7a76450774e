//! Source panel: simulator (default), serial ports, or a recording with transport controls.

use super::{Action, PanelContext, ReplayCommand};
use crate::file_dialog::DialogPurpose;
use crate::session::UiWaker;
use crate::settings::{LIVE_SMOOTH_LAG_FRAMES, PortChoice, Settings, SourceKind};
use std::sync::{Arc, Mutex};
use ubk_core::model::Segment;
use ubk_sim::motion::MotionScript;

/// The Source tab. It owns the serial-port listing (made off the UI thread).
pub struct SourcesPanel {
    /// Serial ports found by the last listing; `None` while listing.
    ports_found: Arc<Mutex<Option<Vec<String>>>>,
    /// Wakes the UI when a listing is done.
    waker: UiWaker,
}

impl SourcesPanel {
    /// The panel, listing the serial ports at once; `waker` is called when the list is in.
    pub fn new(waker: UiWaker) -> Self {
        let panel = Self {
            ports_found: Arc::new(Mutex::new(None)),
            waker,
        };
        panel.refresh_ports();
        panel
    }

    /// Lists serial ports on a background thread.
    pub fn refresh_ports(&self) {
        let slot = Arc::clone(&self.ports_found);
        let waker = Arc::clone(&self.waker);
        std::thread::spawn(move || {
            let ports = ubk_host::serial::available_ports();
            *slot.lock().unwrap_or_else(|p| p.into_inner()) = Some(ports);
            waker();
        });
    }

    /// The serial ports the last listing found (`None` while listing).
    pub fn ports_found(&self) -> Option<Vec<String>> {
        self.ports_found
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }

    /// Draws the panel over the source settings.
    pub fn ui(
        &mut self,
        ui: &mut egui::Ui,
        settings: &mut Settings,
        cx: &PanelContext<'_>,
    ) -> Vec<Action> {
        let mut actions = Vec::new();
        ui.horizontal(|ui| {
            let s = &mut settings.source;
            ui.selectable_value(s, SourceKind::Simulator, "Simulator");
            ui.selectable_value(s, SourceKind::Serial, "Serial ports");
            ui.selectable_value(s, SourceKind::Replay, "Recording");
        });
        match settings.source {
            SourceKind::Simulator => simulator_ui(ui, settings),
            SourceKind::Serial => self.serial_ui(ui, settings),
            SourceKind::Replay => actions.extend(replay_ui(ui, settings, cx)),
        }
        if ui.button("Start this source").clicked() {
            actions.push(Action::StartSource);
        }
        let ms = ubk_host::live::smooth_lag_latency_secs(LIVE_SMOOTH_LAG_FRAMES) * 1e3;
        if ui
            .checkbox(
                &mut settings.live_smooth,
                format!("Smooth live joints (adds {ms:.0} ms)"),
            )
            .on_hover_text(format!(
                "A fixed-lag smoother of {LIVE_SMOOTH_LAG_FRAMES} frames over the joints: less \
                 noise, {ms:.0} ms later. Off: the frames as solved."
            ))
            .changed()
        {
            actions.push(Action::ApplyLiveSmooth);
        }
        actions
    }

    fn serial_ui(&mut self, ui: &mut egui::Ui, settings: &mut Settings) {
        let found = self.ports_found();
        ui.horizontal_wrapped(|ui| {
            match &found {
                Some(list) if list.is_empty() => ui.weak("no serial ports found"),
                Some(list) => ui.label(ports_found_text(list)),
                None => ui.weak("listing ports…"),
            };
            if ui.small_button("Refresh").clicked() {
                self.refresh_ports();
            }
        });
        let mut remove = None;
        for (i, p) in settings.ports.iter_mut().enumerate() {
            ui.horizontal(|ui| {
                let label = ui.label("Port");
                ui.add(
                    egui::TextEdit::singleline(&mut p.path)
                        .desired_width(100.0)
                        .hint_text("/dev/rfcomm0"),
                )
                .labelled_by(label.id);
                // An empty selection: the combo box draws its own arrow (the font has no "▼").
                egui::ComboBox::new(("port_list", i), "")
                    .selected_text("")
                    .width(16.0)
                    .show_ui(ui, |ui| {
                        for name in found.iter().flatten() {
                            ui.selectable_value(&mut p.path, name.clone(), name);
                        }
                    });
                segment_combo(ui, ("port_seg", i), &mut p.segment);
                if ui.small_button("Remove").clicked() {
                    remove = Some(i);
                }
            });
        }
        if let Some(i) = remove {
            settings.ports.remove(i);
        }
        if ui.button("Add port").clicked() {
            // The next port found that is not chosen yet, else an empty row to type into.
            let chosen: Vec<String> = settings.ports.iter().map(|p| p.path.clone()).collect();
            let next = found
                .iter()
                .flatten()
                .find(|n| !chosen.contains(n))
                .cloned()
                .unwrap_or_default();
            settings.ports.push(PortChoice {
                path: next,
                segment: None,
            });
        }
        egui::ComboBox::from_label("Baud")
            .selected_text(settings.baud.to_string())
            .show_ui(ui, |ui| {
                for b in [9_600, 57_600, 115_200, 230_400, 460_800, 921_600] {
                    ui.selectable_value(&mut settings.baud, b, b.to_string());
                }
            });
    }
}

fn simulator_ui(ui: &mut egui::Ui, settings: &mut Settings) {
    let current = MotionScript::parse(&settings.script)
        .map(|s| s.name())
        .unwrap_or_default();
    egui::ComboBox::from_label("Motion script")
        .selected_text(current)
        .show_ui(ui, |ui| {
            for script in MotionScript::PAPER
                .into_iter()
                .chain([MotionScript::Random { seed: 1 }])
            {
                ui.selectable_value(&mut settings.script, script.name(), script.name());
            }
        });
    ui.add(egui::DragValue::new(&mut settings.sim_seed).prefix("seed "));
}

/// A drop-down choosing a segment, or "auto".
pub(super) fn segment_combo(
    ui: &mut egui::Ui,
    id: impl std::hash::Hash + std::fmt::Debug,
    segment: &mut Option<Segment>,
) {
    egui::ComboBox::new(id, "segment")
        .selected_text(segment.map_or("auto".to_owned(), |s| s.name().to_owned()))
        .show_ui(ui, |ui| {
            ui.selectable_value(segment, None, "auto");
            for s in Segment::ALL {
                ui.selectable_value(segment, Some(s), s.name());
            }
        });
}

/// The recording to replay and, while one plays, its transport controls.
fn replay_ui(ui: &mut egui::Ui, settings: &mut Settings, cx: &PanelContext<'_>) -> Vec<Action> {
    let mut actions: Vec<Action> = super::path_row(
        ui,
        "File",
        &mut settings.replay_path,
        cx.dialog_open,
        DialogPurpose::Replay,
    )
    .into_iter()
    .collect();
    if let Some(last) = cx.last_recording
        && ui
            .button(format!("Use the last recording ({})", last.display()))
            .clicked()
    {
        settings.replay_path = last.display().to_string();
    }
    let Some(status) = cx.replay.filter(|_| cx.running) else {
        return actions;
    };
    let mut control = |c| actions.push(Action::Replay(c));
    ui.horizontal(|ui| {
        if status.finished {
            if ui
                .button("Play again")
                .on_hover_text("From the start")
                .clicked()
            {
                control(ReplayCommand::Seek(0.0));
                control(ReplayCommand::SetPaused(false));
            }
        } else {
            let label = if status.paused { "Play" } else { "Pause" };
            if ui.button(label).clicked() {
                control(ReplayCommand::SetPaused(!status.paused));
            }
        }
        if ui
            .button("Rewind")
            .on_hover_text("Back to the start")
            .clicked()
        {
            control(ReplayCommand::Seek(0.0));
        }
    });
    let mut pos = status.position_secs;
    let seek = ui.add(
        egui::Slider::new(&mut pos, 0.0..=status.duration_secs.max(0.01))
            .suffix(" s")
            .text("position"),
    );
    if seek.changed() {
        control(ReplayCommand::Seek(pos));
    }
    let mut speed = status.speed;
    if ui
        .add(
            egui::Slider::new(&mut speed, 0.1..=8.0)
                .logarithmic(true)
                .suffix("×")
                .text("speed"),
        )
        .changed()
    {
        control(ReplayCommand::SetSpeed(speed));
        settings.replay_speed = speed;
    }
    if status.finished {
        ui.weak("end of the recording");
    }
    actions
}

/// "2 ports found: /dev/ttyUSB0, /dev/rfcomm0".
fn ports_found_text(list: &[String]) -> String {
    let noun = if list.len() == 1 { "port" } else { "ports" };
    format!("{} {noun} found: {}", list.len(), list.join(", "))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::ReplayStatus;
    use crate::ui::testing;
    use egui_kittest::kittest::Queryable;
    use ubk_core::model::BodyModel;

    /// The panel over `settings`, a replay at `replay` running.
    fn harness(
        settings: Settings,
        replay: Option<ReplayStatus>,
    ) -> egui_kittest::Harness<'static, ((SourcesPanel, Settings), Vec<Action>)> {
        let panel = SourcesPanel::new(Arc::new(|| {}));
        testing::harness((panel, settings), move |ui, (panel, settings)| {
            let model = BodyModel::default();
            let cx = PanelContext {
                running: true,
                replay,
                ..PanelContext::idle(&model)
            };
            panel.ui(ui, settings, &cx)
        })
    }

    fn replaying() -> Settings {
        Settings {
            source: SourceKind::Replay,
            replay_path: "take.ubkrec".into(),
            ..Settings::default()
        }
    }

    #[test]
    fn start_this_source_asks_to_start_it() {
        let mut h = harness(Settings::default(), None);
        assert!(h.state().1.is_empty());
        h.get_by_label("Start this source").click();
        h.run();
        assert_eq!(h.state().1, [Action::StartSource]);
    }

    #[test]
    fn an_ended_replay_plays_again_from_the_start_and_no_replay_has_no_controls() {
        let ended = ReplayStatus {
            position_secs: 10.0,
            duration_secs: 10.0,
            paused: false,
            speed: 1.0,
            finished: true,
        };
        let mut h = harness(replaying(), Some(ended));
        assert!(
            h.query_by_label("Pause").is_none(),
            "an ended replay offers Play again"
        );
        h.get_by_label("Play again").click();
        h.run();
        assert_eq!(
            h.state().1,
            [
                Action::Replay(ReplayCommand::Seek(0.0)),
                Action::Replay(ReplayCommand::SetPaused(false)),
            ]
        );

        let mut h = harness(replaying(), None);
        assert!(h.query_by_label("Play again").is_none());
        assert!(h.query_by_label("Rewind").is_none());
        h.run();
        assert!(h.state().1.is_empty());
    }

    #[test]
    fn pause_pauses_a_playing_replay() {
        let playing = ReplayStatus {
            position_secs: 2.0,
            duration_secs: 10.0,
            paused: false,
            speed: 1.0,
            finished: false,
        };
        let mut h = harness(replaying(), Some(playing));
        h.get_by_label("Pause").click();
        h.run();
        assert_eq!(
            h.state().1,
            [Action::Replay(ReplayCommand::SetPaused(true))]
        );
    }
}
