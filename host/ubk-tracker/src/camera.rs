//! The 3D view's orbit camera and its projection onto the screen (glam, f32).
//!
//! The world is ENU, z up (DESIGN.md). The camera orbits a target point: `yaw_rad` turns it
//! about world z (0 = looking from +x, in front of a subject facing +x), `pitch_rad` raises
//! it above the horizon.

use egui::{Pos2, Rect};
use glam::{Mat4, Vec3};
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
    /// The closest the camera comes to its target, metres, whatever the body ([`crate::zoom`]
    /// keeps it farther, outside the body).
    pub const MIN_DISTANCE_M: f32 = 0.3;
    /// The farthest, metres.
    pub const MAX_DISTANCE_M: f32 = 30.0;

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

/// Nearest depth drawn, metres: the zoom keeps the eye [`crate::zoom::BODY_CLEARANCE_M`]
/// outside the body's bounding sphere, so the body is never cut, and a 24-bit depth buffer
/// resolves well under a millimetre at 5 m with it (z² / (near · 2²⁴) = 15 µm).
pub const NEAR_M: f32 = 0.1;

/// How far behind the target the far plane lies, metres (the 4 m floor grid fits).
const FAR_BEYOND_TARGET_M: f32 = 10.0;

impl OrbitCamera {
    /// The camera with every non-finite or out-of-range field (from an old or edited
    /// settings file) replaced by the default's: the view never draws NaN.
    pub fn sanitized(&self) -> Self {
        let d = Self::default();
        let ok = |x: f32| x.is_finite();
        Self {
            yaw_rad: if ok(self.yaw_rad) {
                self.yaw_rad
            } else {
                d.yaw_rad
            },
            pitch_rad: if ok(self.pitch_rad) {
                self.pitch_rad.clamp(-PITCH_LIMIT, PITCH_LIMIT)
            } else {
                d.pitch_rad
            },
            distance_m: if ok(self.distance_m) {
                self.distance_m
                    .clamp(Self::MIN_DISTANCE_M, Self::MAX_DISTANCE_M)
            } else {
                d.distance_m
            },
            target_in_world: if self.target_in_world.iter().all(|x| ok(*x)) {
                self.target_in_world
            } else {
                d.target_in_world
            },
            fov_y_rad: if ok(self.fov_y_rad) && (0.1..=2.5).contains(&self.fov_y_rad) {
                self.fov_y_rad
            } else {
                d.fov_y_rad
            },
        }
    }

    /// View (eye) coordinates from world coordinates: OpenGL's convention, x right, y up,
    /// looking down −z. The same basis as [`Projector`], so GL and painter overlays agree.
    pub fn view_from_world(&self) -> Mat4 {
        let (right, up, forward) = self.basis();
        let eye = self.eye_in_world();
        let back = -forward;
        Mat4::from_cols(
            right.extend(0.0),
            up.extend(0.0),
            back.extend(0.0),
            glam::Vec4::W,
        )
        .transpose()
            * Mat4::from_translation(-eye)
    }

    /// OpenGL clip coordinates from world coordinates for a view `aspect` (width / height)
    /// wide: the pinhole of [`Projector`], with a near plane at [`NEAR_M`].
    pub fn clip_from_world(&self, aspect: f32) -> Mat4 {
        let aspect = if aspect.is_finite() && aspect > 0.0 {
            aspect
        } else {
            1.0
        };
        let far_m = self.distance_m.max(Self::MIN_DISTANCE_M) + FAR_BEYOND_TARGET_M;
        // gluPerspective: eye z in [-near, -far] to clip z / w in [-1, 1].
        let f = 1.0 / (0.5 * self.fov_y_rad).tan().max(1e-3);
        let (n, fa) = (NEAR_M, far_m);
        let projection = Mat4::from_cols(
            glam::Vec4::new(f / aspect, 0.0, 0.0, 0.0),
            glam::Vec4::new(0.0, f, 0.0, 0.0),
            glam::Vec4::new(0.0, 0.0, (fa + n) / (n - fa), -1.0),
            glam::Vec4::new(0.0, 0.0, 2.0 * fa * n / (n - fa), 0.0),
        );
        projection * self.view_from_world()
    }
}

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
    fn points_behind_the_camera_are_culled() {
        let cam = OrbitCamera::default();
        let behind = cam.eye_in_world() * 2.0 - Vec3::from(cam.target_in_world);
        assert!(cam.projector(rect()).project(behind).is_none());
    }

    /// The GL matrix puts a point where the painter's projector does, and orders depth the
    /// same way (nearer is smaller in clip z / w).
    #[test]
    fn the_gl_matrix_agrees_with_the_projector() {
        let mut cam = OrbitCamera::default();
        cam.orbit(-40.0, 25.0);
        let r = rect();
        let proj = cam.projector(r);
        let clip = cam.clip_from_world(r.width() / r.height());
        let ndc = |p: Vec3| clip.project_point3(p);
        for p in [
            Vec3::ZERO,
            Vec3::new(0.2, -0.3, 0.5),
            Vec3::new(-0.4, 0.1, -0.8),
        ] {
            let a = proj.project(p).unwrap();
            let n = ndc(p);
            let x = r.center().x + n.x * 0.5 * r.width();
            let y = r.center().y - n.y * 0.5 * r.height();
            assert!(
                (x - a.pos.x).abs() < 0.05 && (y - a.pos.y).abs() < 0.05,
                "{p}"
            );
            assert!(n.z > -1.0 && n.z < 1.0, "inside the depth range: {n}");
        }
        let eye = cam.eye_in_world();
        let t = Vec3::from(cam.target_in_world);
        let near = t + (eye - t) * 0.5;
        assert!(ndc(near).z < ndc(t).z, "nearer is smaller depth");
    }

    #[test]
    fn a_corrupt_camera_is_sanitized() {
        let cam = OrbitCamera {
            yaw_rad: f32::NAN,
            pitch_rad: f32::INFINITY,
            distance_m: -1.0,
            target_in_world: [0.0, f32::NAN, 0.0],
            fov_y_rad: 0.0,
        }
        .sanitized();
        let m = cam.clip_from_world(f32::NAN);
        assert!(m.is_finite(), "{m}");
        assert!(cam.distance_m >= 0.3);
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
