//! Unit and property tests of the filter on synthetic motions.

use super::quat::{self, Q};
use super::*;
use proptest::prelude::*;

const DT: f32 = 0.005;
const G: f32 = 9.81;
/// A field like central Europe's: 20 µT north, 44 µT down (dip about 65°).
const FIELD_IN_WORLD: [f32; 3] = [0.0, 20.0, -44.0];

fn new_filter() -> Fusion {
    match Fusion::new(FusionConfig::default(), DT) {
        Ok(f) => f,
        Err(e) => panic!("default config rejected: {e}"),
    }
}

/// Unit quaternion from an axis (any length) and an angle.
fn axis_angle(axis: [f32; 3], angle: f32) -> Q {
    let n = quat::norm(&axis);
    let s = libm::sinf(0.5 * angle) / n;
    [
        libm::cosf(0.5 * angle),
        axis[0] * s,
        axis[1] * s,
        axis[2] * s,
    ]
}

/// Angle (deg) between two unit quaternions.
fn angle_deg(a: &FusionQuat, b: &Q) -> f32 {
    let d = a.w * b[0] + a.x * b[1] + a.y * b[2] + a.z * b[3];
    let d = if d < 0.0 { -d } else { d };
    let d = if d > 1.0 { 1.0 } else { d };
    2.0 * libm::acosf(d) * 180.0 / core::f32::consts::PI
}

/// Inclination error (deg): angle between the estimated and true world up in the sensor
/// frame.
fn inclination_deg(est: &FusionQuat, truth: &Q) -> f32 {
    let up = [0.0, 0.0, 1.0];
    let e = quat::rotate_inv(&[est.w, est.x, est.y, est.z], &up);
    let t = quat::rotate_inv(truth, &up);
    let c = quat::dot(&e, &t).clamp(-1.0, 1.0);
    libm::acosf(c) * 180.0 / core::f32::consts::PI
}

/// Sensor readings of a still or moving sensor with `world_from_sensor = q`.
fn readings(q: &Q, field: &[f32; 3]) -> ([f32; 3], [f32; 3]) {
    (
        quat::rotate_inv(q, &[0.0, 0.0, G]),
        quat::rotate_inv(q, field),
    )
}

fn feed(f: &mut Fusion, gyro: [f32; 3], accel: [f32; 3], mag: [f32; 3]) {
    assert_eq!(f.update_imu(gyro, accel), Ok(()));
    assert_eq!(f.update_mag(mag), Ok(()));
}

#[test]
fn default_config_is_valid_and_bad_configs_are_not() {
    assert!(Fusion::new(FusionConfig::default(), DT).is_ok());
    assert_eq!(
        Fusion::new(FusionConfig::default(), 0.0).err(),
        Some(FusionError::InvalidConfig)
    );
    assert_eq!(
        Fusion::new(FusionConfig::default(), f32::NAN).err(),
        Some(FusionError::InvalidConfig)
    );
    let bad = FusionConfig {
        tau_accel_secs: -1.0,
        ..FusionConfig::DEFAULT
    };
    assert_eq!(Fusion::new(bad, DT).err(), Some(FusionError::InvalidConfig));
}

/// Convention pin: a flat sensor whose x axis points north has `world_from_sensor` mapping
/// sensor x to world +y (north, ENU) and sensor z to world +z.
#[test]
fn convention_pin_flat_sensor_facing_north() {
    let mut f = new_filter();
    // Sensor x = north: the field's north component is along sensor +x.
    for _ in 0..20 {
        feed(&mut f, [0.0; 3], [0.0, 0.0, G], [20.0, 0.0, -44.0]);
    }
    let q = f.world_from_sensor();
    let x = q.rotate([1.0, 0.0, 0.0]);
    let z = q.rotate([0.0, 0.0, 1.0]);
    assert!((x[1] - 1.0).abs() < 1e-4 && x[0].abs() < 1e-3, "{x:?}");
    assert!((z[2] - 1.0).abs() < 1e-4, "{z:?}");
}

