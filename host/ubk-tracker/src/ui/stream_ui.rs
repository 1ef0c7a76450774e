//! The "Stream VMC" switch (in the Record tab).

use crate::stream::StreamSwitch;
use egui::{Color32, RichText};
use ubk_core::model::BodyModel;

/// The "Stream VMC" switch. It owns the stream (the app feeds it frames through
/// [`StreamPanel::switch_mut`]); nothing it does needs the app.
#[derive(Default)]
pub struct StreamPanel {
    switch: StreamSwitch,
}

impl StreamPanel {
    /// The switch and its sender.
    pub fn switch(&self) -> &StreamSwitch {
        &self.switch
    }

    /// The switch and its sender, to change (its address, the frames it sends).
    pub fn switch_mut(&mut self) -> &mut StreamSwitch {
        &mut self.switch
    }

    /// Draws the switch; ticking it starts the stream with `model`'s rest offsets at
    /// `body_height_m`.
    pub fn ui(&mut self, ui: &mut egui::Ui, model: &BodyModel, body_height_m: f64) {
        let stream = &mut self.switch;
        let mut on = stream.is_on();
        ui.horizontal(|ui| {
            let switch = ui.checkbox(&mut on, "Stream VMC to");
            if switch.changed() {
                stream.set_on(on, model, body_height_m);
            }
            // The address is fixed while streaming: untick to change it.
            ui.add_enabled(
                !stream.is_on(),
                egui::TextEdit::singleline(&mut stream.target).desired_width(150.0),
            )
            .labelled_by(switch.id);
        });
        ui.weak("VMC (OSC over UDP) for VSeeFace, Warudo, EVMC4U…; the VMC port is 39539");
        if let Some(line) = stream.status_line() {
            ui.label(line);
        }
        let error = stream
            .error
            .clone()
            .or_else(|| stream.stats().and_then(|s| s.last_error));
        if let Some(e) = error {
            ui.label(RichText::new(e).color(Color32::from_rgb(255, 110, 100)));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use egui::accesskit::Role;
    use egui_kittest::Harness;
    use egui_kittest::kittest::Queryable;

    #[test]
    fn a_bad_address_leaves_the_switch_off_and_says_why() {
        let mut panel = StreamPanel::default();
        panel.switch_mut().target = "not an address".into();
        let mut h = Harness::builder()
            .with_size(egui::vec2(500.0, 300.0))
            .build_ui_state(
                |ui, panel: &mut StreamPanel| panel.ui(ui, &BodyModel::default(), 1.75),
                panel,
            );
        h.run();
        h.get_by_role_and_label(Role::CheckBox, "Stream VMC to")
            .click();
        h.run();
        assert!(!h.state().switch().is_on());
        let why = h.state().switch().error.clone().unwrap_or_default();
        assert!(why.contains("not an address"), "{why}");
        assert!(h.query_by_label(&why).is_some(), "the reason is shown");
    }
}
