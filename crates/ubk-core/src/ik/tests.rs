use super::*;
use crate::kinematics::forward;
use proptest::prelude::*;

fn model() -> BodyModel {
    BodyModel::from_height(1.75).unwrap()
}

fn unit(v: Vec3) -> Vec3 {
    let n = v.norm();
    if n > 1e-6 { v / n } else { Vec3::x() }
}

/// A rotation vector of length in `[lo, hi)` with a random direction.
fn rotvec(lo: f64, hi: f64) -> impl Strategy<Value = Vec3> {
    (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64, lo..hi)
        .prop_map(|(x, y, z, t)| unit(Vec3::new(x, y, z)) * t)
}

/// Joint variables in anatomical ranges, away from the coordinate singularity at |q_s| = π:
/// waist up to 40°, shoulders up to 130° from neutral, elbows 5°–150° of flexion.
fn anatomical() -> impl Strategy<Value = JointVariables> {
    (
        rotvec(0.0, 0.7),
        rotvec(0.0, 2.3),
        rotvec(0.0, 2.3),
        0.09..2.6f64,
        0.09..2.6f64,
    )
        .prop_map(|(w, sr, sl, er, el)| JointVariables {
            waist: w,
            shoulder: Sides {
                right: sr,
                left: sl,
            },
            elbow_rad: Sides {
                right: er,
                left: el,
            },
        })
}

fn mounts() -> impl Strategy<Value = SegmentMap<Quat>> {
    proptest::array::uniform6(rotvec(0.0, 3.1))
        .prop_map(|a| SegmentMap(a.map(|w| so3::exp_quat(&w))))
}

fn sensors(m: &BodyModel, pelvis: &Quat, q: &JointVariables) -> SegmentMap<Quat> {
    forward(m, pelvis, q).world_from_sensor(m)
}

/// Joint error: the angle between estimated and true shoulder/waist rotations (so that
/// equivalent rotation vectors count as equal) and the elbow angle difference.
fn joint_error(a: &JointVariables, b: &JointVariables) -> f64 {
    let rot = |x: &Vec3, y: &Vec3| so3::exp_quat(x).angle_to(&so3::exp_quat(y));
    let mut e = rot(&a.waist, &b.waist);
    for side in Side::ALL {
        e = e.max(rot(&a.shoulder[side], &b.shoulder[side]));
        e = e.max((a.elbow_rad[side] - b.elbow_rad[side]).abs());
    }
    e
}

/// Largest element-wise difference of the variables themselves.
fn variable_error(a: &JointVariables, b: &JointVariables) -> f64 {
    a.to_array()
        .iter()
        .zip(b.to_array())
        .fold(0.0, |m, (x, y)| m.max((x - y).abs()))
}

#[test]
fn neutral_pose_is_solved_in_zero_iterations() {
    let m = model();
    let s = sensors(&m, &Quat::identity(), &JointVariables::ZERO);
    let sol = IkSolver::default().solve(&m, &s).unwrap();
    assert_eq!(sol.iterations, 0);
    assert!(sol.converged());
    assert!(sol.arms.right.elbow_straight, "a straight elbow is flagged");
    assert!(variable_error(&sol.joints, &JointVariables::ZERO) < 1e-15);
}

#[test]
fn garbage_orientations_are_typed_errors() {
    let m = model();
    let mut s = sensors(&m, &Quat::identity(), &JointVariables::ZERO);
    s[Segment::ForearmL] = Quat::new_unchecked(nalgebra::Quaternion::new(f64::NAN, 0.0, 0.0, 0.0));
    let err = IkSolver::default().solve(&m, &s).unwrap_err();
    assert_eq!(
        err,
        IkError::InvalidOrientation {
            segment: Segment::ForearmL
        }
    );
    s[Segment::ForearmL] = Quat::new_unchecked(nalgebra::Quaternion::new(1.5, 0.0, 0.0, 0.0));
    assert!(IkSolver::default().solve(&m, &s).is_err());
    s[Segment::ForearmL] = Quat::identity();
    let mut bad = m;
    bad.arms.right.elbow_axis_in_upper_arm = Vec3::zeros();
    assert!(matches!(
        IkSolver::default().solve(&bad, &s),
        Err(IkError::InvalidModel(ModelError::AxisNotUnit {
            side: Side::Right
        }))
    ));
}

