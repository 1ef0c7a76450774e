//! divan micro-benchmarks of the IK (`cargo bench -p ubk-core --bench ik`). The figures for the
//! README come from `ubk bench ik`, which also checks accuracy; these break the time down.

// A benchmark's fixed inputs are known good: a failure should stop it loudly.
#![allow(clippy::unwrap_used)]

use std::hint::black_box;
use ubk_core::ik::{IkConfig, IkSolver, solve_arm, solve_from, solve_waist};
use ubk_core::kinematics::{JointVariables, forward};
use ubk_core::model::{BodyModel, Segment, SegmentMap, Side, Sides};
use ubk_core::so3;
use ubk_core::types::{Quat, RotMat, Vec3};

fn main() {
    divan::main();
}

fn pose(t: f64) -> JointVariables {
    JointVariables {
        waist: Vec3::new(0.1 * t.sin(), 0.2, -0.1),
        shoulder: Sides {
            right: Vec3::new(-0.4, -0.7 + 0.2 * t.cos(), 0.3),
            left: Vec3::new(0.5, -0.3, -0.2 * t),
        },
        elbow_rad: Sides {
            right: 1.2 + 0.3 * t,
            left: 0.8,
        },
    }
}

fn setup() -> (BodyModel, SegmentMap<Quat>, SegmentMap<Quat>) {
    let model = BodyModel::from_height(1.75).unwrap();
    let pelvis = so3::exp_quat(&Vec3::new(0.02, -0.03, 0.5));
    // Two frames 10 ms apart on a smooth motion: the second is solved warm from the first.
    let a = forward(&model, &pelvis, &pose(0.0)).world_from_sensor(&model);
    let b = forward(&model, &pelvis, &pose(0.01)).world_from_sensor(&model);
    (model, a, b)
}

/// One full-body frame, warm-started from the previous frame's solution.
#[divan::bench]
fn frame_warm(bencher: divan::Bencher) {
    let (model, a, b) = setup();
    let mut solver = IkSolver::default();
    let start = solver.solve(&model, &a).unwrap().joints;
    bencher.bench_local(|| {
        solve_from(
            black_box(&model),
            black_box(&b),
            &start,
            &IkConfig::default(),
        )
        .unwrap()
    });
}

fn arm_inputs() -> (ubk_core::model::ArmModel, RotMat, RotMat) {
    let (model, _, b) = setup();
    let seg = |s: Segment| model.world_from_segment(s, &b[s]).to_rotation_matrix();
    let torso_from_world = seg(Segment::Torso).inverse();
    let side = Side::Right;
    (
        model.arms[side],
        torso_from_world * seg(side.upper_arm()),
        torso_from_world * seg(side.forearm()),
    )
}

/// One arm from the neutral pose.
#[divan::bench]
fn arm_cold(bencher: divan::Bencher) {
    let (arm, a_u, a_f) = arm_inputs();
    let config = IkConfig::default();
    bencher.bench_local(|| {
        solve_arm(
            &arm,
            black_box(&a_u),
            black_box(&a_f),
            &Vec3::zeros(),
            0.0,
            &config,
        )
    });
}

/// One arm from the previous frame's solution.
#[divan::bench]
fn arm_warm(bencher: divan::Bencher) {
    let (arm, a_u, a_f) = arm_inputs();
    let q = pose(0.0);
    let config = IkConfig::default();
    bencher.bench_local(|| {
        solve_arm(
            &arm,
            black_box(&a_u),
            black_box(&a_f),
            &q.shoulder.right,
            q.elbow_rad.right,
            &config,
        )
    });
}

/// The waist in closed form (eq. 12).
#[divan::bench]
fn waist(bencher: divan::Bencher) {
    let p = so3::exp_quat(&Vec3::new(0.1, 0.2, 0.3));
    let t = so3::exp_quat(&Vec3::new(0.3, -0.2, 0.9));
    bencher.bench_local(|| solve_waist(black_box(&p), black_box(&t)));
}

/// Forward kinematics of the whole body.
#[divan::bench]
fn forward_kinematics(bencher: divan::Bencher) {
    let (model, _, _) = setup();
    let q = pose(0.3);
    let pelvis = Quat::identity();
    bencher.bench_local(|| forward(black_box(&model), &pelvis, black_box(&q)));
}
