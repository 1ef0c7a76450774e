use super::*;
use crate::smooth::tests::{RATE_HZ, model, take};
use ubk_core::kinematics::JointVariables;
use ubk_core::model::SegmentMap;
use ubk_core::so3;

fn run(smoother: &mut LiveSmoother, frames: &[BodyFrame]) -> Vec<BodyFrame> {
    frames.iter().filter_map(|f| smoother.push(*f)).collect()
}

/// RMS over the take (after the first second) of the elbow and shoulder errors, degrees.
fn rms_deg(out: &[BodyFrame], truths: &[JointVariables], lag: usize) -> (f64, f64) {
    let (mut e, mut s, mut n) = (0.0, 0.0, 0.0);
    for (k, f) in out.iter().enumerate().skip(RATE_HZ as usize) {
        let t = &truths[k];
        debug_assert!(lag < out.len());
        for side in Side::ALL {
            e += (f.joints.elbow_rad[side] - t.elbow_rad[side]).powi(2);
            s += so3::exp_quat(&f.joints.shoulder[side])
                .angle_to(&so3::exp_quat(&t.shoulder[side]))
                .powi(2);
            n += 1.0;
        }
    }
    ((e / n).sqrt().to_degrees(), (s / n).sqrt().to_degrees())
}

#[test]
fn on_two_degrees_of_white_noise_the_error_is_lower_and_the_latency_is_the_lag() {
    let (frames, truths) = take(3000, 2f64.to_radians(), false, 21);
    let per_frame = rms_deg(&frames, &truths, 0);
    for lag in [0, 3, 10] {
        let mut s = LiveSmoother::new(lag, RATE_HZ, model());
        let out = run(&mut s, &frames);
        assert_eq!(out.len(), frames.len() - lag);
        // Frame k out is frame k in (its time), `lag` frames later.
        for (a, b) in out.iter().zip(&frames) {
            assert_eq!(a.t_secs, b.t_secs);
        }
        assert!((s.added_latency_secs() - lag as f64 / RATE_HZ).abs() < 1e-12);
        let smoothed = rms_deg(&out, &truths, lag);
        // The causal filter gains less than the fixed lag; both gain.
        let gain = if lag == 0 { 0.85 } else { 0.7 };
        assert!(
            smoothed.0 < gain * per_frame.0 && smoothed.1 < gain * per_frame.1,
            "lag {lag}: {smoothed:?} vs per-frame {per_frame:?}"
        );
        let sigma = s.sigma_rad();
        for s in sigma {
            let s = s.unwrap().to_degrees();
            assert!((1.6..2.4).contains(&s), "σ {s}°");
        }
    }
}

#[test]
fn on_a_noise_free_ramp_the_lag_is_bounded() {
    // The per-frame solution is exact: the smoothed one follows it within 0.05° once σ is
    // measured (noise-free: σ at its floor, the filter trusts the measurements).
    let (frames, _) = take(600, 0.0, false, 1);
    for lag in [0, 5] {
        let mut s = LiveSmoother::new(lag, RATE_HZ, model());
        let out = run(&mut s, &frames);
        for (a, b) in out.iter().zip(&frames).skip(RATE_HZ as usize) {
            for side in Side::ALL {
                let d = (a.joints.elbow_rad[side] - b.joints.elbow_rad[side]).abs();
                assert!(d.to_degrees() < 0.05, "lag {lag} t {}: {d}", a.t_secs);
            }
        }
    }
}

