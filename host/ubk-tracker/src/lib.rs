//! ubk-tracker: the desktop tracker (eframe). Live 3D body, sensors, calibration, plots,
//! record, replay and export, over `ubk_host::live`.
//!
//! [`app::TrackerApp`] holds the session and the logic and applies what the panels ask
//! for; [`ui`]'s panels (each a small struct with its own state) draw it. The pure parts (the
//! camera, the scene geometry, the plot history, the calibration wizard, sensor
//! identification, the body dimensions) are modules of their own with their own tests.

pub mod app;
pub mod bench;
pub mod body;
pub mod browse;
pub mod camera;
pub mod export;
pub mod file_dialog;
pub mod files;
pub mod history;
pub mod messages;
pub mod moveid;
pub mod plot_style;
pub mod raster;
pub mod render3d;
pub mod repaint;
pub mod scene;
pub mod session;
pub mod settings;
pub mod stream;
pub mod test_pose;
pub mod ui;
pub mod view_check;
pub mod wizard;
pub mod zoom;

use app::TrackerApp;

impl TrackerApp {
    /// One frame: poll the session, then draw. eframe calls this through [`eframe::App`];
    /// tests call it directly.
    pub fn show(&mut self, ui: &mut egui::Ui) {
        let now = ui.input(|i| i.time);
        self.tick(now);
        self.draw(ui);
        self.settings.tab = self.tab;
    }
}

/// The key the settings are stored under.
pub const SETTINGS_KEY: &str = "ubk-tracker-settings";

impl eframe::App for TrackerApp {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        let started = std::time::Instant::now();
        if let Some(b) = self.bench.as_mut() {
            if let Some(last) = b.last_frame_start
                && b.started_secs.is_some()
            {
                b.interval_ms
                    .push(started.duration_since(last).as_secs_f64() * 1000.0);
            }
            b.last_frame_start = Some(started);
        }
        self.show(ui);
        if let Some(b) = self.bench.as_mut()
            && b.started_secs.is_some()
        {
            b.ui_ms.push(started.elapsed().as_secs_f64() * 1000.0);
        }
        if self.bench.is_some() {
            let cpu = frame.info().cpu_usage;
            match self.bench_frame(cpu) {
                bench::BenchAction::Close => {
                    ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
                }
                bench::BenchAction::RepaintNow => ui.ctx().request_repaint(),
                bench::BenchAction::Normal => {}
            }
        }
    }

    fn clear_color(&self, visuals: &egui::Visuals) -> [f32; 4] {
        // The panels are transparent (`ui::install_style`): the clear is their background.
        ui::panel_background(visuals).to_normalized_gamma_f32()
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        if self.options.test_pose.is_some() || self.options.bench_frames.is_some() {
            // A test pose's camera and empty source, and a bench's replay of the recording it
            // made in a temporary folder, are not the user's settings.
            return;
        }
        eframe::set_value(storage, SETTINGS_KEY, &self.settings);
    }

    fn on_exit(&mut self, gl: Option<&eframe::glow::Context>) {
        if let Some(gl) = gl {
            self.panels.view.destroy(gl);
        }
        // Stop the source here, not on a thread the exiting process would not wait for: a
        // simulator's boards and their temporary folder go with it.
        self.sessions.stop_now();
    }
}
