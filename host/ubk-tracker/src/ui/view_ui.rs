//! The 3D view: orbit (drag), pan (right/middle drag or shift-drag), zoom (scroll), presets.

use crate::app::TrackerApp;
use crate::camera::ViewPreset;
use crate::render3d::ViewFrame;
use crate::scene::{SceneGeometry, SceneInputs};
use crate::view_check;
use crate::zoom::bounding_sphere;
use egui::{Color32, Sense};
use std::sync::Arc;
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
    let scene = app.latest.map(|frame| {
        app.scene_cache.get(&SceneInputs {
            frame,
            model: app.model,
            floor_z_m: -(ratios::HIP_HEIGHT * app.settings.body.height_m) as f32,
        })
    });
    zoom(app, ui, &response, scene.as_ref().map(|(g, _)| &**g));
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
    let Some((geometry, generation)) = scene else {
        painter.text(
            rect.center(),
            egui::Align2::CENTER_CENTER,
            "waiting for data…",
            egui::FontId::proportional(18.0),
            Color32::GRAY,
        );
        return;
    };
    let cam = app.settings.camera.sanitized();
    let clip_from_world = cam.clip_from_world(rect.width() / rect.height().max(1.0));
    let view = ViewFrame {
        geometry: Arc::clone(&geometry),
        generation,
        clip_from_world,
        eye_in_world: cam.eye_in_world(),
        target_distance_m: cam.distance_m,
        background: VIEW_BACKGROUND,
    };
    painter.add(app.gl_view.callback(rect, view));
    // The view's pixels as egui's paint callback gets them (`ViewportInPixels`).
    let ppp = ui.ctx().pixels_per_point();
    let px = |x: f32| (x * ppp).round() as i64;
    let (x, y) = (px(rect.min.x), px(rect.min.y));
    let (w, h) = (px(rect.max.x) - x, px(rect.max.y) - y);
    if app.options.print_view_rect && !app.view_rect_printed {
        println!("UBK_VIEW3D_RECT {x} {y} {w} {h}");
        app.view_rect_printed = true;
    }
    // Written again if the layout moves the view (the check crops to the last rectangle).
    if let Some(path) = app.options.view_reference.clone()
        && app.view_reference_rect != Some([x, y, w, h])
    {
        if app.view_reference_rect.is_some() {
            println!("UBK_VIEW3D_RECT {x} {y} {w} {h}");
        }
        app.view_reference_rect = Some([x, y, w, h]);
        write_view_reference(geometry, clip_from_world, w, h, path);
    }
}

/// Wheel and pinch zoom, smoothed ([`crate::zoom`]): asks for frames only while the camera
/// still moves.
fn zoom(
    app: &mut TrackerApp,
    ui: &egui::Ui,
    response: &egui::Response,
    geometry: Option<&crate::scene::SceneGeometry>,
) {
    let (scroll_pts, pinch, dt_secs) = ui.input(|i| {
        if response.hovered() {
            (i.smooth_scroll_delta.y, i.zoom_delta(), i.stable_dt)
        } else {
            (0.0, 1.0, i.stable_dt)
        }
    });
    let body = geometry.and_then(|g| bounding_sphere(g.vertices.iter().map(|v| v.pos_in_world_m)));
    let cam = &mut app.settings.camera;
    app.zoom.input(cam, scroll_pts, pinch);
    if app.zoom.advance(cam, dt_secs, body.as_ref()) {
        ui.ctx().request_repaint();
    }
}

/// Renders what the view should show on the CPU and writes it to `path`, off the UI
/// thread; prints `UBK_VIEW3D_REFERENCE path` when written (the screenshot check waits for
/// it), or why not to stderr.
fn write_view_reference(
    geometry: Arc<SceneGeometry>,
    clip_from_world: glam::Mat4,
    w: i64,
    h: i64,
    path: std::path::PathBuf,
) {
    let (Ok(w), Ok(h)) = (usize::try_from(w), usize::try_from(h)) else {
        eprintln!("UBK_VIEW3D_REFERENCE_FAILED the 3D view has no size ({w}×{h})");
        return;
    };
    std::thread::spawn(move || {
        let reference = view_check::reference(&geometry, clip_from_world, w, h);
        match view_check::write_reference(&reference, &path) {
            Ok(()) => println!("UBK_VIEW3D_REFERENCE {}", path.display()),
            Err(e) => eprintln!("UBK_VIEW3D_REFERENCE_FAILED {e}"),
        }
    });
}
