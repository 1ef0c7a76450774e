//! Tests of the exports meant for other programs (OpenSim's `.mot` and `.sto`, the CSV),
//! read back with a parser we did not write (the `csv` crate) or with ubk's `.sto` reader.

use super::opensim::*;
use super::*;
use crate::sto::{UpAxis, read_sto};
use core::f64::consts::FRAC_PI_2;
use ubk_core::kinematics::JointVariables;
use ubk_core::model::{SegmentMap, Sides};
use ubk_core::so3;
use ubk_core::types::Quat;
use ubk_sim::motion::{Motion, MotionScript, shoulder_from_angles};

const DT: f64 = 0.005;

fn model() -> BodyModel {
    BodyModel::from_height(1.75).unwrap()
}

/// A frame at `t_secs` of `joints` with the pelvis at `world_from_pelvis`.
fn frame_of(t_secs: f64, world_from_pelvis: &Quat, joints: &JointVariables) -> BodyFrame {
    BodyFrame::exact(t_secs, &model(), world_from_pelvis, joints)
}

/// Every 20 ms of `script`'s ground truth, as solved frames.
fn script_frames(script: MotionScript) -> Vec<BodyFrame> {
    let motion = Motion::new(script);
    let n = (motion.duration_secs() / 0.02) as usize;
    (0..n)
        .map(|k| {
            let t = k as f64 * 0.02;
            let pose = motion.pose_at(t);
            frame_of(t, &pose.world_from_pelvis, &pose.joints)
        })
        .collect()
}

/// The simulator's scripts: the paper's five and two random ones.
fn scripts() -> Vec<MotionScript> {
    let mut s = MotionScript::PAPER.to_vec();
    s.push(MotionScript::Random { seed: 1 });
    s.push(MotionScript::Random { seed: 7 });
    s
}

/// The angle between two rotations, radians, well-conditioned near zero (an `acos` of the
/// trace would not resolve below ~1e-8): `|a − b| = 2 sin(θ/4)` for the nearer sign.
fn angle_between(a: &Quat, b: &Quat) -> f64 {
    let d = (a.coords - b.coords)
        .norm()
        .min((a.coords + b.coords).norm());
    4.0 * (d / 2.0).min(1.0).asin()
}

fn about(axis: Vec3, angle_rad: f64) -> Quat {
    Quat::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle_rad)
}

/// The model's bodies rebuilt from its coordinates (radians, [`RAJAGOPAL_COORDINATES`]
/// order) through its joints as `Rajagopal_2015.osim` defines them: CustomJoints as
/// body-fixed rotations about their SpatialTransform axes in order, PinJoints about the Z
/// axis of their offset frames. In [`Segment`] order: pelvis, torso, humerus_r, radius_r,
/// humerus_l, radius_l.
fn rebuild_bodies(q: &[f64; 16]) -> SegmentMap<Quat> {
    let (x, y, z) = (Vec3::x(), Vec3::y(), Vec3::z());
    let zxy = |axes: [Vec3; 3], a: &[f64]| {
        about(axes[0], a[0]) * about(axes[1], a[1]) * about(axes[2], a[2])
    };
    let pelvis = zxy([z, x, y], &q[0..3]);
    let torso = pelvis * zxy([z, x, y], &q[3..6]);
    let arm = |side: Side, q: &[f64]| {
        let axes = match side {
            Side::Right => [z, x, y],
            Side::Left => [z, -x, -y],
        };
        let humerus = torso * zxy(axes, &q[0..3]);
        let a = body_fixed_xyz(mirrored_for(side, ELBOW_OFFSET_XYZ_RAD));
        let b = body_fixed_xyz(mirrored_for(side, RADIOULNAR_OFFSET_XYZ_RAD));
        let ulna = humerus * a * about(z, q[3]) * a.inverse();
        let radius = ulna * b * about(z, q[4]) * b.inverse();
        (humerus, radius)
    };
    let (hr, rr) = arm(Side::Right, &q[6..11]);
    let (hl, rl) = arm(Side::Left, &q[11..16]);
    SegmentMap([pelvis, torso, hr, rr, hl, rl])
}