proptest! {
    /// A still sensor in any orientation settles on gravity and north within 10 samples
    /// (50 ms at 200 Hz: the first accelerometer window sets the inclination, the first
    /// magnetometer sample the heading), to within 0.1°.
    #[test]
    fn still_sensor_settles_within_10_samples(
        ax in -1.0f32..1.0, ay in -1.0f32..1.0, az in -1.0f32..1.0, angle in 0.0f32..3.1,
    ) {
        prop_assume!(ax * ax + ay * ay + az * az > 0.01);
        let truth = axis_angle([ax, ay, az], angle);
        let (accel, mag) = readings(&truth, &FIELD_IN_WORLD);
        let mut f = new_filter();
        for _ in 0..10 {
            feed(&mut f, [0.0; 3], accel, mag);
        }
        prop_assert!(f.flags().initialized && f.flags().heading_initialized);
        let err = angle_deg(&f.world_from_sensor(), &truth);
        prop_assert!(err < 0.1, "error {err}°");
        prop_assert!(inclination_deg(&f.world_from_sensor_6d(), &truth) < 0.1);
    }

    /// Whatever finite readings arrive, the outputs stay finite unit quaternions.
    #[test]
    fn outputs_stay_unit_quaternions(
        samples in proptest::collection::vec(
            (proptest::array::uniform3(-30.0f32..30.0),
             proptest::array::uniform3(-150.0f32..150.0),
             proptest::array::uniform3(-100.0f32..100.0)), 1..200),
    ) {
        let mut f = new_filter();
        for (g, a, m) in samples {
            let _ = f.update_imu(g, a);
            let _ = f.update_mag(m);
            for q in [f.world_from_sensor(), f.world_from_sensor_6d()] {
                let n = q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z;
                prop_assert!(n.is_finite() && (n - 1.0).abs() < 1e-4, "{q:?}");
            }
            prop_assert!(f.gyro_bias_rad_s().iter().all(|b| b.is_finite()));
        }
    }
}

/// A constant rotation of 2 rad/s about a tilted axis for 10 s is tracked to within 0.5°
/// (gyro exact, accelerometer and magnetometer consistent and simultaneous, hence
/// `accel_lag_secs = mag_lag_secs = 0`, as in the defaults; BROAD's magnetometer lag of
/// 10.6 ms, were it set here, would add 2 rad/s × 10.6 ms ≈ 1.2° of heading).
#[test]
fn constant_rate_is_tracked() {
    let axis = [0.3f32, -0.5, 0.8];
    let n = quat::norm(&axis);
    let rate = 2.0;
    let omega = [axis[0] / n * rate, axis[1] / n * rate, axis[2] / n * rate];
    let start = axis_angle([1.0, 0.0, 0.0], 0.4);
    let config = FusionConfig {
        accel_lag_secs: 0.0,
        mag_lag_secs: 0.0,
        ..FusionConfig::DEFAULT
    };
    let Ok(mut f) = Fusion::new(config, DT) else {
        panic!("config rejected")
    };
    let mut worst = 0.0f32;
    for i in 0..2000 {
        // Body-frame rate: the truth is start ⊗ exp(ω t), evaluated in f64-free closed form.
        let t = (i + 1) as f32 * DT;
        let truth = quat::mul(&start, &axis_angle(omega, rate * t));
        let (accel, mag) = readings(&truth, &FIELD_IN_WORLD);
        if i == 0 {
            // Initialise on the first sample's orientation.
            for _ in 0..4 {
                feed(&mut f, [0.0; 3], accel, mag);
            }
        }
        feed(&mut f, omega, accel, mag);
        if i > 100 {
            worst = worst.max(angle_deg(&f.world_from_sensor(), &truth));
        }
    }
    assert!(worst < 0.5, "worst error {worst}°");
}

/// A constant gyro bias of 1.55°/s (below the 2°/s rest threshold) is estimated to within 0.05°/s after 12 s
/// of rest (with ±0.2°/s of deterministic noise on every sample).
#[test]
fn gyro_bias_is_estimated_at_rest() {
    let bias = [0.01f32, -0.02, 0.015];
    let truth = axis_angle([0.2, 1.0, 0.1], 0.7);
    let (accel, mag) = readings(&truth, &FIELD_IN_WORLD);
    let mut f = new_filter();
    let mut seed = 12345u32;
    let mut noise = || {
        seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        (f32::from((seed >> 16) as u16) / 65535.0 - 0.5) * 0.007
    };
    for _ in 0..(12.0 / DT) as usize {
        let g = [bias[0] + noise(), bias[1] + noise(), bias[2] + noise()];
        feed(&mut f, g, accel, mag);
    }
    assert!(f.flags().rest && f.flags().bias_converged);
    let est = f.gyro_bias_rad_s();
    for i in 0..3 {
        assert!(
            (est[i] - bias[i]).abs() < 0.05 * core::f32::consts::PI / 180.0,
            "axis {i}: {} vs {}",
            est[i],
            bias[i]
        );
    }
    // The tilt the bias caused before it was known (about 3° in the first 2 s) has been
    // corrected away (heading follows the magnetometer, more slowly).
    assert!(inclination_deg(&f.world_from_sensor(), &truth) < 0.5);
}