#[test]
fn wrist_matches_forward_kinematics() {
    let m = model();
    let q = JointVariables {
        waist: Vec3::new(0.1, 0.2, -0.3),
        shoulder: Sides {
            right: Vec3::new(0.5, -0.8, 0.2),
            left: Vec3::new(-0.4, 0.3, 1.0),
        },
        elbow_rad: Sides {
            right: 1.2,
            left: 0.4,
        },
    };
    let pelvis = so3::exp_quat(&Vec3::new(0.05, -0.02, 2.0));
    let pose = forward(&m, &pelvis, &q);
    let sol = IkSolver::default()
        .solve(&m, &pose.world_from_sensor(&m))
        .unwrap();
    for side in Side::ALL {
        assert!((sol.wrist_in_world_m[side] - pose.wrist_in_world_m[side]).norm() < 1e-9);
    }
}

#[test]
fn the_wrist_is_the_arm_chain_of_forward_kinematics_bit_for_bit() {
    // One implementation of the arm's forward kinematics: the IK's wrist is
    // `kinematics::arm_pose` from the measured pelvis and torso and the solved joints.
    let m = model();
    let q = JointVariables {
        waist: Vec3::new(-0.2, 0.1, 0.4),
        shoulder: Sides {
            right: Vec3::new(0.7, -1.1, 0.3),
            left: Vec3::new(-0.2, 0.9, -0.5),
        },
        elbow_rad: Sides {
            right: 0.3,
            left: 2.1,
        },
    };
    let s = sensors(&m, &so3::exp_quat(&Vec3::new(0.1, 0.3, -1.0)), &q);
    let sol = IkSolver::default().solve(&m, &s).unwrap();
    let measured = |seg: Segment| {
        let q = so3::validate_quat(s[seg].quaternion(), 1e-6).unwrap();
        m.world_from_segment(seg, &q)
    };
    let waist_in_world = measured(Segment::Pelvis) * m.waist_in_pelvis_m;
    for side in Side::ALL {
        let arm = crate::kinematics::arm_pose(
            &m,
            side,
            &waist_in_world,
            &measured(Segment::Torso),
            &sol.joints.shoulder[side],
            sol.joints.elbow_rad[side],
        );
        assert_eq!(sol.wrist_in_world_m[side], arm.wrist_in_world_m);
    }
}

#[test]
fn half_turn_shoulder_does_not_nan_and_is_flagged() {
    let m = model();
    for t in [PI - 1e-9, PI - 1e-4, PI, PI - 0.05] {
        let q = JointVariables {
            shoulder: Sides {
                right: Vec3::new(0.0, 0.0, t),
                left: unit(Vec3::new(1.0, 1.0, 0.2)) * t,
            },
            elbow_rad: Sides {
                right: 0.0,
                left: 1e-9,
            },
            ..JointVariables::ZERO
        };
        let s = sensors(&m, &Quat::identity(), &q);
        for start in [JointVariables::ZERO, q] {
            let sol = solve_from(&m, &s, &start, &IkConfig::default()).unwrap();
            assert!(sol.joints.is_finite());
            assert!(sol.arms.right.shoulder_near_pi && sol.arms.left.shoulder_near_pi);
            assert!(joint_error(&sol.joints, &q) < 1e-6, "{t}: {:?}", sol.joints);
        }
    }
}

