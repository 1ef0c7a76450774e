//! Source panel: simulator (default), serial ports, or a recording with transport controls.

use crate::app::TrackerApp;
use crate::file_dialog::DialogPurpose;
use crate::settings::{LIVE_SMOOTH_LAG_FRAMES, PortChoice, SourceKind};
use ubk_core::model::Segment;
use ubk_sim::motion::MotionScript;

pub(super) fn sources_ui(app: &mut TrackerApp, ui: &mut egui::Ui) {
    ui.horizontal(|ui| {
        let s = &mut app.settings.source;
        ui.selectable_value(s, SourceKind::Simulator, "Simulator");
        ui.selectable_value(s, SourceKind::Serial, "Serial ports");
        ui.selectable_value(s, SourceKind::Replay, "Recording");
    });
    match app.settings.source {
        SourceKind::Simulator => simulator_ui(app, ui),
        SourceKind::Serial => serial_ui(app, ui),
        SourceKind::Replay => replay_ui(app, ui),
    }
    if ui.button("Start this source").clicked() {
        app.apply_source();
    }
    let ms = ubk_host::live::smooth_lag_latency_secs(LIVE_SMOOTH_LAG_FRAMES) * 1e3;
    if ui
        .checkbox(
            &mut app.settings.live_smooth,
            format!("Smooth live joints (adds {ms:.0} ms)"),
        )
        .on_hover_text(format!(
            "A fixed-lag smoother of {LIVE_SMOOTH_LAG_FRAMES} frames over the joints: less noise, \
             {ms:.0} ms later. Off: the frames as solved."
        ))
        .changed()
    {
        app.apply_live_smooth();
    }
}

fn simulator_ui(app: &mut TrackerApp, ui: &mut egui::Ui) {
    let current = MotionScript::parse(&app.settings.script)
        .map(|s| s.name())
        .unwrap_or_default();
    egui::ComboBox::from_label("Motion script")
        .selected_text(current)
        .show_ui(ui, |ui| {
            for script in MotionScript::PAPER
                .into_iter()
                .chain([MotionScript::Random { seed: 1 }])
            {
                ui.selectable_value(&mut app.settings.script, script.name(), script.name());
            }
        });
    ui.add(egui::DragValue::new(&mut app.settings.sim_seed).prefix("seed "));
}

fn serial_ui(app: &mut TrackerApp, ui: &mut egui::Ui) {
    let found = app
        .ports_found
        .lock()
        .map(|p| p.clone())
        .unwrap_or_default();
    ui.horizontal_wrapped(|ui| {
        match &found {
            Some(list) if list.is_empty() => ui.weak("no serial ports found"),
            Some(list) => ui.label(ports_found_text(list)),
            None => ui.weak("listing ports…"),
        };
        if ui.small_button("Refresh").clicked() {
            app.refresh_ports();
        }
    });
    let mut remove = None;
    for (i, p) in app.settings.ports.iter_mut().enumerate() {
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
        app.settings.ports.remove(i);
    }
    if ui.button("Add port").clicked() {
        // The next port found that is not chosen yet, else an empty row to type into.
        let chosen: Vec<String> = app.settings.ports.iter().map(|p| p.path.clone()).collect();
        let next = found
            .iter()
            .flatten()
            .find(|n| !chosen.contains(n))
            .cloned()
            .unwrap_or_default();
        app.settings.ports.push(PortChoice {
            path: next,
            segment: None,
        });
    }
    egui::ComboBox::from_label("Baud")
        .selected_text(app.settings.baud.to_string())
        .show_ui(ui, |ui| {
            for b in [9_600, 57_600, 115_200, 230_400, 460_800, 921_600] {
                ui.selectable_value(&mut app.settings.baud, b, b.to_string());
            }
        });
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

fn replay_ui(app: &mut TrackerApp, ui: &mut egui::Ui) {
    ui.horizontal(|ui| {
        let label = ui.label("File");
        super::path_edit(ui, &mut app.settings.replay_path, super::BROWSE_WIDTH)
            .labelled_by(label.id);
        super::browse_button(app, ui, DialogPurpose::Replay, super::BROWSE);
    });
    if let Some(last) = app.last_recording.clone()
        && ui
            .button(format!("Use the last recording ({})", last.display()))
            .clicked()
    {
        app.settings.replay_path = last.display().to_string();
    }
    let Some(session) = app.sessions.session() else {
        return;
    };
    let Some(status) = session.replay() else {
        return;
    };
    let mut used = false;
    ui.horizontal(|ui| {
        if status.finished {
            if ui
                .button("Play again")
                .on_hover_text("From the start")
                .clicked()
            {
                session.seek(0.0);
                session.set_paused(false);
                used = true;
            }
        } else {
            let label = if status.paused { "Play" } else { "Pause" };
            if ui.button(label).clicked() {
                session.set_paused(!status.paused);
                used = true;
            }
        }
        if ui
            .button("Rewind")
            .on_hover_text("Back to the start")
            .clicked()
        {
            session.seek(0.0);
            used = true;
        }
    });
    let mut pos = status.position_secs;
    let seek = ui.add(
        egui::Slider::new(&mut pos, 0.0..=status.duration_secs.max(0.01))
            .suffix(" s")
            .text("position"),
    );
    if seek.changed() {
        session.seek(pos);
        used = true;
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
        session.set_speed(speed);
        app.settings.replay_speed = speed;
    }
    if status.finished {
        ui.weak("end of the recording");
    }
    if used {
        app.replay_control_used();
    }
}

/// "2 ports found: /dev/ttyUSB0, /dev/rfcomm0".
fn ports_found_text(list: &[String]) -> String {
    let noun = if list.len() == 1 { "port" } else { "ports" };
    format!("{} {noun} found: {}", list.len(), list.join(", "))
}