/// A strong magnetic disturbance (a 30 µT field added along east for 20 s) moves the heading
/// by less than 1°; without rejection it would turn it by about 56°. It starts 5 s after
/// power-up, inside the heading's start-up (time constant 2.5 s there, against 5 s for the
/// running mean before issue 19): the samples until the 50 ms low-pass of the current field
/// flags it move the heading by about 0.8° (0.45° before).
#[test]
fn magnetic_disturbance_is_rejected() {
    let truth = axis_angle([0.0, 0.0, 1.0], 0.5);
    let (accel, mag) = readings(&truth, &FIELD_IN_WORLD);
    let mut f = new_filter();
    for _ in 0..(5.0 / DT) as usize {
        feed(&mut f, [0.0; 3], accel, mag);
    }
    let before = f.world_from_sensor();
    let disturbed_world = [
        FIELD_IN_WORLD[0] + 30.0,
        FIELD_IN_WORLD[1],
        FIELD_IN_WORLD[2],
    ];
    let (_, mag_disturbed) = readings(&truth, &disturbed_world);
    for _ in 0..(20.0 / DT) as usize {
        feed(&mut f, [0.0; 3], accel, mag_disturbed);
    }
    assert!(f.flags().mag_disturbed);
    let moved = angle_deg(
        &f.world_from_sensor(),
        &[before.w, before.x, before.y, before.z],
    );
    assert!(moved < 1.0, "heading moved {moved}°");
}

/// A tilted field (e.g. soft iron) can never tilt the estimate: heading only.
#[test]
fn magnetometer_corrects_heading_only() {
    let truth = axis_angle([1.0, 0.2, 0.0], 0.3);
    let (accel, _) = readings(&truth, &FIELD_IN_WORLD);
    let mut f = new_filter();
    let odd_field = [10.0, 15.0, 20.0];
    let (_, mag) = readings(&truth, &odd_field);
    for _ in 0..2000 {
        feed(&mut f, [0.0; 3], accel, mag);
    }
    assert!(inclination_deg(&f.world_from_sensor(), &truth) < 0.05);
}

/// Bad samples return an error, raise the flag and leave the state bit-for-bit intact.
#[test]
fn bad_samples_leave_state_intact() {
    let truth = axis_angle([0.3, 0.1, 1.0], 1.0);
    let (accel, mag) = readings(&truth, &FIELD_IN_WORLD);
    let mut f = new_filter();
    for i in 0..500 {
        feed(&mut f, [0.01 * (i % 7) as f32, 0.0, 0.0], accel, mag);
    }
    let sat = FusionConfig::DEFAULT.accel_saturation_m_s2;
    let bad_imu: [([f32; 3], [f32; 3], FusionError); 6] = [
        ([f32::NAN, 0.0, 0.0], accel, FusionError::NonFinite),
        ([0.0; 3], [0.0, f32::INFINITY, 0.0], FusionError::NonFinite),
        ([0.0; 3], [0.0; 3], FusionError::ZeroNorm),
        ([0.0; 3], [sat, 0.0, 0.0], FusionError::Saturated),
        ([100.0, 0.0, 0.0], accel, FusionError::Saturated),
        ([0.0, f32::NEG_INFINITY, 0.0], accel, FusionError::NonFinite),
    ];
    for (g, a, e) in bad_imu {
        let before = f;
        assert_eq!(f.update_imu(g, a), Err(e));
        assert!(f.flags().last_sample_rejected);
        assert_same_state(&before, &f);
    }
    for (m, e) in [
        ([0.0; 3], FusionError::ZeroNorm),
        ([f32::NAN, 1.0, 1.0], FusionError::NonFinite),
    ] {
        let before = f;
        assert_eq!(f.update_mag(m), Err(e));
        assert_same_state(&before, &f);
    }
    assert_eq!(f.update_gyro([f32::NAN; 3]), Err(FusionError::NonFinite));
    // A good sample clears the flag.
    feed(&mut f, [0.0; 3], accel, mag);
    assert!(!f.flags().last_sample_rejected);
}