#[test]
fn the_model_axes_are_the_ones_of_the_model_file() {
    // INTEROP-FORMATS §2.3: the elbow axis in the humerus, the radioulnar axis in the ulna.
    let right = elbow_axis_in_humerus(Side::Right);
    assert!(
        (right - Vec3::new(0.226, 0.022, 0.974)).norm() < 2e-3,
        "{right}"
    );
    let left = elbow_axis_in_humerus(Side::Left);
    assert!(
        (left - Vec3::new(-0.226, -0.022, 0.974)).norm() < 2e-3,
        "{left}"
    );
    let b = body_fixed_xyz(RADIOULNAR_OFFSET_XYZ_RAD) * Vec3::z();
    assert!((b - Vec3::new(0.056, 0.998, 0.002)).norm() < 2e-3, "{b}");
    // Ground from world: X = x, Y = z (up), Z = −y.
    let m = ground_from_world();
    assert!((m * Vec3::x() - Vec3::x()).norm() < 1e-15);
    assert!((m * Vec3::z() - Vec3::y()).norm() < 1e-15);
    assert!((m * Vec3::y() + Vec3::z()).norm() < 1e-15);
}

#[test]
fn zxy_decomposition_recomposes_also_at_the_gimbal_lock() {
    let compose = |[a, b, c]: [f64; 3]| {
        (about(Vec3::z(), a) * about(Vec3::x(), b) * about(Vec3::y(), c)).to_rotation_matrix()
    };
    for angles in [
        [0.3, -0.4, 1.1],
        [2.9, 0.2, -3.0],
        [0.5, core::f64::consts::FRAC_PI_2, 0.2],
        [-1.0, -core::f64::consts::FRAC_PI_2, 0.7],
    ] {
        let r = compose(angles);
        // At the lock the third angle is the one given.
        let back = euler_zxy_rad(r.matrix(), angles[2]);
        let err = (compose(back).matrix() - r.matrix()).norm();
        assert!(err < 1e-12, "{angles:?} -> {back:?}: {err}");
    }
}

/// What the residual check gathers over every script (every 20 ms).
struct Residuals {
    /// Per body, (RMS, max) of the angle between the body rebuilt from the exported
    /// coordinates and ubk's segment orientation, radians.
    body: SegmentMap<(f64, f64)>,
    /// Per forearm, (RMS, max) of what the closed form alone (the shoulder exact, pro_sup 0,
    /// elbow_flex the best twist) leaves on the radius: the old export's residual.
    closed_form: Sides<(f64, f64)>,
    /// The largest amount by which an arm's weighted cost (humerus² + radius²) exceeds the
    /// closed form's, rad² (the fit must never be worse).
    worst_excess_rad2: f64,
    /// The exported pro_sup's range over every row, radians.
    pro_sup_range_rad: [f64; 2],
    /// Rows where an arm's fit did not run.
    unfitted: usize,
    /// Per forearm, (RMS, max) of the radius residual when the fit keeps the humerus exact
    /// (weights 10⁶ : 1), radians: the other end of the trade-off.
    humerus_exact: Sides<(f64, f64)>,
}

fn rms_max(sum_sq: f64, max: f64, n: usize) -> (f64, f64) {
    ((sum_sq / n as f64).sqrt(), max)
}

