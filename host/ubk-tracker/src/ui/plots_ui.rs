//! Plots: clinical joint angles, and the wrist positions x, y, z over time (the paper's
//! Fig. 4 and 5). A rolling window, pause, and hover values.

use crate::history::{CLINICAL_LABELS, History, Sample};
use crate::plot_style::{ANGLE_COLOURS, WRAP_JUMP_DEG, WRIST_COLOURS, split_at_jumps};
use crate::session::BodyFrame;
use crate::settings::Settings;
use egui::TextStyle;
use egui::containers::menu::{MenuButton, MenuConfig};
use egui_plot::{Corner, HoverPosition, Legend, Line, LineStyle, Plot, PlotPoint};

/// Points drawn per line per physical pixel of plot width: the history is decimated to
/// this, so a line costs the same to tessellate and paint whatever the window length (motion
/// data sampled at 200 Hz has no detail finer than a couple of pixels at plot scale).
const POINTS_PER_PIXEL: f32 = 0.5;

/// The legend: small text on a see-through background, out of the way in a corner.
fn legend() -> Legend {
    Legend::default()
        .text_style(TextStyle::Small)
        .background_alpha(0.5)
        .position(Corner::LeftTop)
        .follow_insertion_order(true)
}

/// The hover text: the line's name, how long ago, and its value with `unit`.
fn hover_label(pos: &HoverPosition<'_>, unit: &str) -> Option<String> {
    let text = |p: &PlotPoint| format!("{:.1} s: {:.1} {unit}", p.x, p.y);
    Some(match pos {
        HoverPosition::NearDataPoint {
            plot_name,
            position,
            ..
        } => format!("{plot_name}\n{}", text(position)),
        HoverPosition::Elsewhere { position } => text(position),
    })
}

/// The joints' names in [`ubk_host::confidence::JOINT_NAMES`] order, as shown.
pub const CONFIDENCE_LABELS: [&str; 5] =
    ["waist", "shoulder R", "elbow R", "shoulder L", "elbow L"];

/// Green at confidence 1 through yellow to red at 0.
pub fn confidence_colour(confidence: f64) -> egui::Color32 {
    let c = if confidence.is_finite() {
        confidence.clamp(0.0, 1.0) as f32
    } else {
        0.0
    };
    let (r, g) = if c >= 0.5 {
        ((2.0 - 2.0 * c) * 230.0, 200.0)
    } else {
        (230.0, 2.0 * c * 200.0)
    };
    egui::Color32::from_rgb(r as u8, g as u8, 40)
}

/// One coloured dot per joint (green → red with the confidence), the σ on hover. The dot is
/// painted (the default fonts have no filled circle) and named `confidence <joint>` for
/// screen readers.
fn confidence_dots(ui: &mut egui::Ui, quality: &ubk_host::confidence::FrameQuality) {
    for (joint, name) in quality.joints().iter().zip(CONFIDENCE_LABELS) {
        let hover = format!(
            "{name}: confidence {:.2}, σ {:.1}° per axis",
            joint.confidence,
            joint.sigma_rad.to_degrees()
        );
        let size = ui.text_style_height(&TextStyle::Body);
        let (rect, dot) = ui.allocate_exact_size(egui::vec2(size, size), egui::Sense::hover());
        ui.painter().circle_filled(
            rect.center(),
            size * 0.35,
            confidence_colour(joint.confidence),
        );
        dot.widget_info(|| {
            egui::WidgetInfo::labeled(egui::Role::Label, true, format!("confidence {name}"))
        });
        dot.on_hover_text(&hover);
        ui.weak(name).on_hover_text(hover);
    }
}

/// The plots. They own their history (the app feeds it the settled frames).
#[derive(Debug, Default)]
pub struct PlotsPanel {
    history: History,
}

impl PlotsPanel {
    /// The plotted history.
    pub fn history(&self) -> &History {
        &self.history
    }

    /// Adds a sample to the history.
    pub fn push(&mut self, sample: Sample) {
        self.history.push(sample);
    }

    /// Empties the history (a new source).
    pub fn clear(&mut self) {
        self.history.clear();
    }

    /// Draws the toolbar (pause, window, angles, confidence of `latest`, wrists) and the two
    /// plots; `settings` holds the window and the angles plotted.
    pub fn ui(&mut self, ui: &mut egui::Ui, settings: &mut Settings, latest: Option<&BodyFrame>) {
        let history = &mut self.history;
        plots_ui(ui, history, settings, latest);
    }
}