#[test]
fn iteration_cap_returns_the_best_iterate_flagged() {
    let m = model();
    let q = JointVariables {
        shoulder: Sides {
            right: Vec3::new(0.3, 1.9, 0.1),
            left: Vec3::new(-1.0, 0.5, 0.4),
        },
        elbow_rad: Sides {
            right: 2.0,
            left: 1.5,
        },
        ..JointVariables::ZERO
    };
    let s = sensors(&m, &Quat::identity(), &q);
    let config = IkConfig {
        max_iterations: 1,
        ..IkConfig::default()
    };
    let sol = solve_from(&m, &s, &JointVariables::ZERO, &config).unwrap();
    assert!(!sol.converged() && sol.flagged());
    assert!(sol.joints.is_finite());
    assert!(sol.residual_rad[Segment::UpperArmR] > 0.0);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn recovers_random_poses_cold(q in anatomical(), pelvis in rotvec(0.0, 3.1), mounts in mounts()) {
        let m = model().with_mounts(mounts);
        let pelvis = so3::exp_quat(&pelvis);
        let s = sensors(&m, &pelvis, &q);
        let sol = solve_from(&m, &s, &JointVariables::ZERO, &IkConfig::default()).unwrap();
        prop_assert!(sol.converged(), "{:?}", sol.arms);
        prop_assert!(variable_error(&sol.joints, &q) < 1e-6, "{:?} vs {:?}", sol.joints, q);
        for (_, r) in sol.residual_rad.iter() {
            prop_assert!(*r < 1e-6f64.to_radians());
        }
    }

    #[test]
    fn recovers_random_poses_warm(q in anatomical(), dq in proptest::array::uniform11(-0.05..0.05f64)) {
        // Warm start from a neighbouring pose, as from the previous frame.
        let m = model();
        let s = sensors(&m, &Quat::identity(), &q);
        let mut start = q.to_array();
        for (v, d) in start.iter_mut().zip(dq) {
            *v += d;
        }
        let mut solver = IkSolver::default();
        solver.set_warm_start(JointVariables::from_array(&start));
        let sol = solver.solve(&m, &s).unwrap();
        prop_assert!(sol.converged());
        prop_assert!(variable_error(&sol.joints, &q) < 1e-6);
        prop_assert!(sol.arms.right.iterations <= 6 && sol.arms.left.iterations <= 6,
            "{:?}", sol.arms);
    }

    #[test]
    fn noise_error_stays_inside_the_derived_bound(
        q in anatomical(),
        noise in proptest::array::uniform6(rotvec(0.0, 1.0)),
    ) {
        // Each sensor is rotated by a random error of angle ≤ ε. Per arm the stacked residual
        // at the true pose is then |n| ≤ 2√2 ε (each of the two rows takes its own sensor's
        // error and the torso's), and the least-squares estimate moves by at most
        // ‖J'⁺‖ |n| = |n| / √λ_min(J'ᵀJ') = |n| / √((3 − √5)/2) = 1.618 |n| in the shoulder's
        // body rotation and the elbow angle (module docs), i.e. ≤ 4.58 ε, to first order.
        // The waist takes both its sensors' errors: ≤ 2ε. We allow 10% for second order.
        let eps = 1f64.to_radians();
        let m = model();
        let truth = sensors(&m, &Quat::identity(), &q);
        let noisy = SegmentMap::from_fn(|s| truth[s] * so3::exp_quat(&(noise[s.index()] * eps)));
        let sol = solve_from(&m, &noisy, &q, &IkConfig::default()).unwrap();
        let bound = 1.618 * 2.0 * 2f64.sqrt() * eps * 1.1;
        for side in Side::ALL {
            let err_s = so3::exp_quat(&sol.joints.shoulder[side])
                .angle_to(&so3::exp_quat(&q.shoulder[side]));
            let err_e = (sol.joints.elbow_rad[side] - q.elbow_rad[side]).abs();
            prop_assert!(err_s <= bound, "shoulder {err_s} > {bound}");
            prop_assert!(err_e <= bound, "elbow {err_e} > {bound}");
        }
        // The reported residuals are those of the returned joint variables.
        let pose = forward(&m, &noisy[Segment::Pelvis], &sol.joints);
        for side in Side::ALL {
            for seg in [side.upper_arm(), side.forearm()] {
                let measured = m.world_from_segment(seg, &noisy[seg]);
                let actual = pose.world_from_segment[seg].angle_to(&measured);
                prop_assert!((actual - sol.residual_rad[seg]).abs() < 1e-6f64.to_radians(),
                    "{seg}: reported {} actual {actual}", sol.residual_rad[seg]);
            }
        }
        let err_w = so3::exp_quat(&sol.joints.waist).angle_to(&so3::exp_quat(&q.waist));
        prop_assert!(err_w <= 2.0 * eps * 1.1);
    }

    #[test]
    fn arm_jacobian_agrees_with_finite_differences(q_s in rotvec(0.0, 2.8), q_e in -2.5..2.5f64) {
        let axis = -Vec3::y();
        let j = arm_jacobian(&axis, &q_s, q_e);
        let f = |qs: &Vec3, qe: f64| {
            let u = so3::exp(qs);
            (u, u * so3::exp(&(axis * qe)))
        };
        let (u0, f0) = f(&q_s, q_e);
        let h = 1e-6;
        for col in 0..4 {
            let mut dq = [0.0; 4];
            dq[col] = h;
            let (up, fp) = f(&(q_s + Vec3::new(dq[0], dq[1], dq[2])), q_e + dq[3]);
            let (um, fm) = f(&(q_s - Vec3::new(dq[0], dq[1], dq[2])), q_e - dq[3]);
            let du = (so3::minus(&up, &u0) - so3::minus(&um, &u0)) / (2.0 * h);
            let df = (so3::minus(&fp, &f0) - so3::minus(&fm, &f0)) / (2.0 * h);
            for r in 0..3 {
                prop_assert!((du[r] - j[(r, col)]).abs() < 1e-7);
                prop_assert!((df[r] - j[(r + 3, col)]).abs() < 1e-7);
            }
        }
    }

    #[test]
    fn closed_form_step_is_the_pseudo_inverse_step(
        q_s in rotvec(0.0, 2.8), q_e in -2.5..2.5f64,
        r in proptest::array::uniform6(-0.1..0.1f64),
    ) {
        // One step of the solver from (q_s, q_e) with a residual r equals J⁺ r from an SVD.
        let axis = -Vec3::y();
        let j = arm_jacobian(&axis, &q_s, q_e);
        let r6 = nalgebra::Vector6::from_row_slice(&r);
        let pinv = j.pseudo_inverse(1e-12).unwrap();
        let expected = pinv * r6;
        let e = so3::exp(&(axis * q_e));
        let (r_u, r_f) = (Vec3::new(r[0], r[1], r[2]), Vec3::new(r[3], r[4], r[5]));
        let (d_s, d_e) = least_squares_step(&axis, e.matrix(), &so3::right_jacobian_inv(&q_s), &r_u, &r_f);
        for k in 0..3 {
            prop_assert!((d_s[k] - expected[k]).abs() < 1e-9 * (1.0 + expected[k].abs()));
        }
        prop_assert!((d_e - expected[3]).abs() < 1e-9);
    }

    #[test]
    fn garbage_quaternions_give_errors_never_nan(
        vals in proptest::array::uniform4(prop_oneof![-2.0..2.0f64, Just(f64::NAN), Just(f64::INFINITY)]),
        which in 0usize..6,
    ) {
        let m = model();
        let mut s = sensors(&m, &Quat::identity(), &JointVariables::ZERO);
        s.0[which] = Quat::new_unchecked(nalgebra::Quaternion::new(vals[0], vals[1], vals[2], vals[3]));
        match IkSolver::default().solve(&m, &s) {
            Ok(sol) => prop_assert!(sol.joints.is_finite() && sol.wrist_in_world_m.right.iter().all(|v| v.is_finite())),
            Err(e) => prop_assert_eq!(e, IkError::InvalidOrientation { segment: Segment::ALL[which] }),
        }
    }
}

