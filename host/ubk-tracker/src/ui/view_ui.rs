//! The 3D view: orbit (drag), pan (right/middle drag or shift-drag), zoom (scroll), presets.

use crate::app::TrackerApp;
use crate::camera::ViewPreset;
use crate::scene::SceneInputs;
use egui::{Color32, Sense};
use ubk_core::model::ratios;

/// The view's background colour (the screenshot check looks for anything else).
pub const VIEW_BACKGROUND: Color32 = Color32::from_rgb(24, 26, 32);

pub(super) fn view_ui(app: &mut TrackerApp, ui: &mut egui::Ui) {
    ui.horizontal(|ui| {
        for (label, preset) in [
            ("Front", ViewPreset::Front),
            ("Side", ViewPreset::Side),
            ("Top", ViewPreset::Top),
        ] {
            if ui.small_button(label).clicked() {
                app.settings.camera.apply_preset(preset);
            }
        }
        if ui.small_button("Reset").clicked() {
            app.settings.camera = Default::default();
        }
        ui.weak("drag: orbit · right-drag: pan · scroll: zoom");
    });
    let (rect, response) = ui.allocate_exact_size(ui.available_size(), Sense::click_and_drag());
    let cam = &mut app.settings.camera;
    let pan = response.dragged_by(egui::PointerButton::Secondary)
        || response.dragged_by(egui::PointerButton::Middle)
        || (response.dragged_by(egui::PointerButton::Primary) && ui.input(|i| i.modifiers.shift));
    let d = response.drag_delta();
    if pan {
        cam.pan(d.x, d.y, rect.height());
    } else if response.dragged_by(egui::PointerButton::Primary) {
        cam.orbit(d.x, d.y);
    }
    if response.hovered() {
        let scroll = ui.input(|i| i.smooth_scroll_delta.y + (i.zoom_delta() - 1.0) * 200.0);
        if scroll != 0.0 {
            cam.zoom((scroll * 0.003).exp());
        }
    }
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 0.0, VIEW_BACKGROUND);
    app.view_rect = Some(rect);
    let Some(frame) = &app.latest else {
        painter.text(
            rect.center(),
            egui::Align2::CENTER_CENTER,
            "waiting for data…",
            egui::FontId::proportional(18.0),
            Color32::GRAY,
        );
        return;
    };
    let inputs = SceneInputs {
        frame: *frame,
        model: app.model,
        camera: *cam,
        rect,
        floor_z_m: -(ratios::HIP_HEIGHT * app.settings.body.height_m) as f32,
    };
    let (mesh, grid, axes) = app.scene_cache.get(&inputs);
    painter.extend(grid.iter().cloned());
    painter.add(egui::Shape::Mesh(mesh));
    painter.extend(axes.iter().cloned());
    if app.options.print_view_rect && !app.view_rect_printed {
        let ppp = ui.ctx().pixels_per_point();
        println!(
            "UBK_VIEW3D_RECT {} {} {} {}",
            (rect.min.x * ppp).round(),
            (rect.min.y * ppp).round(),
            (rect.width() * ppp).round(),
            (rect.height() * ppp).round()
        );
        app.view_rect_printed = true;
    }
}