fn plots_ui(
    ui: &mut egui::Ui,
    history: &mut History,
    settings: &mut Settings,
    latest: Option<&BodyFrame>,
) {
    settings.plotted_angles.resize(CLINICAL_LABELS.len(), true);
    ui.horizontal(|ui| {
        let label = if history.paused {
            "Resume plots"
        } else {
            "Pause plots"
        };
        if ui.button(label).clicked() {
            history.paused = !history.paused;
        }
        ui.add(
            egui::Slider::new(&mut settings.plot_window_secs, 2.0..=60.0)
                .suffix(" s")
                .text("window"),
        );
        // Stays open while angles are ticked: choosing several is one visit.
        MenuButton::new("Angles…")
            .config(MenuConfig::new().close_behavior(egui::PopupCloseBehavior::CloseOnClickOutside))
            .ui(ui, |ui| {
                for (i, name) in CLINICAL_LABELS.iter().enumerate() {
                    ui.checkbox(&mut settings.plotted_angles[i], *name);
                }
            });
        if let Some(f) = latest {
            confidence_dots(ui, &f.quality);
        }
        if let Some(s) = history.latest() {
            for (side, name) in [(0, "R"), (1, "L")] {
                let [x, y, z] = s.wrist_cm[side];
                ui.weak(format!("wrist {name}: x {x:.1}  y {y:.1}  z {z:.1} cm"));
            }
        }
    });
    let window = settings.plot_window_secs;
    let h = ui.available_height();
    let w = ui.available_width();
    let plot_w = w * 0.5 - 6.0;
    let max_points =
        (plot_w * ui.ctx().pixels_per_point() * POINTS_PER_PIXEL).clamp(50.0, 2000.0) as usize;
    // Time is drawn as seconds before the newest sample (0 = now): small numbers whose
    // labels fit several to a window, where session times (t = 1234.5 s) fit one.
    let newest = history.latest().map_or(0.0, |s| s.t_secs);
    let relative = |pts: Vec<[f64; 2]>| -> Vec<[f64; 2]> {
        pts.into_iter().map(|[t, v]| [t - newest, v]).collect()
    };
    ui.horizontal(|ui| {
        Plot::new("angles")
            .height(h)
            .width(plot_w)
            .legend(legend())
            .y_axis_label("deg")
            .x_axis_label("s before now")
            .include_x(-window)
            .include_x(0.0)
            .label_formatter(|pos| hover_label(pos, "°"))
            .allow_scroll(false)
            .show(ui, |plot| {
                for (i, name) in CLINICAL_LABELS.iter().enumerate() {
                    if !settings.plotted_angles[i] {
                        continue;
                    }
                    let pts = relative(history.series(window, max_points, |s| s.angles_deg[i]));
                    // Runs of a wrapping angle share the name, hence one legend entry.
                    for (k, run) in split_at_jumps(&pts, WRAP_JUMP_DEG).into_iter().enumerate() {
                        plot.line(Line::new(*name, run).id((*name, k)).color(ANGLE_COLOURS[i]));
                    }
                }
            });
        Plot::new("wrists")
            .height(h)
            .width(plot_w)
            .legend(legend())
            .y_axis_label("cm")
            .x_axis_label("s before now")
            .include_x(-window)
            .include_x(0.0)
            .label_formatter(|pos| hover_label(pos, "cm"))
            .allow_scroll(false)
            .show(ui, |plot| {
                for (side, name, style) in [
                    (0, "R", LineStyle::Solid),
                    (1, "L", LineStyle::dashed_loose()),
                ] {
                    for (axis, label) in ["x", "y", "z"].iter().enumerate() {
                        let pts = relative(
                            history.series(window, max_points, |s| s.wrist_cm[side][axis]),
                        );
                        plot.line(
                            Line::new(format!("wrist {name} {label}"), pts)
                                .color(WRIST_COLOURS[side][axis])
                                .style(style),
                        );
                    }
                }
            });
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use egui_kittest::Harness;
    use egui_kittest::kittest::Queryable;

    #[test]
    fn pause_plots_freezes_the_panels_history_and_resume_lets_it_run() {
        let mut h = Harness::builder()
            .with_size(egui::vec2(900.0, 300.0))
            .build_ui_state(
                |ui, (panel, settings): &mut (PlotsPanel, Settings)| panel.ui(ui, settings, None),
                (PlotsPanel::default(), Settings::default()),
            );
        h.run();
        h.get_by_label("Pause plots").click();
        h.run();
        assert!(h.state().0.history().paused);
        h.get_by_label("Resume plots").click();
        h.run();
        assert!(!h.state().0.history().paused);
    }
}
