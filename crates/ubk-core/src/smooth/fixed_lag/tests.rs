use super::super::{Measurement, arm_covariance, smooth};
use super::*;
use crate::smooth::{Scratch, SmootherConfig};
use crate::types::Vec3;
use nalgebra::{SMatrix, SVector, Vector4};

/// xorshift64* with Box–Muller.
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

const RATE_HZ: f64 = 200.0;

/// An arm moving smoothly, with white noise of the measurement model for `sigma` rad, a
/// 30-frame gap and a 0.4 s one (a new segment).
fn arm_take(n: usize, sigma: f64) -> Vec<Sample<4>> {
    let axis = Vec3::new(0.1, 0.98, -0.1).normalize();
    let mut rng = Rng(99);
    (0..n)
        .map(|k| {
            let t = k as f64 / RATE_HZ;
            let q = Vector4::new(
                0.5 * (1.3 * t).sin() - 0.2,
                -0.7 + 0.4 * (0.9 * t).cos(),
                0.3 * (1.7 * t).sin(),
                1.2 + 0.8 * (2.1 * t).sin(),
            );
            let cov = arm_covariance(&axis, &Vec3::new(q[0], q[1], q[2]), sigma);
            let l = cov.cholesky().unwrap();
            let e = Vector4::from_fn(|_, _| rng.normal());
            let gap = (100..130).contains(&k) || (200..280).contains(&k);
            Sample {
                t_secs: 3.0 + t,
                measurement: (!gap).then(|| Measurement {
                    q: q + l.l() * e,
                    cov,
                }),
            }
        })
        .collect()
}

#[test]
fn each_frame_is_the_offline_smoother_s_estimate_with_lag_frames_of_future() {
    let samples = arm_take(400, 2f64.to_radians());
    let config = SmootherConfig::default();
    for lag in [0, 1, 5, 20] {
        let mut live = FixedLag::<4>::new(lag, &config);
        for k in 0..samples.len() {
            let out = live.push(&samples[k]);
            if k < lag {
                assert!(out.is_none());
                continue;
            }
            let out = out.unwrap();
            let target = k - lag;
            let prefix = &samples[..=k];
            let mut scratch = vec![Scratch::default(); prefix.len()];
            let mut offline = vec![Smoothed::default(); prefix.len()];
            smooth(prefix, &config, &mut scratch, &mut offline).unwrap();
            let o = &offline[target];
            if o.estimated {
                assert!(out.estimated, "lag {lag} frame {target}");
                assert!((out.q - o.q).amax() < 1e-9, "lag {lag} frame {target}");
                assert!((out.cov - o.cov).amax() < 1e-12, "lag {lag} frame {target}");
            } else {
                // Past a segment's last measurement the live filter extrapolates (within the
                // gap bound), the offline one gives no estimate.
                assert!(
                    samples[target].measurement.is_none(),
                    "lag {lag} frame {target}"
                );
            }
        }
    }
}

/// One variable of measurement σ `sigma` rad following `truth`, filtered with `lag`.
fn run_1d(lag: usize, sigma: f64, truth: impl Fn(f64) -> f64, n: usize) -> Vec<(f64, f64)> {
    let mut live = FixedLag::<1>::new(lag, &SmootherConfig::default());
    let mut rng = Rng(5);
    let mut out = Vec::new();
    for k in 0..n {
        let t = k as f64 / RATE_HZ;
        let s = Sample {
            t_secs: t,
            measurement: Some(Measurement {
                q: SVector::<f64, 1>::new(truth(t) + sigma * rng.normal()),
                cov: SMatrix::<f64, 1, 1>::new(sigma * sigma),
            }),
        };
        if let Some(e) = live.push(&s) {
            let tk = (k - lag) as f64 / RATE_HZ;
            out.push((e.q[0], truth(tk)));
        }
    }
    out
}

#[test]
fn on_a_ramp_the_lag_is_bounded_and_the_noise_is_lower() {
    // 3 rad/s, σ = 2°: error against the truth at the frame each estimate is for.
    let sigma = 2f64.to_radians();
    for lag in [0, 4, 10] {
        let out = run_1d(lag, sigma, |t| 3.0 * t, 2000);
        let settled = &out[200..];
        let bias = settled.iter().map(|(e, t)| e - t).sum::<f64>() / settled.len() as f64;
        let rms = (settled.iter().map(|(e, t)| (e - t).powi(2)).sum::<f64>()
            / settled.len() as f64)
            .sqrt();
        // No steady lag: under 2 ms of the ramp's 3 rad/s (0.34°) on average.
        assert!(bias.abs() < 3.0 * 0.002, "lag {lag}: bias {bias}");
        assert!(rms < 0.75 * sigma, "lag {lag}: rms {rms} vs σ {sigma}");
    }
}

#[test]
fn the_causal_filter_settles_after_a_step_within_tens_of_ms() {
    // A 20° step at t = 1 s with 0.5° noise: within 0.05 s the filter is within 10 % of it.
    let step = 20f64.to_radians();
    let out = run_1d(
        0,
        0.5f64.to_radians(),
        |t| if t >= 1.0 { step } else { 0.0 },
        400,
    );
    let after = 200 + (0.05 * RATE_HZ) as usize;
    for (e, truth) in &out[after..] {
        assert!((e - truth).abs() < 0.1 * step, "{e} vs {truth}");
    }
}

#[test]
fn never_nan_on_garbage() {
    let mut rng = Rng(17);
    let odd = [f64::NAN, f64::INFINITY, -1.0, 0.0, 1e300, 1e-300, 2.0];
    let mut live = FixedLag::<1>::new(3, &SmootherConfig::default());
    let mut t = 0.0;
    for _ in 0..5000 {
        let pick = |r: &mut Rng| odd[(r.uniform() * odd.len() as f64) as usize % odd.len()];
        t += if rng.uniform() < 0.1 {
            pick(&mut rng)
        } else {
            0.005
        };
        let s = Sample {
            t_secs: t,
            measurement: (rng.uniform() < 0.8).then(|| Measurement {
                q: SVector::<f64, 1>::new(pick(&mut rng)),
                cov: SMatrix::<f64, 1, 1>::new(pick(&mut rng)),
            }),
        };
        if let Some(e) = live.push(&s) {
            assert!(e.q[0].is_finite() && e.cov[(0, 0)].is_finite(), "{e:?}");
        }
        if !t.is_finite() {
            t = 0.0;
        }
    }
}
