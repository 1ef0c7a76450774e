use super::*;
use crate::kinematics::forward;
use proptest::prelude::*;
use proptest::strategy::ValueTree;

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

/// Per-sensor orientation noise of 1°–5° in random directions.
fn noise_1_to_5_deg() -> impl Strategy<Value = [Vec3; 6]> {
    proptest::array::uniform6(rotvec(1f64.to_radians(), 5f64.to_radians()))
}

/// A noisy frame of a random pose through random mounts, and a start: the neutral pose
/// (cold) or the truth moved by up to 0.05 rad per variable (warm, as from the previous
/// frame).
#[allow(clippy::type_complexity)]
fn noisy_frame() -> impl Strategy<Value = (BodyModel, SegmentMap<Quat>, JointVariables)> {
    (
        anatomical(),
        rotvec(0.0, 3.1),
        mounts(),
        noise_1_to_5_deg(),
        proptest::array::uniform11(-0.05..0.05f64),
        any::<bool>(),
    )
        .prop_map(|(q, pelvis, mounts, noise, dq, cold)| {
            let m = model().with_mounts(mounts);
            let clean = sensors(&m, &so3::exp_quat(&pelvis), &q);
            let s = SegmentMap::from_fn(|g| clean[g] * so3::exp_quat(&noise[g.index()]));
            let mut start = q.to_array();
            for (v, d) in start.iter_mut().zip(dq) {
                *v += d;
            }
            let start = if cold {
                JointVariables::ZERO
            } else {
                JointVariables::from_array(&start)
            };
            (m, s, start)
        })
}

/// The quaternion solver's and the matrix reference's solutions of one frame.
fn both_solvers(
    m: &BodyModel,
    s: &SegmentMap<Quat>,
    start: &JointVariables,
) -> (JointSolution, JointSolution) {
    let config = IkConfig::default();
    let (new, _) = solve_joints(m, s, start, &config).unwrap();
    let old = reference::solve_joints(m, s, start, &config).unwrap();
    (new, old)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn the_quaternion_solver_agrees_with_the_matrix_reference((m, s, start) in noisy_frame()) {
        let (new, old) = both_solvers(&m, &s, &start);
        prop_assert!(variable_error(&new.joints, &old.joints) < 1e-9,
            "{:?} vs {:?}", new.joints, old.joints);
        for ((seg, a), (_, b)) in new.residual_rad.iter().zip(old.residual_rad.iter()) {
            prop_assert!((a - b).abs() < 1e-9, "{seg}: {a} vs {b}");
        }
        for side in Side::ALL {
            let (a, b) = (new.arms[side], old.arms[side]);
            prop_assert_eq!(a.converged, b.converged);
            prop_assert_eq!(a.elbow_straight, b.elbow_straight);
            prop_assert_eq!(a.shoulder_near_pi, b.shoulder_near_pi);
            // A step at the step tolerance can end one solver's iteration and not the
            // other's: rarely (the next test counts how rarely), and by one step.
            prop_assert!(a.iterations.abs_diff(b.iterations) <= 1, "{:?} vs {:?}", a, b);
        }
    }
}

#[test]
fn the_iteration_counts_are_the_references_in_all_but_a_tiny_fraction() {
    // A fixed sample (deterministic runner), so the count is reproducible.
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let frames = noisy_frame();
    let (mut arms, mut differ) = (0u32, 0u32);
    for _ in 0..2000 {
        let (m, s, start) = frames.new_tree(&mut runner).unwrap().current();
        let (new, old) = both_solvers(&m, &s, &start);
        for side in Side::ALL {
            arms += 1;
            differ += u32::from(new.arms[side].iterations != old.arms[side].iterations);
        }
    }
    assert!(differ * 200 <= arms, "{differ} of {arms} arms");
    eprintln!("iteration counts differ in {differ} of {arms} arms");
}

/// The matrix implementation the quaternion solver replaced, kept as the reference it must
/// agree with to rounding: `solve_joints` and `solve_arm_mat` as they were (3×3 matrices for
/// the inputs, the discrepancies `D_u = Sᵀ A_u`, `D_f = Eᵀ Sᵀ A_f`, `J_r⁻¹` formed).
mod reference {
    use super::*;
    use crate::types::Mat3;

    /// The old `solve_joints`: the joints and the residuals, flags and iterations.
    pub(super) fn solve_joints(
        model: &BodyModel,
        world_from_sensor: &SegmentMap<Quat>,
        initial: &JointVariables,
        config: &IkConfig,
    ) -> Result<JointSolution, IkError> {
        let initial = if initial.is_finite() {
            *initial
        } else {
            JointVariables::ZERO
        };
        let mut seg = [Mat3::identity(); Segment::COUNT];
        for s in Segment::ALL {
            let q = so3::validate_quat(
                world_from_sensor[s].quaternion(),
                config.quat_norm_tolerance,
            )
            .map_err(|_| IkError::InvalidOrientation { segment: s })?;
            let w = q * model.segment_from_sensor[s].inverse();
            seg[s.index()] = *w.to_rotation_matrix().matrix();
        }
        let world_from_pelvis = &seg[Segment::Pelvis.index()];
        let world_from_torso = &seg[Segment::Torso.index()];
        let waist = so3::log_mat(&(world_from_pelvis.transpose() * world_from_torso));
        let mut joints = JointVariables {
            waist,
            ..JointVariables::ZERO
        };
        let mut residual_rad = SegmentMap::splat(0.0);
        let mut arms = Sides::<ArmStatus>::default();
        let torso_from_world = world_from_torso.transpose();
        let cos_lin = math::cos(config.lin_below_rad);
        for side in Side::ALL {
            let a_u = torso_from_world * seg[side.upper_arm().index()];
            let a_f = torso_from_world * seg[side.forearm().index()];
            let sol = solve_arm_mat(
                &model.arms[side],
                &a_u,
                &a_f,
                &initial.shoulder[side],
                initial.elbow_rad[side],
                config,
                cos_lin,
            );
            joints.shoulder[side] = sol.shoulder;
            joints.elbow_rad[side] = sol.elbow_rad;
            residual_rad[side.upper_arm()] = sol.residual_rad[0];
            residual_rad[side.forearm()] = sol.residual_rad[1];
            arms[side] = sol.status;
        }
        Ok(JointSolution {
            joints,
            residual_rad,
            arms,
            iterations: arms.right.iterations + arms.left.iterations,
        })
    }

