use super::*;
use nalgebra::Vector3;
use proptest::prelude::*;

/// A small deterministic normal generator (xorshift64* and Box–Muller).
struct Rng(u64);

impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let x = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D);
        ((x >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    fn normal(&mut self) -> f64 {
        let (u, v) = (self.uniform(), self.uniform());
        (-2.0 * u.ln()).sqrt() * (core::f64::consts::TAU * v).cos()
    }
}

fn axis() -> Vec3 {
    Vec3::new(0.1, 0.98, -0.1).normalize()
}

/// A smooth arm motion (shoulder, elbow), rad.
fn arm_truth(t: f64) -> Vector4<f64> {
    Vector4::new(
        0.5 * (1.3 * t).sin() - 0.2,
        -0.7 + 0.4 * (0.9 * t + 1.0).cos(),
        0.3 * (1.7 * t).sin(),
        1.2 + 0.8 * (2.1 * t).sin(),
    )
}

/// Samples of [`arm_truth`] at `rate_hz`, with white noise drawn from the measurement model
/// for orientation noise `sigma` (rad), and that covariance.
fn arm_samples(
    n: usize,
    rate_hz: f64,
    sigma: f64,
    seed: u64,
) -> (Vec<Sample<4>>, Vec<Vector4<f64>>) {
    let mut rng = Rng(seed | 1);
    let mut samples = Vec::with_capacity(n);
    let mut truth = Vec::with_capacity(n);
    for k in 0..n {
        let t = k as f64 / rate_hz;
        let q = arm_truth(t);
        let cov = arm_covariance(&axis(), &Vec3::new(q[0], q[1], q[2]), sigma);
        let l = cov.cholesky().unwrap();
        // σ = 0: no noise at all (the covariance itself is floored at MIN_SIGMA_RAD).
        let e = Vector4::from_fn(|_, _| if sigma > 0.0 { rng.normal() } else { 0.0 });
        samples.push(Sample {
            t_secs: t,
            measurement: Some(Measurement {
                q: q + l.l() * e,
                cov,
            }),
        });
        truth.push(q);
    }
    (samples, truth)
}

fn run<const N: usize>(samples: &[Sample<N>]) -> Vec<Smoothed<N>> {
    let mut scratch = vec![Scratch::default(); samples.len()];
    let mut out = vec![Smoothed::default(); samples.len()];
    smooth(samples, &SmootherConfig::default(), &mut scratch, &mut out).unwrap();
    out
}

fn rms(errors: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for e in errors {
        s += e * e;
        n += 1;
    }
    (s / n.max(1) as f64).sqrt()
}

#[test]
fn white_noise_is_reduced_and_the_motion_kept() {
    let sigma = 2f64.to_radians();
    let (samples, truth) = arm_samples(2000, 100.0, sigma, 7);
    let out = run(&samples);
    let raw = rms(samples
        .iter()
        .zip(&truth)
        .map(|(s, t)| (s.measurement.unwrap().q - t).norm()));
    let smoothed = rms(out.iter().zip(&truth).map(|(s, t)| (s.q - t).norm()));
    assert!(out.iter().all(|s| s.estimated));
    assert!(smoothed < 0.5 * raw, "smoothed {smoothed} raw {raw}");
}

#[test]
fn noise_free_input_comes_back_unchanged() {
    let (samples, truth) = arm_samples(500, 100.0, 0.0, 1);
    let out = run(&samples);
    for (s, t) in out.iter().zip(&truth) {
        assert!((s.q - t).amax() < 1e-9, "{}", (s.q - t).amax());
    }
}

#[test]
fn white_noise_sigma_is_estimated_within_ten_percent() {
    for (sigma_deg, seed) in [(0.5, 3u64), (2.0, 4), (5.0, 5)] {
        let sigma = f64::to_radians(sigma_deg);
        let (samples, _) = arm_samples(3000, 100.0, sigma, seed);
        let mut values = Vec::new();
        for w in samples.windows(3) {
            let [a, b, c] = [0, 1, 2].map(|i| w[i].measurement.unwrap().q);
            let d = c - 2.0 * b + a;
            let w = arm_whitened(&axis(), &Vec3::new(b[0], b[1], b[2]), &d).unwrap();
            values.extend(w.iter());
        }
        let est = sigma_from_whitened(&mut values).unwrap();
        assert!(
            (est / sigma - 1.0).abs() < 0.1,
            "{sigma_deg}°: estimated {}°",
            est.to_degrees()
        );
    }
}

#[test]
fn waist_sigma_is_estimated_within_ten_percent() {
    let sigma = 1.5f64.to_radians();
    let mut rng = Rng(11);
    let q: Vec<Vec3> = (0..3000)
        .map(|k| {
            let t = k as f64 / 200.0;
            let q = Vec3::new(0.2 * t.sin(), 0.1 * (0.7 * t).cos(), 0.3 * (0.4 * t).sin());
            let l = waist_covariance(&q, sigma).cholesky().unwrap();
            q + l.l() * Vector3::from_fn(|_, _| rng.normal())
        })
        .collect();
    let mut values = Vec::new();
    for w in q.windows(3) {
        values.extend(waist_whitened(&w[1], &(w[2] - 2.0 * w[1] + w[0])).iter());
    }
    let est = sigma_from_whitened(&mut values).unwrap();
    assert!((est / sigma - 1.0).abs() < 0.1, "{}", est.to_degrees());
}

#[test]
fn a_short_gap_is_bridged_and_a_long_one_restarts() {
    let (mut samples, truth) = arm_samples(400, 100.0, 0.5f64.to_radians(), 9);
    for s in &mut samples[100..110] {
        s.measurement = None;
    }
    for s in &mut samples[200..260] {
        s.measurement = None;
    }
    let out = run(&samples);
    // Bridged (0.1 s): estimated, close to the truth.
    for k in 100..110 {
        assert!(out[k].estimated);
        assert!((out[k].q - truth[k]).amax() < 0.05, "{k}");
    }
    // 0.6 s without data: no estimate inside; both sides are smoothed.
    assert!(out[200..260].iter().all(|s| !s.estimated));
    assert!(out[199].estimated && out[260].estimated);
}

#[test]
fn wrap_and_unwrap_keep_the_rotation() {
    let q = Vec3::new(0.0, 0.0, 3.0);
    let other = unwrap_rotvec(&q, &Vec3::new(0.0, 0.0, 3.5));
    assert!((other - q).norm() < 1e-12);
    let flipped = Vec3::new(0.0, 0.0, -3.1);
    let u = unwrap_rotvec(&flipped, &q);
    assert!((u.z - (2.0 * PI - 3.1)).abs() < 1e-12, "{u}");
    assert!((wrap_rotvec(&u) - flipped).norm() < 1e-12);
    assert!((so3::exp_quat(&u).angle_to(&so3::exp_quat(&flipped))) < 1e-12);
    assert!((unwrap_angle(-3.1, 3.1) - (2.0 * PI - 3.1)).abs() < 1e-12);
    assert!((wrap_angle(2.0 * PI - 3.1) + 3.1).abs() < 1e-12);
}

#[test]
fn length_mismatch_is_an_error() {
    let mut scratch = vec![Scratch::<3>::default(); 2];
    let mut out = vec![Smoothed::<3>::default(); 3];
    let samples = [Sample::<3> {
        t_secs: 0.0,
        measurement: None,
    }; 3];
    assert!(smooth(&samples, &SmootherConfig::default(), &mut scratch, &mut out).is_err());
}

/// Any f64, often a special value.
fn any_value() -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => -4.0..4.0f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(0.0),
        1 => -1e12..1e12f64,
    ]
}

