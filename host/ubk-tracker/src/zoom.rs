//! The 3D view's zoom: smooth, exponential in the scroll, and never into the body.
//!
//! A scroll or pinch moves a target distance (a wheel notch brings the camera the same
//! fraction closer wherever it is); the camera's distance then follows the target over
//! about 100 ms, frame by frame, and asks for frames only while it moves. The target is
//! clamped so that the eye stays outside the body's bounding sphere with
//! [`BODY_CLEARANCE_M`] to spare, which is what lets the near plane ([`crate::camera::NEAR_M`])
//! sit well in front of anything the view frames.

use crate::camera::OrbitCamera;
use glam::Vec3;

/// How far the eye stays outside the body's bounding sphere, metres. More than
/// [`crate::camera::NEAR_M`], so the near plane never cuts into the body.
pub const BODY_CLEARANCE_M: f32 = 0.15;

/// Natural log of the distance per point scrolled: a wheel notch (egui's 40 points) comes
/// 12 % closer.
const LN_DISTANCE_PER_SCROLL_PT: f32 = 0.003_2;

/// Time constant of the approach to the target, seconds: 95 % of the way in about 100 ms.
const APPROACH_TAU_SECS: f32 = 0.033;

/// Within this (natural log of the distance, about 0.1 %) the target counts as reached.
const SETTLED_LN: f32 = 1e-3;

/// The longest step one frame advances the approach, seconds (a frame after a long idle
/// moves as much as a normal one would, not the whole way at once).
const MAX_STEP_SECS: f32 = 0.05;

/// A sphere, world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundingSphere {
    /// Centre, world frame, metres.
    pub centre_in_world: Vec3,
    /// Radius, metres.
    pub radius_m: f32,
}

/// A sphere around every finite point (the centre of their bounding box, not the smallest
/// sphere: close enough for a body), or `None` without a finite point.
pub fn bounding_sphere(points: impl Iterator<Item = Vec3> + Clone) -> Option<BoundingSphere> {
    let (lo, hi) =
        points
            .clone()
            .filter(|p| p.is_finite())
            .fold(None, |acc: Option<(Vec3, Vec3)>, p| match acc {
                None => Some((p, p)),
                Some((lo, hi)) => Some((lo.min(p), hi.max(p))),
            })?;
    let centre = 0.5 * (lo + hi);
    let radius = points
        .filter(|p| p.is_finite())
        .map(|p| p.distance(centre))
        .fold(0.0f32, f32::max);
    Some(BoundingSphere {
        centre_in_world: centre,
        radius_m: radius,
    })
}

/// The smallest distance from `cam`'s target, along its line of sight, at which the eye is
/// outside `body` grown by [`BODY_CLEARANCE_M`] (and at least the camera's own minimum).
/// Where the line of sight misses the grown sphere, any distance is outside it.
pub fn min_distance_m(cam: &OrbitCamera, body: Option<&BoundingSphere>) -> f32 {
    let floor = OrbitCamera::MIN_DISTANCE_M;
    let Some(body) = body.filter(|b| b.centre_in_world.is_finite() && b.radius_m.is_finite())
    else {
        return floor;
    };
    let target = Vec3::from(cam.target_in_world);
    let dir = cam.eye_in_world() - target;
    let Some(dir) = dir.try_normalize() else {
        return floor;
    };
    // |target + dir·d − centre|² = r²: d² + 2·b·d + c = 0.
    let r = body.radius_m.max(0.0) + BODY_CLEARANCE_M;
    let offset = target - body.centre_in_world;
    let b = offset.dot(dir);
    let c = offset.length_squared() - r * r;
    let disc = b * b - c;
    // The line misses the sphere (or the sums overflowed to NaN).
    if disc.is_nan() || disc < 0.0 {
        return floor;
    }
    // The far root: where the eye, coming in from far away, first touches the sphere.
    let exit = -b + disc.sqrt();
    if exit.is_finite() {
        exit.max(floor)
    } else {
        floor
    }
}

/// The zoom's animation state (not persisted: the camera's distance is).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SmoothZoom {
    /// The distance being approached, metres, while zooming.
    target_distance_m: Option<f32>,
    /// The distance this last gave the camera: anything else means the camera was moved
    /// by something else (a preset, Reset), and the old target is dropped.
    last_set_m: Option<f32>,
}