fn residuals() -> Residuals {
    let mut sum_sq = SegmentMap::splat(0.0);
    let mut max = SegmentMap::splat(0.0_f64);
    let mut closed = Sides::from_fn(|_| (0.0, 0.0_f64));
    let mut exact = Sides::from_fn(|_| (0.0, 0.0_f64));
    let mut n = 0usize;
    let mut worst_excess_rad2 = f64::NEG_INFINITY;
    let mut pro_sup_range_rad = [f64::INFINITY, f64::NEG_INFINITY];
    let mut unfitted = 0;
    for script in scripts() {
        let mut previous = None;
        for f in script_frames(script) {
            let fit = rajagopal_fit_rad(&f.pose.world_from_segment, previous.as_ref());
            let q = fit.coordinates_rad;
            previous = Some(q);
            let rebuilt = rebuild_bodies(&q);
            let target = f.pose.world_from_segment.map(|_, w| ground_from_body(&w));
            let mut e = SegmentMap::splat(0.0);
            for s in Segment::ALL {
                e[s] = angle_between(&rebuilt[s], &target[s]);
                sum_sq[s] += e[s] * e[s];
                max[s] = max[s].max(e[s]);
            }
            for side in Side::ALL {
                unfitted += usize::from(!fit.arm_fitted[side]);
                let (torso, humerus, radius) = (
                    target[Segment::Torso],
                    target[side.upper_arm()],
                    target[side.forearm()],
                );
                let start = closed_form_arm_rad(side, &torso, &humerus, &radius, 0.0);
                let (_, closed_radius) = arm_bodies(side, &torso, &start);
                let c = angle_between(&closed_radius, &radius);
                closed[side] = (closed[side].0 + c * c, closed[side].1.max(c));
                let cost = HUMERUS_WEIGHT * e[side.upper_arm()].powi(2)
                    + RADIUS_WEIGHT * e[side.forearm()].powi(2);
                worst_excess_rad2 = worst_excess_rad2.max(cost - RADIUS_WEIGHT * c * c);
                let p = q[if side == Side::Right { 10 } else { 15 }];
                pro_sup_range_rad = [pro_sup_range_rad[0].min(p), pro_sup_range_rad[1].max(p)];
                let stiff = fit_arm_weighted(side, &torso, &humerus, &radius, start, [1e6, 1.0]);
                let (_, r) = arm_bodies(side, &torso, &stiff.coordinates_rad);
                let x = angle_between(&r, &radius);
                exact[side] = (exact[side].0 + x * x, exact[side].1.max(x));
            }
            n += 1;
        }
    }
    Residuals {
        body: SegmentMap::from_fn(|s| rms_max(sum_sq[s], max[s], n)),
        closed_form: closed.map(|_, (ss, m)| rms_max(ss, m, n)),
        worst_excess_rad2,
        pro_sup_range_rad,
        unfitted,
        humerus_exact: exact.map(|_, (ss, m)| rms_max(ss, m, n)),
    }
}

#[test]
fn the_coordinates_rebuild_every_body_through_the_model_joints() {
    let r = residuals();
    for s in Segment::ALL {
        let (rms, max) = r.body[s];
        eprintln!(
            "residual {:<12} RMS {:.2}° ({rms:.1e} rad), max {:.2}° ({max:.1e} rad)",
            s.name(),
            rms.to_degrees(),
            max.to_degrees()
        );
    }
    for side in Side::ALL {
        let ((c_rms, c_max), (x_rms, x_max)) = (r.closed_form[side], r.humerus_exact[side]);
        eprintln!(
            "{:<10}: closed form (humerus exact, pro_sup 0) RMS {:.2}°, max {:.2}°; \
             fit with the humerus kept exact RMS {:.2}°, max {:.2}°",
            side.forearm().name(),
            c_rms.to_degrees(),
            c_max.to_degrees(),
            x_rms.to_degrees(),
            x_max.to_degrees()
        );
    }
    let [lo, hi] = r.pro_sup_range_rad;
    eprintln!(
        "pro_sup exported: {:.2}° … {:.2}°; arms not fitted: {}; fit's cost minus the closed \
         form's: at most {:e} rad²",
        lo.to_degrees(),
        hi.to_degrees(),
        r.unfitted,
        r.worst_excess_rad2
    );
    // The pelvis and torso rebuild exactly.
    for s in [Segment::Pelvis, Segment::Torso] {
        assert!(r.body[s].1 < 1e-9, "{s}: {:?}", r.body[s]);
    }
    // The arms: the old export (the humerus exact, the radius up to 24.6° off, RMS 10–12°)
    // fails these. The fit shares what the model's elbow axis cannot follow between the
    // humerus and the radius.
    for side in Side::ALL {
        for s in [side.upper_arm(), side.forearm()] {
            let (rms, max) = r.body[s];
            assert!(rms < 4.5f64.to_radians(), "{s}: {:?}", r.body[s]);
            assert!(max < 8f64.to_radians(), "{s}: {:?}", r.body[s]);
        }
        // The closed form is what the old export wrote: 13° of axis mismatch at work.
        assert!(
            r.closed_form[side].1 > 20f64.to_radians(),
            "{:?}",
            r.closed_form
        );
    }
    // Never worse than the closed form, pro_sup within the model's range, every arm fitted.
    assert!(r.worst_excess_rad2 < 1e-12, "{}", r.worst_excess_rad2);
    assert!(
        lo >= PRO_SUP_RANGE_RAD[0] && hi <= PRO_SUP_RANGE_RAD[1],
        "{lo} {hi}"
    );
    assert_eq!(r.unfitted, 0);
}