fn any_sample() -> impl Strategy<Value = Sample<4>> {
    (
        any_value(),
        prop::array::uniform4(any_value()),
        prop::array::uniform3(-4.0..4.0f64),
        prop_oneof![Just(0.0), Just(1e-9), 1e-4..0.2f64, Just(f64::NAN)],
        0..4u8,
    )
        .prop_map(|(t, q, s, sigma, kind)| Sample {
            t_secs: t,
            measurement: (kind != 0).then(|| Measurement {
                q: Vector4::from(q),
                cov: if kind == 3 {
                    Matrix4::from_element(f64::NAN)
                } else {
                    arm_covariance(&axis(), &Vec3::from(s), sigma)
                },
            }),
        })
}

proptest! {
    #[test]
    fn never_nan_on_any_input(samples in prop::collection::vec(any_sample(), 0..40)) {
        let out = run(&samples);
        prop_assert_eq!(out.len(), samples.len());
        for s in &out {
            prop_assert!(s.q.iter().chain(s.cov.iter()).all(|x| x.is_finite()));
        }
    }

    #[test]
    fn never_nan_on_ordered_times_with_gaps(
        dts in prop::collection::vec(prop_oneof![Just(0.0), 1e-6..0.5f64], 0..60),
        gaps in prop::collection::vec(any::<bool>(), 60),
        sigma_deg in prop_oneof![Just(0.0), 0.01..10.0f64],
    ) {
        let (mut samples, _) = arm_samples(dts.len(), 100.0, sigma_deg.to_radians(), 3);
        let mut t = 0.0;
        for ((s, dt), gap) in samples.iter_mut().zip(&dts).zip(&gaps) {
            t += dt;
            s.t_secs = t;
            if *gap {
                s.measurement = None;
            }
        }
        let out = run(&samples);
        for (s, input) in out.iter().zip(&samples) {
            prop_assert!(s.q.iter().chain(s.cov.iter()).all(|x| x.is_finite()));
            // A measured frame is always estimated.
            if input.measurement.is_some() {
                prop_assert!(s.estimated);
            }
        }
    }

    #[test]
    fn noise_free_is_the_per_frame_solution(
        n in 0..300usize,
        rate_hz in 30.0..400.0f64,
        gap_at in 0..300usize,
    ) {
        let (mut samples, truth) = arm_samples(n, rate_hz, 0.0, 2);
        if let Some(s) = samples.get_mut(gap_at) {
            s.measurement = None;
        }
        let out = run(&samples);
        for (k, (s, t)) in out.iter().zip(&truth).enumerate() {
            if k != gap_at {
                prop_assert!((s.q - t).amax() < 1e-9, "frame {}: {}", k, (s.q - t).amax());
            }
        }
    }

    #[test]
    fn a_constant_time_shift_changes_nothing(
        shift in prop_oneof![-1e4..1e4f64, Just(1e6)],
        sigma_deg in 0.0..5.0f64,
        n in 0..200usize,
    ) {
        let (samples, _) = arm_samples(n, 100.0, sigma_deg.to_radians(), 5);
        let shifted: Vec<Sample<4>> = samples
            .iter()
            .map(|s| Sample { t_secs: s.t_secs + shift, ..*s })
            .collect();
        let (a, b) = (run(&samples), run(&shifted));
        for (x, y) in a.iter().zip(&b) {
            prop_assert_eq!(x.estimated, y.estimated);
            // Only the rounding of t + shift differs (≈ 1e-10 s at 1e6 s).
            prop_assert!((x.q - y.q).amax() < 1e-6, "{}", (x.q - y.q).amax());
        }
    }
}
