use super::*;
use crate::pipeline::FrameSolver;
use ubk_core::model::{SegmentMap, Sides};
use ubk_core::so3;
use ubk_core::types::Quat;
use ubk_sim::rng::SimRng;

pub(super) const RATE_HZ: f64 = 100.0;

pub(super) fn model() -> BodyModel {
    let mounts = SegmentMap::from_fn(|s| {
        let i = s.index() as f64;
        so3::exp_quat(&Vec3::new(0.3 * i - 0.7, 0.5 - 0.2 * i, 0.9 * (i - 2.5)))
    });
    BodyModel::from_height(1.75).unwrap().with_mounts(mounts)
}

/// A smooth motion of every joint; `over_pi` swings the right shoulder through |q_s| = π.
pub(super) fn truth(t: f64, over_pi: bool) -> JointVariables {
    let right = if over_pi {
        // About a fixed axis, from 2.6 to 3.6 rad and back: the IK's |q_s| ≤ π coordinates
        // flip to the other side of the ball twice per cycle.
        Vec3::new(0.3, -0.9, 0.3).normalize() * (3.1 + 0.5 * (1.1 * t).sin())
    } else {
        Vec3::new(-0.4, -0.7 + 0.5 * (0.8 * t).cos(), 0.3 * (1.3 * t).sin())
    };
    JointVariables {
        waist: Vec3::new(
            0.1 * t.sin(),
            0.15 * (0.6 * t).sin(),
            -0.1 + 0.1 * (0.4 * t).cos(),
        ),
        shoulder: Sides {
            right,
            left: Vec3::new(0.5 + 0.2 * (0.9 * t).sin(), -0.3, -0.6 * (0.5 * t).sin()),
        },
        elbow_rad: Sides {
            right: 1.2 + 0.8 * (1.7 * t).sin(),
            left: 0.8 - 0.4 * (1.1 * t).cos(),
        },
    }
}

/// Solves `n` frames of the motion with white orientation noise `sigma` (rad per axis) on
/// every sensor; the truth alongside.
pub(super) fn take(
    n: usize,
    sigma: f64,
    over_pi: bool,
    seed: u64,
) -> (Vec<BodyFrame>, Vec<JointVariables>) {
    let model = model();
    let mut rng = SimRng::new(seed);
    let mut solver = FrameSolver::new(model);
    let no = crate::pipeline::SensorStates::default();
    let mut frames = Vec::with_capacity(n);
    let mut truths = Vec::with_capacity(n);
    for k in 0..n {
        let t = k as f64 / RATE_HZ;
        let q = truth(t, over_pi);
        let pelvis = so3::exp_quat(&Vec3::new(0.02, -0.03, 0.5 + 0.1 * t));
        let clean = forward(&model, &pelvis, &q).world_from_sensor(&model);
        let sensors: SegmentMap<Quat> = clean.map(|_, w| {
            if sigma > 0.0 {
                w * so3::exp_quat(&rng.normal3(sigma))
            } else {
                w
            }
        });
        frames.push(solver.solve(t, &sensors, no));
        truths.push(q);
    }
    (frames, truths)
}

/// RMS of the angle between solved and true joint rotations over a block (rad): the waist,
/// a shoulder, or an elbow's angle.
fn rms_deg(frames: &[BodyFrame], truths: &[JointVariables], joint: usize) -> f64 {
    let mut s = 0.0;
    for (f, t) in frames.iter().zip(truths) {
        let angle = |a: &Vec3, b: &Vec3| so3::exp_quat(a).angle_to(&so3::exp_quat(b));
        let e = match joint {
            0 => angle(&f.joints.waist, &t.waist),
            1 => angle(&f.joints.shoulder.right, &t.shoulder.right),
            2 => (f.joints.elbow_rad.right - t.elbow_rad.right).abs(),
            3 => angle(&f.joints.shoulder.left, &t.shoulder.left),
            _ => (f.joints.elbow_rad.left - t.elbow_rad.left).abs(),
        };
        s += e * e;
    }
    (s / frames.len().max(1) as f64).sqrt().to_degrees()
}