#[test]
fn the_left_shoulder_keeps_its_rotation_at_the_gimbal_lock() {
    // Both arms straight out to the side (arm_add = −90°, the Z-X-Y lock), elbows straight:
    // the model can take the pose exactly, and arm_rot keeps the previous row's value on
    // both sides alike.
    let mut j = JointVariables::ZERO;
    for side in Side::ALL {
        j.shoulder[side] = shoulder_from_angles(side, 0.0, 90f64.to_radians(), 0.0);
    }
    let f = frame_of(0.0, &Quat::identity(), &j);
    let mut previous = [0.0; 16];
    previous[8] = 0.3;
    previous[13] = 0.3;
    let q = rajagopal_coordinates_rad(&f.pose.world_from_segment, Some(&previous));
    assert!(
        (q[7] + FRAC_PI_2).abs() < 1e-6 && (q[12] + FRAC_PI_2).abs() < 1e-6,
        "{q:?}"
    );
    assert!((q[8] - 0.3).abs() < 1e-6, "arm_rot_r {q:?}");
    assert!((q[13] - 0.3).abs() < 1e-6, "arm_rot_l {q:?}");
    let rebuilt = rebuild_bodies(&q);
    for s in Segment::ALL {
        let e = angle_between(
            &rebuilt[s],
            &ground_from_body(&f.pose.world_from_segment[s]),
        );
        assert!(e < 1e-6, "{s}: {e}");
    }
}

#[test]
fn exporting_a_minute_at_200_hz_is_fast() {
    let motion = Motion::new(MotionScript::Random { seed: 5 });
    let frames: Vec<BodyFrame> = (0..12_000)
        .map(|k| {
            let t = k as f64 * DT;
            let pose = motion.pose_at(t % motion.duration_secs());
            frame_of(t, &pose.world_from_pelvis, &pose.joints)
        })
        .collect();
    let started = std::time::Instant::now();
    let mut out = Vec::new();
    write_mot(&mut out, &frames, &mut |_| {}).unwrap();
    let secs = started.elapsed().as_secs_f64();
    eprintln!("60 s at 200 Hz (12 000 rows) to .mot: {secs:.3} s");
    let mut evaluations = 0;
    for f in &frames {
        let w = f.pose.world_from_segment.map(|_, q| ground_from_body(&q));
        for side in Side::ALL {
            let (t, h, r) = (w[Segment::Torso], w[side.upper_arm()], w[side.forearm()]);
            let start = closed_form_arm_rad(side, &t, &h, &r, 0.0);
            evaluations += fit_arm(side, &t, &h, &r, start).evaluations;
        }
    }
    let per_arm = evaluations as f64 / (2.0 * frames.len() as f64);
    eprintln!("residual evaluations per arm and row: {per_arm:.1}");
    // The work is what the timing cannot show on a loaded machine: about 13 evaluations.
    assert!(per_arm < 16.0, "{per_arm}");
    // About 1 s with this test build among the other tests on two cores; the bound is
    // twice the 2 s allowed, so that a loaded machine does not fail it, while a fit gone
    // slow does (the work bound below is the exact check).
    assert!(secs < 4.0, "{secs}");
}

