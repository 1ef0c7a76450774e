//! Settings saved between runs (eframe storage). Every field has a default, so a settings
//! blob from an older version still loads.

use crate::app::Tab;
use crate::body::BodyDims;
use crate::camera::OrbitCamera;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use ubk_core::model::Segment;

/// Which kind of source the user chose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum SourceKind {
    /// The simulated subject (the default: it works with no hardware).
    #[default]
    Simulator,
    /// Real boards on serial ports.
    Serial,
    /// A recording played back.
    Replay,
}

/// One serial port the user picked, and the segment its board is on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default)]
pub struct PortChoice {
    /// Device path.
    pub path: String,
    /// The segment, or `None` to let the session choose from the board's name.
    pub segment: Option<Segment>,
}

/// Everything the tracker remembers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Settings {
    /// The source kind.
    pub source: SourceKind,
    /// Simulator motion script, by its `MotionScript::name`.
    pub script: String,
    /// Simulator seed.
    pub sim_seed: u64,
    /// Serial ports, one per board.
    pub ports: Vec<PortChoice>,
    /// Serial baud rate.
    pub baud: u32,
    /// Recording to replay.
    pub replay_path: String,
    /// Replay speed.
    pub replay_speed: f64,
    /// Body dimensions.
    pub body: BodyDims,
    /// Body-model file to save to / load from.
    pub body_file: String,
    /// Folder for recordings.
    pub record_dir: String,
    /// Recording file name (without folder).
    pub record_name: String,
    /// Export destination (its extension picks the format).
    pub export_path: String,
    /// Plot window, seconds.
    pub plot_window_secs: f64,
    /// Which clinical angles are plotted (by index into the clinical list).
    pub plotted_angles: Vec<bool>,
    /// Hold time of the calibration pose, seconds.
    pub calib_hold_secs: f64,
    /// Countdown before the hold, seconds.
    pub calib_countdown_secs: f64,
    /// The 3D view's camera.
    pub camera: OrbitCamera,
    /// Ask live boards for their raw sensor stream too, so a recording can be re-fused
    /// offline (`ubk solve --refuse`), as `ubk record --raw` does.
    pub record_raw: bool,
    /// The control panel's open tab.
    pub tab: Tab,
    /// The first-screen guidance was closed.
    pub guide_dismissed: bool,
    /// Smooth the live joints with a fixed lag of [`LIVE_SMOOTH_LAG_FRAMES`] frames (off by
    /// default: the frames as solved).
    pub live_smooth: bool,
}

/// The live smoother's lag when [`Settings::live_smooth`] is on, frames (20 ms at 200 Hz).
pub const LIVE_SMOOTH_LAG_FRAMES: usize = 4;

impl Default for Settings {
    fn default() -> Self {
        Self {
            source: SourceKind::Simulator,
            script: "a-forearm-raise".into(),
            sim_seed: 1,
            ports: Vec::new(),
            baud: 115_200,
            replay_path: String::new(),
            replay_speed: 1.0,
            body: BodyDims::default(),
            body_file: "body-model.toml".into(),
            record_dir: "recordings".into(),
            record_name: format!("session.{}", crate::files::RECORDING_EXTENSION),
            export_path: "session.csv".into(),
            plot_window_secs: 10.0,
            plotted_angles: vec![true; 7],
            calib_hold_secs: 2.0,
            calib_countdown_secs: 3.0,
            camera: OrbitCamera::default(),
            record_raw: false,
            tab: Tab::default(),
            guide_dismissed: false,
            live_smooth: false,
        }
    }
}

impl Settings {
    /// The full path of the next recording.
    pub fn record_path(&self) -> PathBuf {
        PathBuf::from(&self.record_dir).join(&self.record_name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn old_or_partial_settings_still_load() {
        let s: Settings = serde_json::from_str(r#"{"script":"c","baud":9600}"#).unwrap();
        assert_eq!(s.baud, 9600);
        assert_eq!(s.source, SourceKind::Simulator);
        let back: Settings = serde_json::from_str(&serde_json::to_string(&s).unwrap()).unwrap();
        assert_eq!(
            (back.baud, back.script.as_str(), back.source),
            (9600, "c", SourceKind::Simulator)
        );
        // JSON floats round-trip to the last bit or so.
        assert!((back.body.shoulder_width_m - s.body.shoulder_width_m).abs() < 1e-12);
    }
}