/// Sensor readings of random poses near `q` with noise on every sensor (so the residuals are
/// not zero and the arms iterate), through random mounts.
fn noisy_sensors(m: &BodyModel, q: &JointVariables, noise: &[Vec3; 6]) -> SegmentMap<Quat> {
    let clean = sensors(m, &so3::exp_quat(&Vec3::new(0.1, -0.2, 0.7)), q);
    SegmentMap::from_fn(|s| clean[s] * so3::exp_quat(&noise[s.index()]))
}

#[test]
fn a_checked_model_is_refused_as_solve_refuses_it() {
    let mut m = model();
    m.arms.left.elbow_axis_in_upper_arm = Vec3::new(0.0, 2.0, 0.0);
    let e = CheckedModel::new(&m).unwrap_err();
    let s = sensors(&model(), &Quat::identity(), &JointVariables::ZERO);
    assert_eq!(IkSolver::default().solve(&m, &s).unwrap_err(), e);
    assert!(matches!(e, IkError::InvalidModel(_)));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    #[test]
    fn solve_checked_is_solve_bit_for_bit_over_a_take(
        q in anatomical(),
        mounts in mounts(),
        noise in proptest::array::uniform6(rotvec(0.0, 0.05)),
        dq in proptest::array::uniform11(-0.03..0.03f64),
    ) {
        // Frames moving along `dq`, so the warm start (and its extrapolation) is exercised.
        let m = model().with_mounts(mounts);
        let checked = CheckedModel::new(&m).unwrap();
        let mut plain = IkSolver::default();
        let mut fast = IkSolver::default();
        for k in 0..6 {
            let mut a = q.to_array();
            for (x, d) in a.iter_mut().zip(dq) {
                *x += d * k as f64;
            }
            let s = noisy_sensors(&m, &JointVariables::from_array(&a), &noise);
            let expected = plain.solve(&m, &s).unwrap();
            let got = fast.solve_checked(&checked, &s).unwrap();
            prop_assert_eq!(got.joints, expected.joints);
            prop_assert_eq!(got.residual_rad, expected.residual_rad);
            prop_assert_eq!(got.arms, expected.arms);
            prop_assert_eq!(got.iterations, expected.iterations);
        }
    }

    #[test]
    fn a_capped_or_converged_arm_reports_the_residual_of_the_iterate_it_returns(
        q in anatomical(),
        noise in proptest::array::uniform6(rotvec(0.0, 0.05)),
        cap in 0u16..4,
        side in prop_oneof![Just(Side::Right), Just(Side::Left)],
    ) {
        // Without a last short step the residuals are exact angles at the returned iterate
        // (the best one evaluated, which may be an earlier one when the cap stops the
        // iteration): recomputed here from the returned variables.
        let m = model();
        let s = noisy_sensors(&m, &q, &noise);
        let config = IkConfig { max_iterations: cap, step_tolerance_rad: 0.0, ..IkConfig::default() };
        let sol = solve_from(&m, &s, &JointVariables::ZERO, &config).unwrap();
        let torso = m.world_from_segment(Segment::Torso, &s[Segment::Torso]);
        let seg = |g: Segment| torso.inverse() * m.world_from_segment(g, &s[g]);
        let upper = so3::exp_quat(&sol.joints.shoulder[side]);
        let fore = upper * kinematics::elbow_rotation(&m, side, sol.joints.elbow_rad[side]);
        let expected = [upper.angle_to(&seg(side.upper_arm())), fore.angle_to(&seg(side.forearm()))];
        let got = [sol.residual_rad[side.upper_arm()], sol.residual_rad[side.forearm()]];
        for (g, e) in got.iter().zip(expected) {
            prop_assert!((g - e).abs() < 1e-9, "{got:?} vs {expected:?}");
        }
    }
}