/// Same state: the same outputs now and after the same further samples.
fn assert_same_state(a: &Fusion, b: &Fusion) {
    let (mut a, mut b) = (*a, *b);
    for i in 0..50 {
        let g = [0.1, -0.2 * i as f32 * 0.01, 0.05];
        let acc = [0.5, 0.2, 9.7];
        let m = [3.0, 18.0, -40.0];
        assert_eq!(a.update_imu(g, acc), b.update_imu(g, acc));
        assert_eq!(a.update_mag(m), b.update_mag(m));
        assert_eq!(a.world_from_sensor(), b.world_from_sensor());
        assert_eq!(a.world_from_sensor_6d(), b.world_from_sensor_6d());
        assert_eq!(a.gyro_bias_rad_s(), b.gyro_bias_rad_s());
    }
}

/// Strong zero-mean linear acceleration (±25 m/s², 2.5 g, at 2 Hz along a horizontal axis,
/// starting after 5 s of rest) tilts the estimate by less than 1°. The motion is
/// `x = A (1 − cos ωt)`: it starts and stays at zero mean velocity, as a body does.
#[test]
fn linear_acceleration_is_rejected() {
    let truth = axis_angle([0.0, 1.0, 0.0], 0.2);
    let mut f = new_filter();
    let (accel0, mag) = readings(&truth, &FIELD_IN_WORLD);
    for _ in 0..1000 {
        feed(&mut f, [0.0; 3], accel0, mag);
    }
    let mut worst = 0.0f32;
    for i in 0..4000 {
        let t = i as f32 * DT;
        let lin = 25.0 * libm::cosf(4.0 * core::f32::consts::PI * t);
        let accel = quat::rotate_inv(&truth, &[lin, 0.0, G]);
        feed(&mut f, [0.0; 3], accel, mag);
        worst = worst.max(inclination_deg(&f.world_from_sensor_6d(), &truth));
    }
    assert!(worst < 1.0, "worst tilt {worst}°");
}

#[test]
fn exp_series_matches_libm() {
    for &a in &[1e-4f32, 0.01, 0.1, 0.39, 0.41, 1.0] {
        let q = quat::exp_rotation(&[a, 0.0, 0.0]);
        assert!((q[0] - libm::cosf(0.5 * a)).abs() < 2e-7, "{a}");
        assert!((q[1] - libm::sinf(0.5 * a)).abs() < 2e-7, "{a}");
    }
}

/// Issue 19: a filter that starts cold in a pose far from level is never the identity start:
/// its first output already has the first accelerometer sample's inclination (before, the
/// outputs were the identity until the first window ended, 120° off here).
#[test]
fn first_sample_sets_the_inclination() {
    let truth = axis_angle([1.0, 0.3, 0.0], 2.1);
    let (accel, _) = readings(&truth, &FIELD_IN_WORLD);
    let mut f = new_filter();
    assert_eq!(f.update_imu([0.0; 3], accel), Ok(()));
    let err = inclination_deg(&f.world_from_sensor_6d(), &truth);
    // 0.05°: the f32 resolution of the error measure (acos near 1).
    assert!(err < 0.05, "inclination after one sample off by {err}°");
    assert!(
        !f.flags().initialized,
        "the flag still waits for a whole window"
    );
}

