//! The 3D view: orbit (drag), pan (right/middle drag or shift-drag), zoom (scroll), presets.

use crate::app::TrackerApp;
use crate::camera::ViewPreset;
use crate::render3d::ViewFrame;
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
    if !(app.gl_view.is_ready() && app.latest.is_some()) {
        // Otherwise the GL drawing clears to this colour: filling it here too would shade
        // every pixel of the view once more, each frame, on a software rasteriser.
        painter.rect_filled(rect, 0.0, VIEW_BACKGROUND);
    }
    app.view_rect = Some(rect);
    if let Some(e) = app.gl_view.error() {
        painter.text(
            rect.center(),
            egui::Align2::CENTER_CENTER,
            format!("{e}\nThe 3D view needs OpenGL 3 (or OpenGL ES 3)."),
            egui::FontId::proportional(14.0),
            Color32::LIGHT_RED,
        );
        return;
    }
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
        floor_z_m: -(ratios::HIP_HEIGHT * app.settings.body.height_m) as f32,
    };
    let (geometry, generation) = app.scene_cache.get(&inputs);
    let cam = app.settings.camera.sanitized();
    let view = ViewFrame {
        geometry,
        generation,
        clip_from_world: cam.clip_from_world(rect.width() / rect.height().max(1.0)),
        eye_in_world: cam.eye_in_world(),
        target_distance_m: cam.distance_m,
        background: VIEW_BACKGROUND,
    };
    painter.add(app.gl_view.callback(rect, view));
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