#[test]
fn the_coordinates_mean_what_the_model_names_them_on_both_sides() {
    let deg = |d: f64| d.to_radians();
    let q_of = |joints: &JointVariables| {
        let f = frame_of(0.0, &Quat::identity(), joints);
        rajagopal_coordinates_rad(&f.pose.world_from_segment, None).map(f64::to_degrees)
    };
    let col = |name: &str| {
        RAJAGOPAL_COORDINATES
            .iter()
            .position(|c| *c == name)
            .unwrap()
    };
    // Neutral: every coordinate zero.
    assert!(q_of(&JointVariables::ZERO).iter().all(|v| v.abs() < 1e-9));
    // Both arms 40° forward, elbows 60° flexed.
    let mut j = JointVariables::ZERO;
    for side in Side::ALL {
        j.shoulder[side] = shoulder_from_angles(side, deg(40.0), 0.0, 0.0);
        j.elbow_rad[side] = deg(60.0);
    }
    let q = q_of(&j);
    for s in ["r", "l"] {
        let c = |n: &str| q[col(&format!("{n}_{s}"))];
        // The fit turns the humerus a little to share the elbow axis's mismatch.
        assert!((c("arm_flex") - 40.0).abs() < 3.0, "{s}: {q:?}");
        assert!(
            c("arm_add").abs() < 6.0 && c("arm_rot").abs() < 6.0,
            "{q:?}"
        );
        // The model's elbow axis is tilted: the fitted angles are close, not equal.
        assert!((c("elbow_flex") - 60.0).abs() < 3.0, "{s}: {q:?}");
        assert!((0.0..=90.0).contains(&c("pro_sup")), "{s}: {q:?}");
    }
    // 30° out, elbows straight: a pose the model takes exactly, which the fit leaves as
    // the closed form found it.
    for side in Side::ALL {
        j.shoulder[side] = shoulder_from_angles(side, 0.0, deg(30.0), 0.0);
        j.elbow_rad[side] = 0.0;
    }
    let q = q_of(&j);
    // Abduction is negative adduction, on both sides alike.
    assert!((q[col("arm_add_r")] + 30.0).abs() < 1e-6, "{q:?}");
    assert!((q[col("arm_add_l")] + 30.0).abs() < 1e-6, "{q:?}");
    // The trunk bent 25° forward is lumbar flexion, negative extension.
    let mut j = JointVariables::ZERO;
    j.waist = Vec3::new(0.0, deg(25.0), 0.0);
    let q = q_of(&j);
    assert!((q[col("lumbar_extension")] + 25.0).abs() < 1e-6, "{q:?}");
    // The subject turned 30° to the left (about up) is pelvis_rotation +30°.
    let f = frame_of(0.0, &about(Vec3::z(), deg(30.0)), &JointVariables::ZERO);
    let q = rajagopal_coordinates_rad(&f.pose.world_from_segment, None).map(f64::to_degrees);
    assert!((q[col("pelvis_rotation")] - 30.0).abs() < 1e-6, "{q:?}");
    assert!(q[col("pelvis_tilt")].abs() < 1e-6 && q[col("lumbar_rotation")].abs() < 1e-6);
}

#[test]
fn a_heading_through_180_degrees_stays_continuous() {
    let frames: Vec<BodyFrame> = (0..200)
        .map(|k| {
            let heading = (150.0 + 0.5 * k as f64).to_radians();
            frame_of(
                k as f64 * DT,
                &about(Vec3::z(), heading),
                &JointVariables::ZERO,
            )
        })
        .collect();
    let (header, rows) = mot_table(&frames);
    let c = header.iter().position(|h| h == "pelvis_rotation").unwrap();
    let values: Vec<f64> = rows.iter().map(|r| r[c].parse().unwrap()).collect();
    for (k, w) in values.windows(2).enumerate() {
        assert!((w[1] - w[0] - 0.5).abs() < 1e-3, "row {k}: {w:?}");
    }
    assert!((values[199] - 249.5).abs() < 1e-3, "{}", values[199]);
}

/// The header and rows of a `.mot` (`write_mot`), read with the `csv` crate.
fn mot_table(frames: &[BodyFrame]) -> (Vec<String>, Vec<::csv::StringRecord>) {
    let mut out = Vec::new();
    write_mot(&mut out, frames, &mut |_| {}).unwrap();
    let text = String::from_utf8(out).unwrap();
    let (head, body) = text.split_once("endheader\n").unwrap();
    let key = |k: &str| -> usize {
        head.lines()
            .find_map(|l| l.strip_prefix(k))
            .unwrap()
            .parse()
            .unwrap()
    };
    assert!(head.contains("\ninDegrees=yes\n"), "{head}");
    let mut reader = ::csv::ReaderBuilder::new()
        .delimiter(b'\t')
        .from_reader(body.as_bytes());
    let header: Vec<String> = reader.headers().unwrap().iter().map(String::from).collect();
    let rows: Vec<::csv::StringRecord> = reader.records().map(Result::unwrap).collect();
    assert_eq!(header.len(), key("nColumns="));
    assert_eq!(rows.len(), key("nRows="));
    (header, rows)
}

#[test]
fn the_mot_has_time_and_the_sixteen_coordinates_in_degrees() {
    let frames = script_frames(MotionScript::ArmsOverHead);
    let (header, rows) = mot_table(&frames);
    let mut expected = vec!["time".to_string()];
    expected.extend(RAJAGOPAL_COORDINATES.iter().map(|c| c.to_string()));
    expected.push("valid".to_string());
    expected.extend(Segment::ALL.iter().map(|s| format!("valid_{}", s.name())));
    assert_eq!(header, expected);
    assert_eq!(rows.len(), frames.len());
    let mut previous = None;
    for (r, f) in rows.iter().zip(&frames) {
        let q = rajagopal_coordinates_rad(&f.pose.world_from_segment, previous.as_ref());
        previous = Some(q);
        assert!((r[0].parse::<f64>().unwrap() - f.t_secs).abs() < 1e-6);
        for (cell, v) in r.iter().skip(1).zip(q) {
            assert!((cell.parse::<f64>().unwrap() - v.to_degrees()).abs() < 1e-4);
        }
        assert_eq!(&r[17], if f.any_gap() { "0" } else { "1" });
    }
}

