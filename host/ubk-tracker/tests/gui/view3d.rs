//! The 3D view's zoom through the window, headless (egui_kittest): wheel notches over the
//! view never take the camera into the body, a notch glides over several frames, and once
//! it has the window asks for no more frames.
#![allow(clippy::unwrap_used)] // test helpers: a failure should stop the test

use egui_kittest::Harness;
use ubk_tracker::app::{RunOptions, TrackerApp};
use ubk_tracker::settings::Settings;
use ubk_tracker::test_pose::TestPose;
use ubk_tracker::zoom::{BODY_CLEARANCE_M, BoundingSphere, bounding_sphere};

type H = Harness<'static, Option<TrackerApp>>;

/// The tracker showing the arms-crossed pose (no source: nothing but input asks for frames).
fn harness() -> H {
    let options = RunOptions {
        test_pose: Some(TestPose::ArmsCrossed),
        ..Default::default()
    };
    let mut h = Harness::builder()
        .with_size(egui::vec2(1280.0, 800.0))
        .with_step_dt(1.0 / 60.0)
        .build_ui_state(
            move |ui, app: &mut Option<TrackerApp>| {
                if app.is_none() {
                    *app = Some(
                        TrackerApp::new(ui.ctx(), Settings::default(), options.clone()).unwrap(),
                    );
                }
                if let Some(a) = app {
                    a.show(ui);
                }
            },
            None,
        );
    h.step();
    h.step();
    h
}

fn app(h: &H) -> &TrackerApp {
    h.state().as_ref().unwrap()
}

fn body(h: &H) -> BoundingSphere {
    let a = app(h);
    let model = *a.model();
    let g = ubk_tracker::scene::build_scene(&a.latest().copied().unwrap(), &model, -0.9);
    bounding_sphere(g.vertices.iter().map(|v| v.pos_in_world_m)).unwrap()
}

fn notch(h: &H) {
    h.event(egui::Event::MouseWheel {
        unit: egui::MouseWheelUnit::Line,
        delta: egui::vec2(0.0, 1.0),
        phase: egui::TouchPhase::Move,
        source: egui::MouseWheelSource::Wheel,
        modifiers: egui::Modifiers::NONE,
    });
}

/// Steps until nothing asks for a frame (at most `max` frames); returns the distances seen.
fn settle(h: &mut H, max: usize) -> Vec<f32> {
    let mut seen = Vec::new();
    for _ in 0..max {
        h.step();
        seen.push(app(h).settings.camera.distance_m);
        if !h.ctx.has_requested_repaint() {
            break;
        }
    }
    seen
}

#[test]
fn wheel_notches_over_the_view_never_enter_the_body_and_then_go_quiet() {
    let mut h = harness();
    let centre = app(&h).view_rect().unwrap().center();
    h.hover_at(centre);
    settle(&mut h, 10);
    let body = body(&h);
    let start = app(&h).settings.camera.distance_m;

    // One notch glides: several frames of decreasing distance, then quiet.
    notch(&h);
    let glide = settle(&mut h, 120);
    assert!(!h.ctx.has_requested_repaint(), "still asking for frames");
    let moved: Vec<_> = glide.windows(2).filter(|w| w[1] < w[0]).collect();
    assert!(
        moved.len() >= 4,
        "one notch in {} frames: {glide:?}",
        moved.len()
    );
    let first_step = start - glide[0];
    let total = start - glide.last().unwrap();
    assert!(
        total > 0.0 && first_step < 0.5 * total,
        "{start} → {glide:?}"
    );

    // The six notches, then many more: never inside the body's sphere.
    let mut closest = f32::INFINITY;
    for _ in 0..60 {
        notch(&h);
        for _ in 0..3 {
            h.step();
            let eye = app(&h).settings.camera.eye_in_world();
            closest = closest.min(eye.distance(body.centre_in_world));
        }
    }
    for d in settle(&mut h, 600) {
        assert!(d.is_finite());
    }
    let eye = app(&h).settings.camera.eye_in_world();
    closest = closest.min(eye.distance(body.centre_in_world));
    assert!(
        closest >= body.radius_m + BODY_CLEARANCE_M - 1e-3,
        "the eye came {closest} m from the centre of a body {} m in radius",
        body.radius_m
    );
    assert!(
        app(&h).settings.camera.distance_m < start,
        "zoomed in at all"
    );
    assert!(!h.ctx.has_requested_repaint(), "idle after the zoom");
}