#[test]
fn a_long_gap_a_seek_or_a_new_model_start_afresh() {
    let (frames, _) = take(1200, 2f64.to_radians(), false, 4);
    // Frames 400..460 are missing (0.6 s, beyond the bridge); then the joints jump by 0.5
    // rad (as after a calibration): the first frames after it must not be pulled back.
    let mut input: Vec<BodyFrame> = frames[..400].to_vec();
    for f in &frames[460..] {
        let mut f = *f;
        f.joints.elbow_rad.right += 0.5;
        input.push(f);
    }
    let mut s = LiveSmoother::new(2, RATE_HZ, model());
    let out = run(&mut s, &input);
    let first_after = &out[400];
    let d = (first_after.joints.elbow_rad.right - input[400].joints.elbow_rad.right).abs();
    assert!(d < 0.1, "{d}");
    // A seek back: time runs backwards, the smoother restarts (no NaN, follows again).
    let mut s = LiveSmoother::new(2, RATE_HZ, model());
    let mut seek: Vec<BodyFrame> = frames[..600].to_vec();
    seek.extend_from_slice(&frames[100..300]);
    let out = run(&mut s, &seek);
    let d = (out[602].joints.elbow_rad.left - seek[602].joints.elbow_rad.left).abs();
    assert!(d < 0.1, "{d}");
    // A new model restarts every block.
    let mut s = LiveSmoother::new(0, RATE_HZ, model());
    run(&mut s, &frames[..300]);
    s.set_model(&BodyModel::default());
    let mut jumped = frames[300];
    jumped.joints.elbow_rad.left += 0.5;
    let out = s.push(jumped).unwrap();
    // Unsmoothed (no σ for the new segment's first frame is needed: it starts from it).
    assert!((out.joints.elbow_rad.left - jumped.joints.elbow_rad.left).abs() < 1e-9);
}

#[test]
fn gaps_keep_their_flags_and_the_confidence_drops_inside() {
    let (mut frames, _) = take(800, 2f64.to_radians(), false, 9);
    for f in &mut frames[500..510] {
        f.gaps[Segment::ForearmR] = true;
    }
    let mut s = LiveSmoother::new(4, RATE_HZ, model());
    let out = run(&mut s, &frames);
    assert!(out[505].gaps[Segment::ForearmR]);
    let inside = out[505].quality.elbow.right.confidence;
    assert!(inside > 0.0 && inside < out[450].quality.elbow.right.confidence);
}

#[test]
fn never_nan() {
    let (mut frames, _) = take(600, 3f64.to_radians(), true, 2);
    for (k, f) in frames.iter_mut().enumerate() {
        match k % 97 {
            3 => f.joints.elbow_rad.left = f64::NAN,
            5 => f.t_secs = f64::NAN,
            7 => f.joints.shoulder.right = Vec3::new(f64::INFINITY, 0.0, 0.0),
            11 => f.t_secs -= 10.0,
            _ => {}
        }
    }
    let mut s = LiveSmoother::new(6, RATE_HZ, model());
    for f in run(&mut s, &frames) {
        // What comes out is either the input (a non-finite input stays as it was) or
        // finite smoothed joints.
        let q = f.joints.to_array();
        let input = frames
            .iter()
            .find(|g| g.t_secs.to_bits() == f.t_secs.to_bits());
        if let Some(g) = input
            && g.joints.is_finite()
        {
            assert!(q.iter().all(|v| v.is_finite()), "{f:?}");
        }
        for j in f.quality.joints() {
            assert!(j.confidence.is_finite() && j.sigma_rad.is_finite());
        }
    }
}

#[test]
fn a_perfectly_still_stream_is_measured_and_a_refused_solve_is_not() {
    // Identical joints frame after frame with zero residuals: a still subject measured
    // without noise. Only the solver's flag marks a refused solve, so the blocks measure
    // σ from these frames (a guess from repeated joints took them all for refused).
    let (frames, _) = take(1, 0.0, false, 9);
    let still: Vec<BodyFrame> = (0..600)
        .map(|k| BodyFrame {
            t_secs: k as f64 / RATE_HZ,
            residual_rad: SegmentMap::splat(0.0),
            ..frames[0]
        })
        .collect();
    let mut s = LiveSmoother::new(3, RATE_HZ, model());
    let out = run(&mut s, &still);
    assert!(
        s.sigma_rad().iter().all(Option::is_some),
        "{:?}",
        s.sigma_rad()
    );
    for (a, b) in out.iter().zip(&still) {
        for (x, y) in a.joints.to_array().iter().zip(b.joints.to_array()) {
            assert!((x - y).abs() < 1e-9);
        }
    }
    // The same stream with every frame flagged refused measures nothing.
    let refused: Vec<BodyFrame> = still
        .iter()
        .map(|f| BodyFrame {
            refused: true,
            ..*f
        })
        .collect();
    let mut r = LiveSmoother::new(3, RATE_HZ, model());
    run(&mut r, &refused);
    assert!(
        r.sigma_rad().iter().all(Option::is_none),
        "{:?}",
        r.sigma_rad()
    );
}