impl SmoothZoom {
    /// True while the camera is still moving towards a target.
    pub fn is_animating(&self) -> bool {
        self.target_distance_m.is_some()
    }

    /// Adds one frame's input: `scroll_pts` (egui's smooth scroll, positive = wheel away
    /// from the user = closer) and `pinch_factor` (egui's zoom delta, > 1 = closer).
    /// Non-finite or non-positive input is ignored.
    pub fn input(&mut self, cam: &OrbitCamera, scroll_pts: f32, pinch_factor: f32) {
        let mut ln_step = 0.0;
        if scroll_pts.is_finite() {
            ln_step -= scroll_pts * LN_DISTANCE_PER_SCROLL_PT;
        }
        if pinch_factor.is_finite() && pinch_factor > 0.0 {
            ln_step -= pinch_factor.ln();
        }
        if ln_step == 0.0 || !ln_step.is_finite() {
            return;
        }
        let from = self.current_target(cam);
        let ln = (from.ln() + ln_step).clamp(
            OrbitCamera::MIN_DISTANCE_M.ln(),
            OrbitCamera::MAX_DISTANCE_M.ln(),
        );
        self.target_distance_m = Some(ln.exp());
    }

    /// The target, or the camera's own distance when there is none.
    fn current_target(&self, cam: &OrbitCamera) -> f32 {
        let own = cam.sanitized().distance_m;
        match (self.target_distance_m, self.last_set_m) {
            (Some(t), Some(set)) if set == cam.distance_m => t,
            (Some(t), None) => t,
            _ => own,
        }
    }