#[test]
fn noise_free_frames_come_back_as_solved() {
    let (frames, _) = take(600, 0.0, false, 1);
    let (smoothed, report) = smooth_frames(&frames, &model(), &SmootherConfig::default());
    assert_eq!(report.frames_smoothed, frames.len());
    for (a, b) in frames.iter().zip(&smoothed) {
        let (x, y) = (a.joints.to_array(), b.joints.to_array());
        let worst = x
            .iter()
            .zip(y)
            .fold(0.0_f64, |m, (x, y)| m.max((x - y).abs()));
        assert!(worst < 1e-5, "t {}: {worst} rad", a.t_secs);
        assert!((a.pose.wrist_in_world_m.right - b.pose.wrist_in_world_m.right).norm() < 1e-5);
        assert_eq!(a.t_secs, b.t_secs);
        assert_eq!(a.residual_rad, b.residual_rad);
    }
}

#[test]
fn the_noise_is_measured_from_the_take_within_ten_percent() {
    for (deg, seed) in [(1.0, 2u64), (3.0, 3)] {
        let sigma = f64::to_radians(deg);
        let (frames, _) = take(3000, sigma, false, seed);
        let (_, report) = smooth_frames(&frames, &model(), &SmootherConfig::default());
        for (name, s) in BLOCK_NAMES.iter().zip(report.sigma_rad) {
            let s = s.unwrap();
            assert!(
                (s / sigma - 1.0).abs() < 0.1,
                "{deg}°, {name}: {}°",
                s.to_degrees()
            );
        }
    }
}

#[test]
fn two_degrees_of_white_noise_lose_more_than_a_third() {
    let (frames, truths) = take(3000, 2f64.to_radians(), false, 4);
    let (smoothed, _) = smooth_frames(&frames, &model(), &SmootherConfig::default());
    for joint in 0..5 {
        let (raw, s) = (
            rms_deg(&frames, &truths, joint),
            rms_deg(&smoothed, &truths, joint),
        );
        assert!(
            s < raw * 2.0 / 3.0,
            "joint {joint}: per-frame {raw:.2}° smoothed {s:.2}°"
        );
    }
}

#[test]
fn a_shoulder_through_pi_is_smoothed_on_one_branch() {
    let (frames, truths) = take(2000, 1f64.to_radians(), true, 5);
    // The per-frame coordinates do jump (the case this test is about).
    let jumps = frames
        .windows(2)
        .filter(|w| (w[1].joints.shoulder.right - w[0].joints.shoulder.right).norm() > 1.0)
        .count();
    assert!(jumps > 2, "{jumps}");
    let (smoothed, _) = smooth_frames(&frames, &model(), &SmootherConfig::default());
    let (raw, s) = (rms_deg(&frames, &truths, 1), rms_deg(&smoothed, &truths, 1));
    assert!(s < raw, "per-frame {raw:.2}° smoothed {s:.2}°");
    for f in &smoothed {
        assert!(f.joints.shoulder.right.norm() <= std::f64::consts::PI + 1e-9);
    }
}

#[test]
fn gaps_and_refused_frames_are_bridged_and_keep_their_flags() {
    let (mut frames, truths) = take(600, 1f64.to_radians(), false, 6);
    // A 50 ms gap on the left forearm, and a refused solve (the previous joints repeated,
    // no residual) of the whole frame.
    for f in &mut frames[200..205] {
        f.gaps[Segment::ForearmL] = true;
        f.joints.elbow_rad.left += 0.5; // what a held, stale reading would give
    }
    let held = frames[299];
    frames[300] = BodyFrame {
        t_secs: frames[300].t_secs,
        residual_rad: SegmentMap::splat(0.0),
        refused: true,
        ..held
    };
    let (smoothed, _) = smooth_frames(&frames, &model(), &SmootherConfig::default());
    for k in 200..205 {
        assert!(smoothed[k].gaps[Segment::ForearmL]);
        // Bridged by the prior from the noisy frames on each side (the stale readings are
        // 29° off): within a few per-frame errors.
        let e = (smoothed[k].joints.elbow_rad.left - truths[k].elbow_rad.left).abs();
        assert!(e < 4f64.to_radians(), "{k}: {}°", e.to_degrees());
    }
    let e = (smoothed[300].joints.elbow_rad.right - truths[300].elbow_rad.right).abs();
    assert!(e < 2f64.to_radians(), "{}°", e.to_degrees());
    assert!(smoothed[300].refused);
}

