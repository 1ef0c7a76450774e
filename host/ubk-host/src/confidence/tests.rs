use super::*;
use crate::pipeline::{FrameSolver, SensorStates};
use ubk_core::kinematics::{JointVariables, forward};
use ubk_core::model::BodyModel;
use ubk_core::types::Quat;
use ubk_sim::rng::SimRng;

const NO: SegmentMap<bool> = SegmentMap([false; Segment::COUNT]);

/// A frame without residuals at the fusion's σ, with these flags.
fn flagged(
    gaps: &SegmentMap<bool>,
    mag: &SegmentMap<bool>,
    rest: &SegmentMap<bool>,
) -> FrameQuality {
    frame_quality(
        &SegmentMap::splat(0.0),
        gaps,
        mag,
        rest,
        FUSION_SIGMA_RAD,
        None,
    )
}

fn clean() -> FrameQuality {
    flagged(&NO, &NO, &NO)
}

fn all_in_range(q: &FrameQuality) -> bool {
    q.joints().iter().all(|j| {
        j.confidence.is_finite()
            && (0.0..=1.0).contains(&j.confidence)
            && j.sigma_rad.is_finite()
            && j.sigma_rad >= 0.0
    }) && q.arm_residual_rad.right.is_finite()
        && q.arm_residual_rad.left.is_finite()
}

#[test]
fn the_mapping_is_the_documented_one() {
    assert_eq!(JointConfidence::from_sigma(0.0).confidence, 1.0);
    let half = JointConfidence::from_sigma(REFERENCE_SIGMA_RAD);
    assert!((half.confidence - 0.5).abs() < 1e-12);
    let q = clean();
    // Three sensors of the fusion's σ: elbow √2 σ, shoulder √(5/3) σ, waist √2 σ per axis.
    let s = FUSION_SIGMA_RAD;
    assert!((q.elbow.right.sigma_rad - 2f64.sqrt() * s).abs() < 1e-12);
    assert!((q.shoulder.left.sigma_rad - (5.0f64 / 3.0).sqrt() * s).abs() < 1e-12);
    assert!((q.waist.sigma_rad - 2f64.sqrt() * s).abs() < 1e-12);
    assert!(q.min_confidence() > 0.9, "{q:?}");
}

#[test]
fn a_disturbed_sensor_lowers_only_the_joints_it_measures() {
    let mut mag = NO;
    mag[Segment::ForearmL] = true;
    let q = flagged(&NO, &mag, &NO);
    let c = clean();
    assert!(q.elbow.left.confidence < c.elbow.left.confidence);
    assert!(q.shoulder.left.confidence < c.shoulder.left.confidence);
    assert_eq!(q.elbow.right, c.elbow.right);
    assert_eq!(q.waist, c.waist);
}

#[test]
fn a_sensor_at_rest_raises_only_the_joints_it_measures_by_the_measured_factor() {
    let mut rest = NO;
    rest[Segment::UpperArmR] = true;
    let q = flagged(&NO, &NO, &rest);
    let c = clean();
    assert!(q.shoulder.right.confidence > c.shoulder.right.confidence);
    assert!(q.elbow.right.confidence > c.elbow.right.confidence);
    assert_eq!(q.elbow.left, c.elbow.left);
    assert_eq!(q.waist, c.waist);
    // The arm's sensors σ is the RMS over torso, upper arm and forearm.
    let s = FUSION_SIGMA_RAD;
    let arm = ((2.0 * s * s + (REST_FACTOR * s).powi(2)) / 3.0).sqrt();
    assert!((q.elbow.right.sigma_rad - 2f64.sqrt() * arm).abs() < 1e-15);
    // Every board at rest: every σ scaled by the factor.
    let all = flagged(&NO, &NO, &SegmentMap::splat(true));
    for (a, b) in all.joints().iter().zip(c.joints()) {
        assert!((a.sigma_rad - REST_FACTOR * b.sigma_rad).abs() < 1e-15);
    }
    // A residual larger than the sensors' σ still rules.
    let mut r = SegmentMap::splat(0.0);
    r[Segment::UpperArmR] = 0.2;
    r[Segment::ForearmR] = 0.2;
    let moving = frame_quality(&r, &NO, &NO, &NO, FUSION_SIGMA_RAD, None);
    let still = frame_quality(&r, &NO, &NO, &rest, FUSION_SIGMA_RAD, None);
    assert_eq!(moving.elbow.right, still.elbow.right);
}

#[test]
fn a_gap_makes_the_joint_unknown_unless_a_smoother_bridged_it() {
    let mut gaps = NO;
    gaps[Segment::Pelvis] = true;
    let q = flagged(&gaps, &NO, &NO);
    assert_eq!(q.waist, JointConfidence::UNKNOWN);
    assert_eq!(q.elbow.right, clean().elbow.right);
    let bridged = SmoothedRatios {
        waist: Some(4.0),
        ..SmoothedRatios::default()
    };
    let q = frame_quality(
        &SegmentMap::splat(0.0),
        &gaps,
        &NO,
        &NO,
        FUSION_SIGMA_RAD,
        Some(&bridged),
    );
    assert!(q.waist.confidence > 0.0 && q.waist.confidence < clean().waist.confidence);
    assert!((q.waist.sigma_rad - 2.0 * clean().waist.sigma_rad).abs() < 1e-12);
}