    /// Moves `cam` towards the target by a frame of `dt_secs`, never closer than
    /// [`min_distance_m`] to `body`. Returns true while the camera is still moving (ask for
    /// another frame); false when it is still, so an idle window stays idle.
    pub fn advance(
        &mut self,
        cam: &mut OrbitCamera,
        dt_secs: f32,
        body: Option<&BoundingSphere>,
    ) -> bool {
        if self.last_set_m.is_some_and(|set| set != cam.distance_m) {
            // A preset or Reset moved the camera: that wins over an old target.
            self.target_distance_m = None;
        }
        *cam = cam.sanitized();
        let min = min_distance_m(cam, body).min(OrbitCamera::MAX_DISTANCE_M);
        let lo = min.ln();
        let hi = OrbitCamera::MAX_DISTANCE_M.ln();
        let ln_now = cam.distance_m.ln().clamp(lo, hi);
        let moving = match self.target_distance_m {
            None => {
                cam.distance_m = ln_now.exp();
                false
            }
            Some(target) => {
                let ln_target = target.ln().clamp(lo, hi);
                let dt = if dt_secs.is_finite() {
                    dt_secs.clamp(0.0, MAX_STEP_SECS)
                } else {
                    0.0
                };
                let keep = (-dt / APPROACH_TAU_SECS).exp();
                let ln_next = ln_target + (ln_now - ln_target) * keep;
                if (ln_next - ln_target).abs() < SETTLED_LN {
                    cam.distance_m = ln_target.exp();
                    self.target_distance_m = None;
                    false
                } else {
                    cam.distance_m = ln_next.exp();
                    self.target_distance_m = Some(ln_target.exp());
                    true
                }
            }
        };
        self.last_set_m = Some(cam.distance_m);
        moving
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::build_scene;
    use crate::test_pose::TestPose;
    use ubk_core::model::BodyModel;

    /// One wheel notch as egui delivers it: 40 points spread over frames (90 % in 0.1 s).
    const NOTCH_PTS: f32 = 40.0;
    const FRAME_SECS: f32 = 1.0 / 60.0;

    fn body() -> BoundingSphere {
        let model = BodyModel::from_height(1.75).unwrap();
        let g = build_scene(&TestPose::ArmsCrossed.frame(&model), &model, -0.9);
        bounding_sphere(g.vertices.iter().map(|v| v.pos_in_world_m)).unwrap()
    }

    /// Scrolls `notches` wheel notches, one per 50 ms, in egui's smoothed slices, running
    /// frames until the camera settles; calls `each` after every frame.
    fn scroll(
        cam: &mut OrbitCamera,
        zoom: &mut SmoothZoom,
        notches: usize,
        body: Option<&BoundingSphere>,
        mut each: impl FnMut(&OrbitCamera),
    ) -> usize {
        let mut unprocessed = 0.0f32;
        let mut frames = 0;
        for frame in 0..100_000 {
            if frame % 3 == 0 && frame / 3 < notches {
                unprocessed += NOTCH_PTS;
            }
            let slice = if unprocessed.abs() < 1.0 {
                unprocessed
            } else {
                unprocessed * 0.3
            };
            unprocessed -= slice;
            zoom.input(cam, slice, 1.0);
            let moving = zoom.advance(cam, FRAME_SECS, body);
            each(cam);
            frames += 1;
            if !moving && unprocessed == 0.0 && frame / 3 >= notches {
                break;
            }
        }
        frames
    }

    #[test]
    fn no_number_of_wheel_notches_goes_inside_the_body() {
        let body = body();
        for notches in [1, 6, 12, 40, 200] {
            let mut cam = OrbitCamera::default();
            let mut zoom = SmoothZoom::default();
            let mut closest = f32::INFINITY;
            scroll(&mut cam, &mut zoom, notches, Some(&body), |c| {
                closest = closest.min(c.eye_in_world().distance(body.centre_in_world));
            });
            assert!(
                closest >= body.radius_m + BODY_CLEARANCE_M - 1e-3,
                "{notches} notches: eye {closest} m from the centre of a {} m body",
                body.radius_m
            );
        }
        // Also from the side, from above, and with the target panned off the body.
        for (yaw, pitch, target) in [
            (1.57, 0.0, [0.0, 0.0, 0.3]),
            (0.3, 1.5, [0.0, 0.0, 0.3]),
            (0.0, 0.1, [0.0, 1.5, 0.3]),
        ] {
            let mut cam = OrbitCamera {
                yaw_rad: yaw,
                pitch_rad: pitch,
                target_in_world: target,
                ..Default::default()
            };
            let mut zoom = SmoothZoom::default();
            let mut closest = f32::INFINITY;
            scroll(&mut cam, &mut zoom, 100, Some(&body), |c| {
                closest = closest.min(c.eye_in_world().distance(body.centre_in_world));
            });
            assert!(
                closest >= body.radius_m + BODY_CLEARANCE_M - 1e-3,
                "{yaw} {pitch}"
            );
        }
    }

    /// The body moving towards the camera pushes it back at once.
    #[test]
    fn a_body_that_grows_pushes_the_camera_out() {
        let mut cam = OrbitCamera {
            distance_m: 0.5,
            ..Default::default()
        };
        let mut zoom = SmoothZoom::default();
        let body = body();
        assert!(
            !zoom.advance(&mut cam, FRAME_SECS, Some(&body)),
            "no animation for that"
        );
        assert!(cam.eye_in_world().distance(body.centre_in_world) >= body.radius_m + 0.149);
    }

    #[test]
    fn zoom_is_monotonic_and_continuous_in_the_scroll() {
        let settle = |scroll_pts: f32| {
            let mut cam = OrbitCamera::default();
            let mut zoom = SmoothZoom::default();
            zoom.input(&cam, scroll_pts, 1.0);
            for _ in 0..1000 {
                if !zoom.advance(&mut cam, FRAME_SECS, None) {
                    break;
                }
            }
            cam.distance_m
        };
        let mut last = settle(-200.0);
        for i in -199..=400 {
            let d = settle(i as f32);
            assert!(d <= last + 1e-6, "scroll {i}: {d} after {last}");
            // Continuous: one point more changes the distance by its exponential share.
            assert!(
                (last - d) <= last * 0.004 + 1e-5,
                "scroll {i}: {last} to {d}"
            );
            last = d;
        }
        assert!(settle(0.0) == OrbitCamera::default().distance_m);
        assert!(settle(40.0) < settle(0.0) && settle(-40.0) > settle(0.0));
        // The same scroll is the same factor wherever the camera is.
        let ratio = settle(40.0) / settle(0.0);
        assert!((ratio - (-40.0 * LN_DISTANCE_PER_SCROLL_PT).exp()).abs() < 1e-3);
    }

    /// The distance moves smoothly: no frame covers more than half the way, it reaches the
    /// target within about 100 ms of the last input, and then no frame is asked for.
    #[test]
    fn the_camera_glides_and_then_goes_quiet() {
        let mut cam = OrbitCamera::default();
        let mut zoom = SmoothZoom::default();
        let start = cam.distance_m;
        zoom.input(&cam, 120.0, 1.0);
        let target = start * (-120.0 * LN_DISTANCE_PER_SCROLL_PT).exp();
        let mut frames = 0;
        let mut prev = start;
        while zoom.advance(&mut cam, FRAME_SECS, None) {
            assert!(
                cam.distance_m < prev && cam.distance_m > target,
                "no overshoot"
            );
            assert!(
                (prev - cam.distance_m) <= 0.5 * (start - target),
                "one frame, a jump"
            );
            prev = cam.distance_m;
            frames += 1;
            assert!(frames < 100);
        }
        assert!((cam.distance_m - target).abs() < 1e-4);
        assert!(frames as f32 * FRAME_SECS <= 0.2, "{frames} frames");
        assert!(frames >= 3, "{frames} frames: not animated");
        assert!(!zoom.is_animating());
        assert!(!zoom.advance(&mut cam, FRAME_SECS, None), "idle stays idle");
    }

    #[test]
    fn a_pinch_zooms_and_a_preset_drops_the_target() {
        let mut cam = OrbitCamera::default();
        let mut zoom = SmoothZoom::default();
        zoom.input(&cam, 0.0, 2.0);
        while zoom.advance(&mut cam, FRAME_SECS, None) {}
        assert!((cam.distance_m - 1.45).abs() < 1e-3, "{}", cam.distance_m);
        zoom.input(&cam, 200.0, 1.0);
        zoom.advance(&mut cam, FRAME_SECS, None);
        cam = OrbitCamera::default();
        assert!(!zoom.advance(&mut cam, FRAME_SECS, None));
        assert_eq!(cam.distance_m, OrbitCamera::default().distance_m);
    }

    #[test]
    fn nan_and_huge_input_keep_the_camera_finite() {
        let body = body();
        let bad_body = BoundingSphere {
            centre_in_world: Vec3::NAN,
            radius_m: f32::INFINITY,
        };
        for scroll in [
            f32::NAN,
            f32::INFINITY,
            -f32::INFINITY,
            1e30,
            -1e30,
            f32::MAX,
        ] {
            for pinch in [f32::NAN, 0.0, -1.0, f32::INFINITY, 1e-30, 1e30] {
                for dt in [f32::NAN, -1.0, 0.0, 1e9, f32::INFINITY] {
                    for b in [None, Some(&body), Some(&bad_body)] {
                        let mut cam = OrbitCamera::default();
                        let mut zoom = SmoothZoom::default();
                        zoom.input(&cam, scroll, pinch);
                        for _ in 0..3 {
                            zoom.advance(&mut cam, dt, b);
                        }
                        assert!(
                            cam.distance_m.is_finite()
                                && cam.distance_m >= OrbitCamera::MIN_DISTANCE_M
                                && cam.distance_m <= OrbitCamera::MAX_DISTANCE_M,
                            "{scroll} {pinch} {dt}: {}",
                            cam.distance_m
                        );
                        assert!(cam.clip_from_world(1.5).is_finite());
                    }
                }
            }
        }
        // A corrupt camera (an edited settings file) comes out finite too.
        let mut cam = OrbitCamera {
            distance_m: f32::NAN,
            target_in_world: [f32::INFINITY, 0.0, 0.0],
            ..Default::default()
        };
        let mut zoom = SmoothZoom::default();
        zoom.input(&cam, 40.0, 1.0);
        zoom.advance(&mut cam, FRAME_SECS, Some(&body));
        assert!(cam.distance_m.is_finite() && cam.eye_in_world().is_finite());
    }

    #[test]
    fn the_bounding_sphere_holds_every_point_and_ignores_nan() {
        let pts = [
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(-1.0, 0.5, 0.2),
            Vec3::NAN,
            Vec3::new(0.0, -2.0, 1.0),
        ];
        let s = bounding_sphere(pts.iter().copied()).unwrap();
        for p in pts.iter().filter(|p| p.is_finite()) {
            assert!(p.distance(s.centre_in_world) <= s.radius_m + 1e-6);
        }
        assert!(bounding_sphere([Vec3::NAN].into_iter()).is_none());
        assert!(bounding_sphere(std::iter::empty()).is_none());
    }
}