/// Issue 19: started in motion, the first window follows the running mean of its samples
/// sample by sample, not the first sample alone. Readings alternate ±20° of linear
/// acceleration tilt around a true 90° tilt; after an even number of samples the mean is the
/// truth (holding the first sample would keep 20° of error for the window, and the identity
/// start 90°).
#[test]
fn first_window_follows_the_running_mean() {
    let truth = axis_angle([0.0, 1.0, 0.0], core::f32::consts::FRAC_PI_2);
    let up_in_sensor = quat::rotate_inv(&truth, &[0.0, 0.0, 1.0]);
    // Specific force = gravity ± a horizontal acceleration along world x (sensor z here).
    let lateral = quat::rotate_inv(&truth, &[1.0, 0.0, 0.0]);
    let a = libm::tanf(20.0 * DEG) * G;
    let mut f = new_filter();
    for k in 0..4 {
        let s = if k % 2 == 0 { a } else { -a };
        let accel = [
            G * up_in_sensor[0] + s * lateral[0],
            G * up_in_sensor[1] + s * lateral[1],
            G * up_in_sensor[2] + s * lateral[2],
        ];
        assert_eq!(f.update_imu([0.0; 3], accel), Ok(()));
        let err = inclination_deg(&f.world_from_sensor_6d(), &truth);
        if k % 2 == 1 {
            assert!(err < 0.05, "after {} samples: {err}°", k + 1);
        } else {
            assert!(err < 20.5, "after {} samples: {err}°", k + 1);
        }
    }
}

/// Issue 19: a board that starts in motion and never rests still learns its gyro bias
/// within the first half minute (the motion bias gain starts high and falls as 1/t; with
/// the steady 400 s time constant alone, 40 s learn under 10 % of it). The sensor, tilted
/// 20°, swings ±6° at 0.67 Hz about world x (a median rate near 16°/s, the slow
/// swing), its gyro reading 1°/s too much on x and −0.8°/s on y.
#[test]
fn bias_is_learned_in_motion_without_rest() {
    let bias = [1.0 * DEG, -0.8 * DEG, 0.0];
    let omega = 2.0 * core::f32::consts::PI * 0.67;
    let amplitude = 6.0 * DEG;
    let base = axis_angle([0.3, 1.0, 0.0], 20.0 * DEG);
    let mut f = new_filter();
    let steps = (40.0 / DT) as u32;
    for k in 0..steps {
        // The reading of a sample describes the period after it (midpoint rate).
        let t = k as f32 * DT;
        let swing = axis_angle([1.0, 0.0, 0.0], amplitude * libm::sinf(omega * t));
        let truth = quat::mul(&swing, &base);
        let rate = amplitude * omega * libm::cosf(omega * (t + 0.5 * DT));
        let (accel, mag) = readings(&truth, &FIELD_IN_WORLD);
        let w = quat::rotate_inv(&truth, &[rate, 0.0, 0.0]);
        let gyro = [w[0] + bias[0], w[1] + bias[1], w[2] + bias[2]];
        feed(&mut f, gyro, accel, mag);
        assert!(
            !f.flags().rest,
            "a swinging sensor is not at rest (t = {t} s)"
        );
    }
    let est = f.gyro_bias_rad_s();
    for i in 0..2 {
        assert!(
            (est[i] - bias[i]).abs() < 0.3 * DEG,
            "axis {i}: estimate {}°/s, truth {}°/s",
            est[i] / DEG,
            bias[i] / DEG
        );
    }
}

/// Heading error (deg) of `est` against `truth`: the angle about world z of
/// `est ⊗ truth⁻¹`, signed, in (−180°, 180°].
fn heading_deg(est: &FusionQuat, truth: &Q) -> f32 {
    let e = quat::mul(&[est.w, est.x, est.y, est.z], &quat::conj(truth));
    let (w, z) = if e[0] < 0.0 {
        (-e[0], -e[3])
    } else {
        (e[0], e[3])
    };
    2.0 * libm::atan2f(z, w) * 180.0 / core::f32::consts::PI
}

