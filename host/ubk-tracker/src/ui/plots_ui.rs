//! Plots: clinical joint angles, and the wrist positions x, y, z over time (the paper's
//! Fig. 4 and 5). A rolling window, pause, and hover values (egui_plot's own).

use crate::app::TrackerApp;
use crate::history::CLINICAL_LABELS;
use egui::Color32;
use egui_plot::{Legend, Line, LineStyle, Plot};

/// Points drawn per line per physical pixel of plot width: the history is decimated to
/// this, so a line costs the same to tessellate and paint whatever the window length (motion
/// data sampled at 200 Hz has no detail finer than a couple of pixels at plot scale).
const POINTS_PER_PIXEL: f32 = 0.5;

const AXIS_COLOURS: [Color32; 3] = [
    Color32::from_rgb(230, 80, 80),
    Color32::from_rgb(80, 200, 90),
    Color32::from_rgb(90, 140, 240),
];

pub(super) fn plots_ui(app: &mut TrackerApp, ui: &mut egui::Ui) {
    app.settings
        .plotted_angles
        .resize(CLINICAL_LABELS.len(), true);
    ui.horizontal(|ui| {
        let label = if app.history.paused {
            "Resume plots"
        } else {
            "Pause plots"
        };
        if ui.button(label).clicked() {
            app.history.paused = !app.history.paused;
        }
        ui.add(
            egui::Slider::new(&mut app.settings.plot_window_secs, 2.0..=60.0)
                .suffix(" s")
                .text("window"),
        );
        ui.menu_button("Angles…", |ui| {
            for (i, name) in CLINICAL_LABELS.iter().enumerate() {
                ui.checkbox(&mut app.settings.plotted_angles[i], *name);
            }
        });
        if let Some(s) = app.history.latest() {
            let [x, y, z] = s.wrist_cm[0];
            ui.weak(format!("wrist R {x:.1} {y:.1} {z:.1} cm"));
        }
    });
    let window = app.settings.plot_window_secs;
    let h = ui.available_height();
    let w = ui.available_width();
    let plot_w = w * 0.5 - 6.0;
    let max_points =
        (plot_w * ui.ctx().pixels_per_point() * POINTS_PER_PIXEL).clamp(50.0, 2000.0) as usize;
    ui.horizontal(|ui| {
        Plot::new("angles")
            .height(h)
            .width(plot_w)
            .legend(Legend::default())
            .y_axis_label("deg")
            .x_axis_label("s")
            .allow_scroll(false)
            .show(ui, |plot| {
                for (i, name) in CLINICAL_LABELS.iter().enumerate() {
                    if app.settings.plotted_angles[i] {
                        let pts = app.history.series(window, max_points, |s| s.angles_deg[i]);
                        plot.line(Line::new(*name, pts));
                    }
                }
            });
        Plot::new("wrists")
            .height(h)
            .width(plot_w)
            .legend(Legend::default())
            .y_axis_label("cm")
            .x_axis_label("s")
            .allow_scroll(false)
            .show(ui, |plot| {
                for (side, name, style) in [
                    (0, "R", LineStyle::Solid),
                    (1, "L", LineStyle::dashed_loose()),
                ] {
                    for (axis, (label, colour)) in
                        ["x", "y", "z"].iter().zip(AXIS_COLOURS).enumerate()
                    {
                        let pts = app
                            .history
                            .series(window, max_points, |s| s.wrist_cm[side][axis]);
                        plot.line(
                            Line::new(format!("wrist {name} {label}"), pts)
                                .color(colour)
                                .style(style),
                        );
                    }
                }
            });
    });
}
