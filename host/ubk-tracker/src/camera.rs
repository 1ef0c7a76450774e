//! The 3D view's orbit camera and its projection onto the screen (glam, f32).
//!
//! The world is ENU, z up (DESIGN.md). The camera orbits a target point: `yaw_rad` turns it
//! about world z (0 = looking from +x, in front of a subject facing +x), `pitch_rad` raises
//! it above the horizon.

use egui::{Pos2, Rect};
use glam::Vec3;
use serde::{Deserialize, Serialize};

/// A named viewpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ViewPreset {
    /// From in front of the subject (world +x looking back at −x).
    Front,
    /// From the subject's left (world +y).
    Side,
    /// From above.
    Top,
}

/// Orbit/pan/zoom camera. Persisted with the settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct OrbitCamera {
    /// Rotation about world z, radians.
    pub yaw_rad: f32,
    /// Elevation above the horizon, radians (clamped to ±89°).
    pub pitch_rad: f32,
    /// Distance from the target, metres.
    pub distance_m: f32,
    /// The point looked at, world frame, metres.
    pub target_in_world: [f32; 3],
    /// Vertical field of view, radians.
    pub fov_y_rad: f32,
}

impl Default for OrbitCamera {
    fn default() -> Self {
        Self {
            yaw_rad: 0.6,
            pitch_rad: 0.25,
            // Framed for the arms raised too: the hands reach about 1.2 m above the pelvis.
            distance_m: 2.9,
            target_in_world: [0.0, 0.0, 0.3],
            fov_y_rad: 0.8,
        }
    }
}

/// A point projected onto the screen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projected {
    /// Screen position, points.
    pub pos: Pos2,
    /// Distance along the view direction, metres (larger is farther).
    pub depth_m: f32,
}

const PITCH_LIMIT: f32 = 89.0 * std::f32::consts::PI / 180.0;

impl OrbitCamera {
    /// Moves the camera to a preset, keeping target and distance.
    pub fn apply_preset(&mut self, preset: ViewPreset) {
        let (yaw, pitch) = match preset {
            ViewPreset::Front => (0.0, 0.05),
            ViewPreset::Side => (std::f32::consts::FRAC_PI_2, 0.05),
            ViewPreset::Top => (0.0, PITCH_LIMIT),
        };
        self.yaw_rad = yaw;
        self.pitch_rad = pitch;
    }

    /// Orbits by a screen drag (points).
    pub fn orbit(&mut self, drag_x: f32, drag_y: f32) {
        self.yaw_rad -= drag_x * 0.01;
        self.pitch_rad = (self.pitch_rad + drag_y * 0.01).clamp(-PITCH_LIMIT, PITCH_LIMIT);
    }

    /// Zooms by a factor (> 1 comes closer).
    pub fn zoom(&mut self, factor: f32) {
        if factor.is_finite() && factor > 0.0 {
            self.distance_m = (self.distance_m / factor).clamp(0.3, 30.0);
        }
    }

    /// Pans by a screen drag (points) within a view `height_pts` tall.
    pub fn pan(&mut self, drag_x: f32, drag_y: f32, height_pts: f32) {
        let metres_per_pt =
            2.0 * self.distance_m * (0.5 * self.fov_y_rad).tan() / height_pts.max(1.0);
        let (right, up, _) = self.basis();
        let t = Vec3::from(self.target_in_world) - right * drag_x * metres_per_pt
            + up * drag_y * metres_per_pt;
        self.target_in_world = t.into();
    }

    /// The camera position, world frame.
    pub fn eye_in_world(&self) -> Vec3 {
        let dir = Vec3::new(
            self.pitch_rad.cos() * self.yaw_rad.cos(),
            self.pitch_rad.cos() * self.yaw_rad.sin(),
            self.pitch_rad.sin(),
        );
        Vec3::from(self.target_in_world) + dir * self.distance_m
    }