/// A board that starts cold while it turns and accelerates: 30° tilted, it turns about
/// world up at `yaw_rate_rad_s` from `yaw0_rad` while a horizontal, zero-mean linear
/// acceleration of `accel_m_s2` at 0.8 Hz (hand-held motion) moves it, so that the first
/// accelerometer window misreads the inclination by up to about 30°. Returns the filter's
/// 9D heading error (deg) after each sample, and its flags.
fn cold_start_turning(
    yaw0_rad: f32,
    yaw_rate_rad_s: f32,
    accel_m_s2: f32,
    secs: f32,
    mut mag_of: impl FnMut(u32, [f32; 3]) -> [f32; 3],
) -> (Vec<f32>, Vec<FusionFlags>) {
    let tilt = axis_angle([1.0, 0.4, 0.0], 30.0 * DEG);
    let omega = 2.0 * core::f32::consts::PI * 0.8;
    let mut f = new_filter();
    let mut errors = Vec::new();
    let mut flags = Vec::new();
    for k in 0..(secs / DT) as u32 {
        let t = k as f32 * DT;
        let truth = quat::mul(
            &axis_angle([0.0, 0.0, 1.0], yaw0_rad + yaw_rate_rad_s * t),
            &tilt,
        );
        let lin = [
            accel_m_s2 * libm::cosf(omega * t),
            0.5 * accel_m_s2 * libm::sinf(omega * t),
            0.0,
        ];
        let accel = quat::rotate_inv(&truth, &[lin[0], lin[1], lin[2] + G]);
        let gyro = quat::rotate_inv(&truth, &[0.0, 0.0, yaw_rate_rad_s]);
        let mag = mag_of(k, quat::rotate_inv(&truth, &FIELD_IN_WORLD));
        assert_eq!(f.update_imu(gyro, accel), Ok(()));
        // A rejected magnetometer sample (zero, NaN) must leave the filter as it was.
        let _ = f.update_mag(mag);
        let q = f.world_from_sensor();
        assert!(
            q.w.is_finite() && q.x.is_finite() && q.y.is_finite() && q.z.is_finite(),
            "non-finite output at t = {t} s"
        );
        errors.push(heading_deg(&q, &truth));
        flags.push(f.flags());
    }
    (errors, flags)
}

/// Issue 19, heading: a cold start while turning at 45°/s and accelerating (8 m/s²): the
/// first fields are read in a frame whose inclination is still tens of degrees off, so the
/// first heading is far off too; it must converge within 3 s and stay within 2° (before the
/// start-up rules, the reference field learned from those first fields rejected the true one
/// for the whole 30 s, and the heading stayed about 11° off).
#[test]
fn heading_converges_after_a_cold_start_in_motion() {
    let (errors, flags) = cold_start_turning(0.0, 45.0 * DEG, 8.0, 30.0, |_, m| m);
    let first = errors[(0.03 / DT) as usize];
    assert!(first.abs() > 40.0, "the scenario starts {first}° off only");
    let worst = errors[(3.0 / DT) as usize..]
        .iter()
        .fold(0.0f32, |m, e| m.max(e.abs()));
    assert!(worst < 2.0, "heading error {worst}° after 3 s");
    let disturbed = flags.iter().filter(|f| f.mag_disturbed).count();
    assert_eq!(disturbed, 0, "the earth's field was rejected as disturbed");
}

/// The same start with the first 0.5 s of magnetometer samples zero, then NaN, then
/// infinite: each is rejected with an error, no output is NaN, the heading is set by the
/// first valid field and converges as without them.
#[test]
fn heading_start_survives_zero_and_nan_fields() {
    let bad = (0.5 / DT) as u32;
    let (errors, flags) = cold_start_turning(0.0, 45.0 * DEG, 8.0, 30.0, |k, m| match k {
        k if k < bad / 3 => [0.0; 3],
        k if k < 2 * bad / 3 => [f32::NAN, m[1], m[2]],
        k if k < bad => [m[0], f32::INFINITY, m[2]],
        _ => m,
    });
    assert!(flags[..bad as usize].iter().all(|f| !f.heading_initialized));
    assert!(flags[bad as usize].heading_initialized);
    let worst = errors[(3.5 / DT) as usize..]
        .iter()
        .fold(0.0f32, |m, e| m.max(e.abs()));
    assert!(worst < 2.0, "heading error {worst}° after 3.5 s");
}

/// Rejected magnetometer samples return their error and change nothing.
#[test]
fn bad_fields_are_rejected_with_an_error() {
    let mut f = new_filter();
    let (accel, mag) = readings(&Q_IDENTITY, &FIELD_IN_WORLD);
    for _ in 0..20 {
        feed(&mut f, [0.0; 3], accel, mag);
    }
    let before = f;
    assert_eq!(f.update_mag([0.0; 3]), Err(FusionError::ZeroNorm));
    assert_eq!(
        f.update_mag([f32::NAN, 1.0, 1.0]),
        Err(FusionError::NonFinite)
    );
    assert!(f.flags().last_sample_rejected);
    assert_eq!(f.world_from_sensor(), before.world_from_sensor());
}