#[test]
fn the_mot_writes_nan_past_the_hold_limit_for_what_depends_on_the_held_segment() {
    let mut frames: Vec<BodyFrame> = (0..300)
        .map(|k| frame_of(k as f64 * DT, &Quat::identity(), &JointVariables::ZERO))
        .collect();
    for f in &mut frames[50..250] {
        f.gaps[Segment::UpperArmL] = true;
    }
    let (header, rows) = mot_table(&frames);
    for (k, r) in rows.iter().enumerate() {
        // Held 100 steps (0.5 s) at row 149: still data; past it, the left arm is missing.
        let past = (150..250).contains(&k);
        for (c, name) in header.iter().enumerate().skip(1) {
            if name.starts_with("valid") {
                continue;
            }
            let nan = &r[c] == "NaN";
            assert_eq!(nan, past && name.ends_with("_l"), "row {k} {name}");
        }
    }
}

#[test]
fn the_csv_explains_itself_and_reads_back_with_the_csv_crate() {
    let mut frames = script_frames(MotionScript::ForearmsUpStretch);
    frames[10].gaps[Segment::Torso] = true;
    let mut out = Vec::new();
    write_csv(&mut out, &frames, &mut |_| {}).unwrap();
    let mut reader = ::csv::Reader::from_reader(out.as_slice());
    let header: Vec<String> = reader.headers().unwrap().iter().map(String::from).collect();
    let col = |n: &str| {
        header
            .iter()
            .position(|h| h == n)
            .unwrap_or_else(|| panic!("no {n} in {header:?}"))
    };
    assert_eq!(header[0], "time_s");
    // Every column says its unit or is a quaternion part, a 0/1 flag or a 0–1 confidence.
    for h in &header {
        let ok = ["_s", "_rad", "_deg", "_m", "_w", "_x", "_y", "_z"]
            .iter()
            .any(|u| h.ends_with(u))
            || h == "valid"
            || h.starts_with("valid_")
            || h.starts_with("confidence_");
        assert!(ok, "{h}");
    }
    let rows: Vec<::csv::StringRecord> = reader.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), frames.len());
    let num = |r: &::csv::StringRecord, n: &str| -> f64 { r[col(n)].parse().unwrap() };
    for (k, (r, f)) in rows.iter().zip(&frames).enumerate() {
        assert_eq!(r.len(), header.len());
        assert!((num(r, "time_s") - f.t_secs).abs() < 1e-6);
        assert!((num(r, "elbow_r_rad") - f.joints.elbow_rad.right).abs() < 1e-6);
        let p = f.pose.waist_in_world_m;
        assert!((num(r, "waist_z_m") - p.z).abs() < 1e-5 && p.z > 0.1);
        let w = f.pose.wrist_in_world_m.left;
        assert!((num(r, "wrist_l_y_m") - w.y).abs() < 1e-5);
        for s in Segment::ALL {
            let part = |c: &str| num(r, &format!("world_from_{}_{c}", s.name()));
            let q = nalgebra::Quaternion::new(part("w"), part("x"), part("y"), part("z"));
            let q = Quat::new_normalize(q);
            assert!(
                q.angle_to(&f.pose.world_from_segment[s]) < 1e-6,
                "{s} row {k}"
            );
        }
        assert_eq!(num(r, "valid"), if k == 10 { 0.0 } else { 1.0 });
        assert_eq!(num(r, "valid_torso"), if k == 10 { 0.0 } else { 1.0 });
    }
}

/// Mounts that are not the identity, so that sensor and segment orientations differ.
fn mounted_model() -> BodyModel {
    model().with_mounts(SegmentMap::from_fn(|s| {
        so3::exp_quat(&Vec3::new(0.3, -0.2 + 0.1 * s.index() as f64, 1.0))
    }))
}

fn sto_text(frames: &[BodyFrame], model: &BodyModel) -> String {
    let mut out = Vec::new();
    write_sto(&mut out, frames, model, &mut |_| {}).unwrap();
    String::from_utf8(out).unwrap()
}