    /// Right, up and forward (into the screen) unit vectors of the view, world frame.
    fn basis(&self) -> (Vec3, Vec3, Vec3) {
        let forward =
            (Vec3::from(self.target_in_world) - self.eye_in_world()).normalize_or(Vec3::NEG_X);
        let right = forward.cross(Vec3::Z).normalize_or(Vec3::Y);
        let up = right.cross(forward);
        (right, up, forward)
    }

    /// A projector for a view rectangle (a pinhole camera with the vertical field of view
    /// spanning the rectangle's height).
    pub fn projector(&self, rect: Rect) -> Projector {
        let (right, up, forward) = self.basis();
        Projector {
            eye_in_world: self.eye_in_world(),
            right,
            up,
            forward,
            focal_pts: 0.5 * rect.height().max(1.0) / (0.5 * self.fov_y_rad).tan().max(1e-3),
            centre: rect.center(),
        }
    }
}

/// Nearest depth drawn, metres.
const NEAR_M: f32 = 0.05;

/// Projects world points into one view rectangle.
#[derive(Debug, Clone, Copy)]
pub struct Projector {
    /// The camera position, world frame.
    pub eye_in_world: Vec3,
    right: Vec3,
    up: Vec3,
    forward: Vec3,
    focal_pts: f32,
    centre: Pos2,
}

impl Projector {
    /// The screen position and depth of `p_in_world`, or `None` behind the camera.
    pub fn project(&self, p_in_world: Vec3) -> Option<Projected> {
        let d = p_in_world - self.eye_in_world;
        let depth_m = d.dot(self.forward);
        if depth_m <= NEAR_M {
            return None;
        }
        let x = d.dot(self.right) / depth_m * self.focal_pts;
        let y = d.dot(self.up) / depth_m * self.focal_pts;
        Some(Projected {
            pos: Pos2::new(self.centre.x + x, self.centre.y - y),
            depth_m,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rect() -> Rect {
        Rect::from_min_size(Pos2::ZERO, egui::vec2(800.0, 600.0))
    }

    #[test]
    fn the_target_projects_to_the_centre() {
        let cam = OrbitCamera::default();
        let p = cam
            .projector(rect())
            .project(Vec3::from(cam.target_in_world))
            .unwrap();
        assert!((p.pos - rect().center()).length() < 1e-3);
        assert!((p.depth_m - cam.distance_m).abs() < 1e-4);
    }

    #[test]
    fn front_view_puts_the_subjects_left_on_screen_right_and_up_up() {
        let mut cam = OrbitCamera::default();
        cam.apply_preset(ViewPreset::Front);
        let proj = cam.projector(rect());
        let t = Vec3::from(cam.target_in_world);
        let left = proj.project(t + Vec3::Y * 0.3).unwrap();
        let up = proj.project(t + Vec3::Z * 0.3).unwrap();
        // Facing the subject, their left (+y) appears on the viewer's right.
        assert!(left.pos.x > rect().center().x + 10.0);
        assert!(up.pos.y < rect().center().y - 10.0);
    }

    #[test]
    fn points_behind_the_camera_are_culled_and_zoom_is_bounded() {
        let mut cam = OrbitCamera::default();
        let behind = cam.eye_in_world() * 2.0 - Vec3::from(cam.target_in_world);
        assert!(cam.projector(rect()).project(behind).is_none());
        cam.zoom(1e9);
        assert!(cam.distance_m >= 0.3);
        cam.zoom(f32::NAN);
        assert!(cam.distance_m.is_finite());
    }

    #[test]
    fn top_view_stays_finite() {
        let mut cam = OrbitCamera::default();
        cam.apply_preset(ViewPreset::Top);
        cam.orbit(0.0, 1e6);
        let p = cam.projector(rect()).project(Vec3::ZERO).unwrap();
        assert!(p.pos.x.is_finite() && p.pos.y.is_finite());
    }
}
