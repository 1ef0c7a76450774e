//! Sensors panel: each board's segment, link figures, and "move this sensor".

use crate::app::TrackerApp;
use crate::session::LinkState;
use egui::{Color32, RichText};
use ubk_core::model::Segment;

pub(super) fn sensors_ui(app: &mut TrackerApp, ui: &mut egui::Ui) {
    let Some(session) = app.sessions.session() else {
        ui.weak("no source running");
        return;
    };
    let boards = session.boards();
    let replay = session.replay();
    if boards.is_empty() {
        ui.weak("waiting for boards…");
    }
    // At the top: below six boards' figures it fell off the bottom of the panel.
    if replay.is_none() {
        move_this_sensor_ui(app, ui);
        ui.separator();
    }
    let mut assign = None;
    for (i, b) in boards.iter().enumerate() {
        // A replay's boards are the recording's: their ports (often a simulator's temporary
        // ones) are gone, and "silent" after the end means only that the file is over.
        let (text, colour) = match (b.link, replay) {
            (_, Some(r)) if r.finished => ("replay ended", Color32::GRAY),
            (_, Some(_)) => ("replayed", Color32::from_rgb(110, 210, 110)),
            (LinkState::Ok, None) => ("ok", Color32::from_rgb(110, 210, 110)),
            (LinkState::Silent, None) => ("silent", Color32::from_rgb(230, 190, 80)),
            (LinkState::Lost, None) => ("LOST", Color32::from_rgb(255, 90, 80)),
            (LinkState::Connecting, None) => ("connecting", Color32::GRAY),
        };
        ui.group(|ui| {
            ui.horizontal(|ui| {
                ui.label(
                    RichText::new(b.name.clone().unwrap_or_else(|| format!("board {i}"))).strong(),
                );
                ui.label(RichText::new(text).color(colour));
                let mut seg = b.segment;
                egui::ComboBox::new(("board_seg", i), "segment")
                    .selected_text(seg.map_or("unassigned".to_owned(), |s| s.name().to_owned()))
                    .show_ui(ui, |ui| {
                        for s in Segment::ALL {
                            if ui.selectable_value(&mut seg, Some(s), s.name()).clicked() {
                                assign = Some((i, s));
                            }
                        }
                    });
            });
            ui.label(format!(
                "{:.0} Hz · lost {} samples ({:.1}%) · reconnects {}",
                b.rate_hz,
                b.lost_samples,
                b.packet_loss * 100.0,
                b.reconnects,
            ));
            ui.label(format!(
                "CRC errors {} · framing errors {} · bad messages {} · reboots {}",
                b.crc_errors, b.framing_errors, b.bad_messages, b.clock_restarts
            ));
            if let Some(e) = &b.error {
                ui.label(RichText::new(e).color(Color32::from_rgb(255, 110, 100)));
            }
            let seen = b
                .last_seen_secs_ago
                .map_or("never".into(), |s| format!("{s:.1} s ago"));
            let battery = b.battery_mv.map_or("—".into(), |mv| {
                format!("{:.2} V", f64::from(mv) / 1000.0)
            });
            let offset = b
                .clock_offset_secs
                .map_or("—".into(), |o| format!("{:+.1} ms", o * 1000.0));
            ui.label(format!("last seen {seen} · battery {battery}"));
            ui.label(format!(
                "clock offset {offset} ({:+.0} ppm)",
                b.clock_drift_ppm
            ));
            if b.mag_disturbed {
                ui.label(
                    RichText::new("magnetic disturbance").color(Color32::from_rgb(230, 190, 80)),
                );
            }
            if replay.is_some() {
                let name = std::path::Path::new(&b.port)
                    .file_name()
                    .map_or_else(|| b.port.clone(), |n| n.to_string_lossy().into_owned());
                ui.weak(format!("recorded from {name}"))
                    .on_hover_text(b.port.clone());
            } else {
                ui.weak(&b.port);
            }
        });
    }
    if let Some((board, segment)) = assign {
        app.assign(board, segment);
    }
}

fn move_this_sensor_ui(app: &mut TrackerApp, ui: &mut egui::Ui) {
    if let Some(d) = &app.move_detector {
        ui.label(format!("Wave the sensor that belongs on {} …", d.target));
        let best = Segment::ALL
            .iter()
            .max_by(|a, b| d.motion_deg[**a].total_cmp(&d.motion_deg[**b]))
            .copied();
        if let Some(b) = best {
            ui.weak(format!(
                "most motion so far: board on {b} ({:.0}°)",
                d.motion_deg[b]
            ));
        }
        if ui.button("Cancel").clicked() {
            app.move_detector = None;
        }
        return;
    }
    ui.horizontal_wrapped(|ui| {
        ui.label("Move this sensor:");
        for s in Segment::ALL {
            if ui
                .small_button(s.name())
                .on_hover_text(format!("Find the board to use for {s}"))
                .clicked()
            {
                app.identify_sensor(s);
            }
        }
    });
}