#[test]
fn the_sto_reads_back_as_every_sensors_orientation() {
    let model = mounted_model();
    let frames = script_frames(MotionScript::Random { seed: 3 });
    let text = sto_text(&frames, &model);
    let head = text.split_once("endheader\n").unwrap().0;
    for line in ["DataRate=50.000000", "DataType=Quaternion", "version=3"] {
        assert!(head.lines().any(|l| l == line), "{line}: {head}");
    }
    assert!(head.lines().any(|l| l.starts_with("OpenSimVersion=")));
    let columns = SegmentMap::from_fn(|s| crate::sto::default_sto_column(s).to_string());
    let rows = read_sto(&text, &columns, UpAxis::Y).unwrap();
    assert_eq!(rows.len(), frames.len());
    for (row, f) in rows.iter().zip(&frames) {
        assert!((row.t_secs - f.t_secs).abs() < 1e-6);
        let expected = f.pose.world_from_sensor(&model);
        for s in Segment::ALL {
            let e = row.world_from_sensor[s].angle_to(&expected[s]);
            assert!(e < 1e-8, "{s} at {}: {e}", f.t_secs);
        }
    }
    // Tab-separated, `w,x,y,z` cells with no sign flip from one row to the next.
    let body: Vec<&str> = text.split_once("endheader\n").unwrap().1.lines().collect();
    assert_eq!(body[0].split('\t').count(), 7);
    let w = |line: &str| -> f64 {
        line.split('\t')
            .nth(1)
            .unwrap()
            .split(',')
            .next()
            .unwrap()
            .parse()
            .unwrap()
    };
    for pair in body[1..].windows(2) {
        assert!((w(pair[0]) - w(pair[1])).abs() < 0.5, "{pair:?}");
    }
}

#[test]
fn the_sto_leaves_out_rows_past_the_hold_limit_and_sensors_that_never_streamed() {
    let model = mounted_model();
    let mut frames: Vec<BodyFrame> = (0..300)
        .map(|k| frame_of(k as f64 * DT, &Quat::identity(), &JointVariables::ZERO))
        .collect();
    for f in &mut frames {
        f.gaps[Segment::ForearmL] = true;
    }
    for f in &mut frames[100..250] {
        f.gaps[Segment::Torso] = true;
    }
    let text = sto_text(&frames, &model);
    let body = text.split_once("endheader\n").unwrap().1;
    let header: Vec<&str> = body.lines().next().unwrap().split('\t').collect();
    // The left arm's orientations depend on the forearm that never streamed.
    assert_eq!(
        header,
        [
            "time",
            "pelvis_imu",
            "torso_imu",
            "humerus_r_imu",
            "radius_r_imu"
        ]
    );
    let times: Vec<f64> = body
        .lines()
        .skip(1)
        .map(|l| l.split('\t').next().unwrap().parse().unwrap())
        .collect();
    // The torso held from row 100: rows 100..=199 (up to 0.5 s) are kept, 200..250 left out.
    assert_eq!(times.len(), 300 - 50);
    assert!((times[200] - 250.0 * DT).abs() < 1e-9, "{}", times[200]);
    // Nothing valid at all: an error, not an empty file.
    for f in &mut frames {
        f.gaps = SegmentMap::splat(true);
    }
    let mut out = Vec::new();
    let r = write_sto(&mut out, &frames, &model, &mut |_| {});
    assert!(matches!(r, Err(ExportError::NoValidRows)), "{r:?}");
}

#[test]
fn the_format_follows_the_file_name() {
    let format = |n: &str| ExportFormat::from_path(Path::new(n));
    assert_eq!(format("take.mot").unwrap(), ExportFormat::Mot);
    assert_eq!(format("take_joints.mot").unwrap(), ExportFormat::JointsMot);
    assert_eq!(
        format("dir/TAKE_JOINTS.MOT").unwrap(),
        ExportFormat::JointsMot
    );
    assert_eq!(format("take_orientations.sto").unwrap(), ExportFormat::Sto);
    assert_eq!(format("take.CSV").unwrap(), ExportFormat::Csv);
    assert_eq!(format("take.bvh").unwrap(), ExportFormat::Bvh);
    let e = format("take.trc").unwrap_err().to_string();
    assert!(e.contains(".sto") && e.contains("_joints.mot"), "{e}");
}
