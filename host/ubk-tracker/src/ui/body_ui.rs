//! Body panel: height, editable segment lengths, save/load of the TOML body model.

use crate::app::TrackerApp;
use crate::body::BodyDims;
use crate::file_dialog::DialogPurpose;

pub(super) fn body_ui(app: &mut TrackerApp, ui: &mut egui::Ui) {
    let dims = &mut app.settings.body;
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
        super::path_edit(ui, &mut app.settings.body_file, 0.0).labelled_by(label.id);
    });
    ui.horizontal(|ui| {
        if ui.button("Save").clicked() {
            app.save_body();
        }
        super::browse_button(app, ui, DialogPurpose::SaveBody, "Save as…");
        if ui.button("Load").clicked() {
            app.load_body();
        }
        super::browse_button(app, ui, DialogPurpose::LoadBody, "Open…");
    });
    if ui.button("Apply (restarts the source)").clicked() {
        app.apply_source();
    }
    match app.settings.body.to_model() {
        Err(e) if changed || commit => {
            ui.colored_label(egui::Color32::LIGHT_RED, e.to_string());
        }
        Ok(_) if commit => app.apply_source(),
        _ => {}
    }
    ui.weak("A change restarts the source with the new body (a calibration is redone).");
}

/// True when an edit of `r` is finished: the drag was released, or a typed value or a
/// click changed it (not on every step of a drag, which would restart the source each time).
fn committed(r: &egui::Response) -> bool {
    r.drag_stopped() || (r.changed() && !r.dragged())
}
