//! Sensors panel: each board's segment, link figures, and "move this sensor".

use super::{Action, PanelContext};
use crate::moveid::MoveDetector;
use crate::session::{BodyFrame, LinkState};
use egui::{Color32, RichText};
use ubk_core::model::Segment;

/// The Sensors tab. It owns the running "move this sensor" identification.
#[derive(Default)]
pub struct SensorsPanel {
    move_detector: Option<MoveDetector>,
}

impl SensorsPanel {
    /// The running "move this sensor" identification, if any.
    pub fn move_detector(&self) -> Option<&MoveDetector> {
        self.move_detector.as_ref()
    }

    /// Starts "move this sensor" for `target`.
    pub fn identify_sensor(&mut self, target: Segment) {
        self.move_detector = Some(MoveDetector::new(target));
    }

    /// Stops a running identification (a new source has other boards).
    pub fn cancel_identification(&mut self) {
        self.move_detector = None;
    }

    /// Feeds a solved frame to the running identification.
    pub fn push_frame(&mut self, frame: &BodyFrame) {
        if let Some(d) = self.move_detector.as_mut() {
            d.push(frame);
        }
    }

    /// Once a board has clearly moved: ends the identification and asks to put that board
    /// on the target segment.
    pub fn take_identified(&mut self) -> Option<Action> {
        let d = self.move_detector.as_ref()?;
        let moved = d.moved_segment()?;
        let target = d.target;
        self.move_detector = None;
        Some(Action::SwapMovedBoard { moved, target })
    }

    /// Draws the boards of the running session; choosing a board's segment asks for it.
    pub fn ui(&mut self, ui: &mut egui::Ui, cx: &PanelContext<'_>) -> Vec<Action> {
        let mut actions = Vec::new();
        if !cx.running {
            ui.weak("no source running");
            return actions;
        }
        let boards = cx.boards;
        let replay = cx.replay;
        if boards.is_empty() {
            ui.weak("waiting for boards…");
        }
        // At the top: below six boards' figures it fell off the bottom of the panel.
        if replay.is_none() {
            self.move_this_sensor_ui(ui);
            ui.separator();
        }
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
                        RichText::new(b.name.clone().unwrap_or_else(|| format!("board {i}")))
                            .strong(),
                    );
                    ui.label(RichText::new(text).color(colour));
                    let mut seg = b.segment;
                    egui::ComboBox::new(("board_seg", i), "segment")
                        .selected_text(seg.map_or("unassigned".to_owned(), |s| s.name().to_owned()))
                        .show_ui(ui, |ui| {
                            for s in Segment::ALL {
                                if ui.selectable_value(&mut seg, Some(s), s.name()).clicked() {
                                    actions.push(Action::AssignSegment {
                                        board: i,
                                        segment: s,
                                    });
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
                        RichText::new("magnetic disturbance")
                            .color(Color32::from_rgb(230, 190, 80)),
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
        actions
    }

    fn move_this_sensor_ui(&mut self, ui: &mut egui::Ui) {
        if let Some(d) = &self.move_detector {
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
                self.move_detector = None;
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
                    self.identify_sensor(s);
                }
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ui::testing::{self, board};
    use egui_kittest::kittest::Queryable;
    use ubk_core::model::BodyModel;

    /// The panel over two boards; `replay` makes them a replay's (no "move this sensor").
    fn harness(
        running: bool,
        replay: Option<crate::session::ReplayStatus>,
    ) -> egui_kittest::Harness<'static, (SensorsPanel, Vec<Action>)> {
        let boards = vec![board("/dev/ttyUSB0"), board("/dev/ttyUSB1")];
        testing::harness(SensorsPanel::default(), move |ui, panel| {
            let model = BodyModel::default();
            let cx = PanelContext {
                running,
                replay,
                boards: &boards,
                ..PanelContext::idle(&model)
            };
            panel.ui(ui, &cx)
        })
    }

    #[test]
    fn choosing_a_boards_segment_asks_to_assign_it() {
        // A replay's boards: the only segment names shown are the drop-down's.
        let replay = crate::session::ReplayStatus {
            position_secs: 0.0,
            duration_secs: 10.0,
            paused: false,
            speed: 1.0,
            finished: false,
        };
        let mut h = harness(true, Some(replay));
        h.get_all_by_label("segment").nth(1).unwrap().click();
        h.run();
        h.get_by_label(Segment::Torso.name()).click();
        h.run();
        assert_eq!(
            h.state().1,
            [Action::AssignSegment {
                board: 1,
                segment: Segment::Torso
            }]
        );
    }

    #[test]
    fn move_this_sensor_starts_and_cancels_its_own_identification() {
        let mut h = harness(true, None);
        h.get_by_label(Segment::Torso.name()).click();
        h.run();
        assert_eq!(
            h.state().0.move_detector().map(|d| d.target),
            Some(Segment::Torso)
        );
        assert!(
            h.state_mut().0.take_identified().is_none(),
            "nothing moved yet"
        );
        h.get_by_label("Cancel").click();
        h.run();
        assert!(h.state().0.move_detector().is_none());
        assert!(h.state().1.is_empty(), "{:?}", h.state().1);
    }

    #[test]
    fn no_source_shows_no_boards_and_asks_nothing() {
        let mut h = harness(false, None);
        assert!(h.query_by_label("no source running").is_some());
        assert!(h.query_by_label("segment").is_none());
        h.run();
        assert!(h.state().1.is_empty());
    }
}