    fn residual(d: &Mat3, cos_lin: f64) -> (Vec3, bool) {
        let cos_theta = 0.5 * (d[(0, 0)] + d[(1, 1)] + d[(2, 2)] - 1.0);
        if cos_theta >= cos_lin {
            (so3::vee_skew(d), true)
        } else {
            (so3::log_mat(d), false)
        }
    }

    fn body_step(axis: &Vec3, e: &Mat3, r_u: &Vec3, r_f: &Vec3) -> (Vec3, f64) {
        let b1 = r_u + e * r_f;
        let b2 = axis.dot(r_f);
        let ab1 = axis.dot(&b1);
        let alpha = ab1 - b2;
        let xi = (b1 - axis * ab1) * 0.5 + axis * alpha;
        (xi, 2.0 * b2 - ab1)
    }

    fn residual_angle(r: &Vec3, is_lin: bool) -> f64 {
        let n = r.norm();
        if !is_lin {
            return n;
        }
        let n = if n > 1.0 { 1.0 } else { n };
        so3::angle_from_sin_cos(n, math::sqrt(1.0 - n * n))
    }

    enum Exit {
        Residual(Mat3, Mat3),
        Step([f64; 2]),
        Stopped,
    }

    fn discrepancies(s: &Mat3, e: &Mat3, a_u: &Mat3, a_f: &Mat3) -> (Mat3, Mat3) {
        let st = s.transpose();
        (st * a_u, e.transpose() * (st * a_f))
    }

    fn solve_arm_mat(
        arm: &ArmModel,
        a_u: &Mat3,
        a_f: &Mat3,
        initial_shoulder: &Vec3,
        initial_elbow_rad: f64,
        config: &IkConfig,
        cos_lin: f64,
    ) -> ArmSolution {
        let axis = arm.elbow_axis_in_upper_arm;
        let mut q_s = wrap_rotvec(*initial_shoulder);
        let mut q_e = wrap_angle(initial_elbow_rad);
        let mut best = (f64::INFINITY, q_s, q_e);
        let mut iterations: u16 = 0;
        let tol_r = config.residual_tolerance_rad;
        let exit = loop {
            let (s, jr_inv) = so3::exp_and_right_jacobian_inv(&q_s);
            let e = *so3::exp_unit_axis(&axis, q_e).matrix();
            let (d_u, d_f) = discrepancies(s.matrix(), &e, a_u, a_f);
            let (r_u, lin_u) = residual(&d_u, cos_lin);
            let (r_f, lin_f) = residual(&d_f, cos_lin);
            let cost = r_u.norm_squared() + r_f.norm_squared();
            if cost < best.0 {
                best = (cost, q_s, q_e);
            }
            if cost <= tol_r * tol_r {
                best = (cost, q_s, q_e);
                break Exit::Residual(d_u, d_f);
            }
            if iterations >= config.max_iterations {
                break Exit::Stopped;
            }
            let (xi, mut d_e) = body_step(&axis, &e, &r_u, &r_f);
            let mut d_s = jr_inv * xi;
            let step = math::sqrt(d_s.norm_squared() + d_e * d_e);
            if !step.is_finite() {
                break Exit::Stopped;
            }
            if step > config.max_step_rad {
                let k = config.max_step_rad / step;
                d_s *= k;
                d_e *= k;
            }
            let next_s = wrap_rotvec(q_s + d_s);
            let next_e = wrap_angle(q_e + d_e);
            iterations += 1;
            if d_s.amax().max(math::abs(d_e)) <= config.step_tolerance_rad {
                let post_u = r_u - xi;
                let post_f = r_f - (e.transpose() * xi + axis * d_e);
                best = (cost, next_s, next_e);
                break Exit::Step([
                    residual_angle(&post_u, lin_u),
                    residual_angle(&post_f, lin_f),
                ]);
            }
            q_s = next_s;
            q_e = next_e;
        };
        let (_, q_s, q_e) = best;
        let converged = !matches!(exit, Exit::Stopped);
        let [res_u, res_f] = match exit {
            Exit::Step(residuals) => residuals,
            Exit::Residual(d_u, d_f) => [so3::angle_mat(&d_u), so3::angle_mat(&d_f)],
            Exit::Stopped if best.0 == f64::INFINITY => [0.0, 0.0],
            Exit::Stopped => {
                let (s, _) = so3::exp_and_right_jacobian_inv(&q_s);
                let e = *so3::exp_unit_axis(&axis, q_e).matrix();
                let (d_u, d_f) = discrepancies(s.matrix(), &e, a_u, a_f);
                [so3::angle_mat(&d_u), so3::angle_mat(&d_f)]
            }
        };
        ArmSolution {
            shoulder: q_s,
            elbow_rad: q_e,
            residual_rad: [res_u, res_f],
            status: ArmStatus {
                iterations,
                converged,
                elbow_straight: math::abs(q_e) < config.elbow_straight_below_rad,
                shoulder_near_pi: q_s.norm() > PI - config.near_pi_margin_rad,
            },
        }
    }
}
