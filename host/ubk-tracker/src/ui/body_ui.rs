//! Body panel: height, editable segment lengths, save/load of the TOML body model.

use super::{Action, PanelContext};
use crate::body::BodyDims;
use crate::file_dialog::DialogPurpose;

/// The Body tab. It has no state of its own: the dimensions it edits are the settings'
/// (they persist, and the source is started from them).
#[derive(Debug, Default)]
pub struct BodyPanel;

impl BodyPanel {
    /// Draws the panel over `dims` and the model file `body_file`; a finished edit that makes
    /// a valid body asks for the source to restart with it.
    pub fn ui(
        &mut self,
        ui: &mut egui::Ui,
        dims: &mut BodyDims,
        body_file: &mut String,
        cx: &PanelContext<'_>,
    ) -> Vec<Action> {
        let mut actions = Vec::new();
        let mut changed = false;
        // A finished edit (drag released, value typed) reaches the body at once.
        let mut commit = false;
        ui.horizontal(|ui| {
            let l = ui.label("Height");
            let before = dims.height_m;
            let height = ui
                .add(
                    egui::DragValue::new(&mut dims.height_m)
                        .range(0.5..=2.8)
                        .speed(0.01)
                        .suffix(" m"),
                )
                .labelled_by(l.id);
            if height.changed() && before > 0.0 {
                // The lengths follow the height, keeping any proportions the user set.
                *dims = dims.scaled_to(dims.height_m / before);
                changed = true;
            }
            commit |= committed(&height);
            if ui.button("Lengths from height").clicked() {
                *dims = BodyDims::from_height(dims.height_m);
                changed = true;
                commit = true;
            }
        });
        egui::Grid::new("lengths").num_columns(2).show(ui, |ui| {
            for (label, v) in [
                ("Shoulder width", &mut dims.shoulder_width_m),
                ("Torso (waist to shoulders)", &mut dims.torso_len_m),
                ("Pelvis (hips to waist)", &mut dims.pelvis_len_m),
                ("Upper arm", &mut dims.upper_arm_len_m),
                ("Forearm", &mut dims.forearm_len_m),
                ("Hand", &mut dims.hand_len_m),
            ] {
                let l = ui.label(label);
                let r = ui
                    .add(
                        egui::DragValue::new(v)
                            .range(0.0..=1.5)
                            .speed(0.002)
                            .suffix(" m"),
                    )
                    .labelled_by(l.id);
                changed |= r.changed();
                commit |= committed(&r);
                ui.end_row();
            }
        });
        ui.horizontal(|ui| {
            let label = ui.label("File");
            super::path_edit(ui, body_file, 0.0).labelled_by(label.id);
        });
        ui.horizontal(|ui| {
            if ui.button("Save").clicked() {
                actions.push(Action::SaveBody);
            }
            actions.extend(super::browse_button(
                ui,
                cx.dialog_open,
                DialogPurpose::SaveBody,
                "Save as…",
            ));
            if ui.button("Load").clicked() {
                actions.push(Action::LoadBody);
            }
            actions.extend(super::browse_button(
                ui,
                cx.dialog_open,
                DialogPurpose::LoadBody,
                "Open…",
            ));
        });
        if ui.button("Apply (restarts the source)").clicked() {
            actions.push(Action::StartSource);
        }
        match dims.to_model() {
            Err(e) if changed || commit => {
                ui.colored_label(egui::Color32::LIGHT_RED, e.to_string());
            }
            Ok(_) if commit => actions.push(Action::StartSource),
            _ => {}
        }
        ui.weak("A change restarts the source with the new body (a calibration is redone).");
        actions
    }
}

/// True when an edit of `r` is finished: the drag was released, or a typed value or a
/// click changed it (not on every step of a drag, which would restart the source each time).
fn committed(r: &egui::Response) -> bool {
    r.drag_stopped() || (r.changed() && !r.dragged())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ui::testing;
    use egui_kittest::kittest::Queryable;
    use ubk_core::model::BodyModel;

    /// The panel over `dims`, its file field empty, no dialog open.
    fn harness(
        dims: BodyDims,
    ) -> egui_kittest::Harness<'static, ((BodyDims, String), Vec<Action>)> {
        testing::harness((dims, String::new()), |ui, (dims, file)| {
            let model = BodyModel::default();
            BodyPanel.ui(ui, dims, file, &PanelContext::idle(&model))
        })
    }

    #[test]
    fn lengths_from_height_restarts_the_source_with_the_new_body_and_save_and_load_ask() {
        let mut odd = BodyDims::from_height(1.80);
        odd.forearm_len_m = 0.40;
        let mut h = harness(odd);
        h.get_by_label("Lengths from height").click();
        h.run();
        assert_eq!(h.state().0.0, BodyDims::from_height(1.80));
        assert_eq!(h.state().1, [Action::StartSource]);
        h.get_by_label("Save").click();
        h.run();
        h.get_by_label("Load").click();
        h.run();
        assert_eq!(h.state().1[1..], [Action::SaveBody, Action::LoadBody]);
    }

    #[test]
    fn drawing_without_an_edit_asks_nothing_and_apply_asks_for_a_restart() {
        let mut h = harness(BodyDims::from_height(1.80));
        h.run();
        assert!(h.state().1.is_empty(), "{:?}", h.state().1);
        h.get_by_label("Apply (restarts the source)").click();
        h.run();
        assert_eq!(h.state().1, [Action::StartSource]);
        assert_eq!(
            h.state().0.0,
            BodyDims::from_height(1.80),
            "the body is unchanged"
        );
    }
}