#[test]
fn a_perfectly_still_take_is_measured_not_taken_for_refused_solves() {
    // Identical joints frame after frame with zero residuals: a still subject measured
    // without noise. Only the solver's own flag says a solve was refused, so every frame
    // here measures the body (the smoother measures σ from them) and nothing moves.
    let (frames, _) = take(1, 0.0, false, 9);
    let still: Vec<BodyFrame> = (0..400)
        .map(|k| BodyFrame {
            t_secs: k as f64 / 100.0,
            residual_rad: SegmentMap::splat(0.0),
            ..frames[0]
        })
        .collect();
    let (smoothed, report) = smooth_frames(&still, &model(), &SmootherConfig::default());
    assert!(report.sigma_rad.iter().all(Option::is_some), "{report:?}");
    for (a, b) in smoothed.iter().zip(&still) {
        for (x, y) in a.joints.to_array().iter().zip(b.joints.to_array()) {
            assert!((x - y).abs() < 1e-9);
        }
        assert!(!a.refused);
    }
}

#[test]
fn empty_and_tiny_takes_are_returned_as_they_are() {
    for n in 0..3 {
        let (frames, _) = take(n, 1f64.to_radians(), false, 7);
        let (smoothed, report) = smooth_frames(&frames, &model(), &SmootherConfig::default());
        assert_eq!(smoothed.len(), n);
        assert!(smoothed.iter().all(|f| f.joints.is_finite()));
        if n < 3 {
            assert_eq!(report.sigma_rad, [None; 4]);
            assert_eq!(smoothed, frames);
        }
    }
}

#[test]
fn windows_join_without_seams() {
    let (frames, _) = take(3000, 2f64.to_radians(), false, 8);
    let (whole, _) = smooth_windowed(&frames, &model(), &SmootherConfig::default(), 3000);
    let (windowed, _) = smooth_windowed(&frames, &model(), &SmootherConfig::default(), 700);
    for (a, b) in whole.iter().zip(&windowed) {
        let (x, y) = (a.joints.to_array(), b.joints.to_array());
        let d = x
            .iter()
            .zip(y)
            .fold(0.0_f64, |m, (x, y)| m.max((x - y).abs()));
        assert!(d < 1e-9, "t {}: {d}", a.t_secs);
    }
}

#[test]
fn the_smoother_s_covariance_reaches_the_confidence() {
    let (mut frames, _) = take(1000, 2f64.to_radians(), false, 11);
    for f in &mut frames[500..510] {
        f.gaps[Segment::UpperArmL] = true;
    }
    let (smoothed, report) = smooth_frames(&frames, &model(), &SmootherConfig::default());
    let k = 300;
    // The same frame alone, at the noise the take showed.
    let noise = report
        .sigma_rad
        .iter()
        .flatten()
        .copied()
        .fold(0.0, f64::max);
    let f = &frames[k];
    let alone = crate::confidence::quality_of(f, noise, None);
    for (a, b) in [
        (alone.elbow.right, smoothed[k].quality.elbow.right),
        (alone.shoulder.left, smoothed[k].quality.shoulder.left),
        (alone.waist, smoothed[k].quality.waist),
    ] {
        // Fused with its neighbours, a frame is known better than alone.
        assert!(b.sigma_rad < 0.8 * a.sigma_rad, "{a:?} {b:?}");
        assert!(b.confidence > a.confidence);
    }
    // Inside the bridged gap: less sure than around it, but not unknown (alone, it is).
    let inside = smoothed[505].quality.elbow.left;
    assert!(
        inside.confidence > 0.0 && inside.confidence < smoothed[480].quality.elbow.left.confidence
    );
    for f in &smoothed {
        for j in f.quality.joints() {
            assert!(j.confidence.is_finite() && (0.0..=1.0).contains(&j.confidence));
            assert!(j.sigma_rad.is_finite());
        }
    }
}