#[test]
fn a_growing_residual_lowers_the_arm_s_confidence() {
    let mut last = clean().elbow.right.confidence;
    for deg in [2.0, 5.0, 10.0, 30.0] {
        let mut r = SegmentMap::splat(0.0);
        r[Segment::UpperArmR] = f64::to_radians(deg);
        r[Segment::ForearmR] = f64::to_radians(deg);
        let q = frame_quality(&r, &NO, &NO, &NO, FUSION_SIGMA_RAD, None);
        assert!((q.arm_residual_rad.right - f64::to_radians(deg)).abs() < 1e-12);
        assert!(q.elbow.right.confidence < last, "{deg}°: {q:?}");
        last = q.elbow.right.confidence;
        assert_eq!(q.elbow.left, clean().elbow.left);
    }
}

#[test]
fn always_finite_and_in_range() {
    let mut rng = SimRng::new(7);
    let odd = [f64::NAN, f64::INFINITY, -1.0, 0.0, 1e300, 1e-300];
    for i in 0..2000 {
        let residual = SegmentMap::from_fn(|_| {
            if i % 3 == 0 {
                odd[(rng.next_u64() % odd.len() as u64) as usize]
            } else {
                rng.uniform() * 3.0
            }
        });
        let gaps = SegmentMap::from_fn(|_| rng.uniform() < 0.2);
        let mag = SegmentMap::from_fn(|_| rng.uniform() < 0.2);
        let rest = SegmentMap::from_fn(|_| rng.uniform() < 0.3);
        let noise = odd[i % odd.len()];
        let mut r =
            || Some(odd[(rng.next_u64() % odd.len() as u64) as usize]).filter(|_| i % 2 == 0);
        let ratios = SmoothedRatios {
            waist: r(),
            shoulder: Sides {
                right: r(),
                left: r(),
            },
            elbow: Sides {
                right: r(),
                left: r(),
            },
        };
        let q = frame_quality(&residual, &gaps, &mag, &rest, noise, Some(&ratios));
        assert!(all_in_range(&q), "{q:?}");
    }
    assert!(all_in_range(&FrameQuality::default()));
}

/// Solves frames with white orientation noise `sigma` (rad per axis) on every sensor.
fn solved(sigma: f64, n: usize) -> Vec<crate::pipeline::BodyFrame> {
    let model = BodyModel::default();
    let mut solver = FrameSolver::new(model);
    let mut rng = SimRng::new(3);
    (0..n)
        .map(|k| {
            let t = k as f64 / 100.0;
            let mut q = JointVariables::ZERO;
            q.shoulder.right = Vec3::new(-0.4, -0.7 + 0.5 * t.cos(), 0.3 * t.sin());
            q.shoulder.left = Vec3::new(0.5, -0.3, -0.6 * (0.5 * t).sin());
            q.elbow_rad.right = 1.2 + 0.8 * (1.7 * t).sin();
            q.elbow_rad.left = 0.8;
            let sensors = forward(&model, &Quat::identity(), &q)
                .world_from_sensor(&model)
                .map(|_, w| w * so3::exp_quat(&rng.normal3(sigma)));
            solver.solve(t, &sensors, SensorStates::default())
        })
        .collect()
}

#[test]
fn the_arm_residual_measures_the_sensors_white_noise() {
    // The module docs' claim: E[(r_u² + r_f²)/2] = σ² under white noise of σ per axis.
    for deg in [1.0, 4.0] {
        let sigma = f64::to_radians(deg);
        let frames = solved(sigma, 2000);
        for side in Side::ALL {
            let ms = frames
                .iter()
                .map(|f| f.quality.arm_residual_rad[side].powi(2))
                .sum::<f64>()
                / frames.len() as f64;
            let ratio = ms.sqrt() / sigma;
            assert!((0.9..1.1).contains(&ratio), "{deg}° {side:?}: {ratio}");
        }
    }
}

#[test]
fn solved_frames_carry_their_confidence_and_a_bad_sensor_lowers_it() {
    let quiet = solved(f64::to_radians(0.5), 50);
    let noisy = solved(f64::to_radians(8.0), 50);
    let mean = |f: &[crate::pipeline::BodyFrame]| {
        f.iter()
            .map(|f| f.quality.elbow.right.confidence)
            .sum::<f64>()
            / f.len() as f64
    };
    assert!(mean(&quiet) > 0.9);
    assert!(
        mean(&noisy) < 0.5 * mean(&quiet),
        "{} {}",
        mean(&noisy),
        mean(&quiet)
    );
    // The waist has no residual: the IK explains it exactly, so only the noise level counts.
    assert_eq!(quiet[10].quality.waist, noisy[10].quality.waist);
}

#[test]
fn a_refused_solve_is_unknown() {
    let model = BodyModel::default();
    let mut solver = FrameSolver::new(model);
    let mut sensors = SegmentMap::splat(Quat::identity());
    sensors[Segment::ForearmL] =
        Quat::new_unchecked(nalgebra::Quaternion::new(f64::NAN, 0.0, 0.0, 0.0));
    let f = solver.solve(0.0, &sensors, SensorStates::default());
    assert_eq!(f.quality, FrameQuality::default());
    assert!(all_in_range(&f.quality));
}
