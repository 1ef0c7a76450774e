//! The 3D view: orbit (drag), pan (right/middle drag or shift-drag), zoom (scroll), presets.

use super::PanelContext;
use crate::app::RunOptions;
use crate::camera::{OrbitCamera, ViewPreset};
use crate::render3d::ViewFrame;
use crate::scene::{SceneGeometry, SceneInputs};
use crate::view_check;
use crate::zoom::bounding_sphere;
use egui::{Color32, Sense};
use std::sync::Arc;
use ubk_core::model::ratios;

/// The view's background colour (the screenshot check looks for anything else).
pub const VIEW_BACKGROUND: Color32 = Color32::from_rgb(24, 26, 32);

/// The 3D view. It owns its renderer, its scene cache, its zoom animation and the
/// screenshot check's bookkeeping; it edits only the camera it is given.
#[derive(Default)]
pub struct ViewPanel {
    /// The last scene, reused while nothing moved.
    scene_cache: crate::scene::SceneCache,
    /// The OpenGL renderer (made on the first paint).
    gl_view: crate::render3d::GlView,
    /// The zoom animation.
    zoom: crate::zoom::SmoothZoom,
    /// The view's rectangle in the last frame, points.
    view_rect: Option<egui::Rect>,
    /// Print the view's rectangle (physical pixels) once (`--print-view-rect`).
    print_view_rect: bool,
    /// The view rectangle has been printed.
    view_rect_printed: bool,
    /// Where to write what the view should show (`--view-reference`).
    view_reference: Option<std::path::PathBuf>,
    /// The view rectangle (pixels: x, y, width, height) whose expected pixels were last
    /// written.
    view_reference_rect: Option<[i64; 4]>,
}

impl ViewPanel {
    /// The view with this run's screenshot-check options.
    pub fn new(options: &RunOptions) -> Self {
        Self {
            print_view_rect: options.print_view_rect,
            view_reference: options.view_reference.clone(),
            ..Self::default()
        }
    }

    /// The view's rectangle in the last frame, points.
    pub fn view_rect(&self) -> Option<egui::Rect> {
        self.view_rect
    }

    /// Frees the renderer's GL objects (at exit).
    pub fn destroy(&mut self, gl: &eframe::glow::Context) {
        self.gl_view.destroy(gl);
    }

    /// Draws the presets and the view of `cx`'s latest frame, moving `cam` with the pointer;
    /// the floor is under a body `body_height_m` tall.
    pub fn ui(
        &mut self,
        ui: &mut egui::Ui,
        cam: &mut OrbitCamera,
        body_height_m: f64,
        cx: &PanelContext<'_>,
    ) {
        ui.horizontal(|ui| {
            for (label, preset) in [
                ("Front", ViewPreset::Front),
                ("Side", ViewPreset::Side),
                ("Top", ViewPreset::Top),
            ] {
                if ui.small_button(label).clicked() {
                    cam.apply_preset(preset);
                }
            }
            if ui.small_button("Reset").clicked() {
                *cam = Default::default();
            }
            ui.weak("drag: orbit · right-drag: pan · scroll: zoom");
        });
        let (rect, response) = ui.allocate_exact_size(ui.available_size(), Sense::click_and_drag());
        let pan = response.dragged_by(egui::PointerButton::Secondary)
            || response.dragged_by(egui::PointerButton::Middle)
            || (response.dragged_by(egui::PointerButton::Primary)
                && ui.input(|i| i.modifiers.shift));
        let d = response.drag_delta();
        if pan {
            cam.pan(d.x, d.y, rect.height());
        } else if response.dragged_by(egui::PointerButton::Primary) {
            cam.orbit(d.x, d.y);
        }
        let scene = cx.latest.map(|frame| {
            self.scene_cache.get(&SceneInputs {
                frame: *frame,
                model: *cx.model,
                floor_z_m: -(ratios::HIP_HEIGHT * body_height_m) as f32,
            })
        });
        self.zoom_ui(ui, cam, &response, scene.as_ref().map(|(g, _)| &**g));
        let painter = ui.painter_at(rect);
        if !(self.gl_view.is_ready() && cx.latest.is_some()) {
            // Otherwise the GL drawing clears to this colour: filling it here too would shade
            // every pixel of the view once more, each frame, on a software rasteriser.
            painter.rect_filled(rect, 0.0, VIEW_BACKGROUND);
        }
        self.view_rect = Some(rect);
        if let Some(e) = self.gl_view.error() {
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
        let cam = cam.sanitized();
        let clip_from_world = cam.clip_from_world(rect.width() / rect.height().max(1.0));
        let view = ViewFrame {
            geometry: Arc::clone(&geometry),
            generation,
            clip_from_world,
            eye_in_world: cam.eye_in_world(),
            target_distance_m: cam.distance_m,
            background: VIEW_BACKGROUND,
        };
        painter.add(self.gl_view.callback(rect, view));
        // The view's pixels as egui's paint callback gets them (`ViewportInPixels`).
        let ppp = ui.ctx().pixels_per_point();
        let px = |x: f32| (x * ppp).round() as i64;
        let (x, y) = (px(rect.min.x), px(rect.min.y));
        let (w, h) = (px(rect.max.x) - x, px(rect.max.y) - y);
        if self.print_view_rect && !self.view_rect_printed {
            println!("UBK_VIEW3D_RECT {x} {y} {w} {h}");
            self.view_rect_printed = true;
        }
        // Written again if the layout moves the view (the check crops to the last rectangle).
        if let Some(path) = self.view_reference.clone()
            && self.view_reference_rect != Some([x, y, w, h])
        {
            if self.view_reference_rect.is_some() {
                println!("UBK_VIEW3D_RECT {x} {y} {w} {h}");
            }
            self.view_reference_rect = Some([x, y, w, h]);
            write_view_reference(geometry, clip_from_world, w, h, path);
        }
    }

    /// Wheel and pinch zoom, smoothed ([`crate::zoom`]): asks for frames only while the
    /// camera still moves.
    fn zoom_ui(
        &mut self,
        ui: &egui::Ui,
        cam: &mut OrbitCamera,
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
        let body =
            geometry.and_then(|g| bounding_sphere(g.vertices.iter().map(|v| v.pos_in_world_m)));
        self.zoom.input(cam, scroll_pts, pinch);
        if self.zoom.advance(cam, dt_secs, body.as_ref()) {
            ui.ctx().request_repaint();
        }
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
