//! How much the accelerometer and the magnetometer lag the gyroscope, estimated from the
//! sensor readings alone (no reference orientation).
//!
//! Sensors on one board rarely describe the same instant: internal digital filters, sampling
//! order and transport all delay one reading against another.
//! [`FusionConfig::accel_lag_secs`](super::FusionConfig::accel_lag_secs) and
//! [`FusionConfig::mag_lag_secs`](super::FusionConfig::mag_lag_secs) compensate that, and
//! this estimator measures it from a recording of the sensor data in motion.
//!
//! # Method
//!
//! A vector `f` fixed in the world frame (gravity for the accelerometer when the body is not
//! accelerating, the earth's field for the magnetometer), seen in the turning sensor frame,
//! obeys `ḟ(t) = −ω(t) × f(t)`. If the sensor's reading `a(t)` describes the instant `t − d`,
//! then `ȧ(t) = −ω(t − d) × a(t)`, and to first order in `d`
//!
//! ```text
//! u(t) = ȧ(t) + ω(t) × a(t) = d · (ω̇(t) × a(t)) = d · v(t),
//! ```
//!
//! a relation linear in the one unknown `d`. Least squares over every sample gives
//! `d = Σ u·v / Σ v·v`. The derivatives are central differences over ±10 ms, which keeps
//! the sensor noise (differentiated, it is large) small against the signal while the
//! first-order expansion stays accurate for human motion. Samples where the accelerometer's
//! norm is more than 10 % from gravity (linear acceleration, whose derivative does not obey
//! the relation) and fields more than 10 % from the running mean norm (magnetic
//! disturbances) are left out.
//!
//! The sums of several recordings made with the same hardware can be merged
//! ([`SensorLagEstimator::merge`]) into one estimate.
//!
//! # Limits
//!
//! The magnetometer's relation is exact (the earth's field does not accelerate), so its
//! estimate is robust: on the 24 BROAD trials every undisturbed trial gives 9–12 ms. The
//! accelerometer's is not: a hand-held sensor's linear acceleration has a derivative far
//! larger than the lag term and correlated with it, and per-trial estimates spread over
//! tens of milliseconds either side of zero. Measure the accelerometer lag from a recording
//! of rotations about the sensor's own centre (no linear acceleration), or leave it at 0.
//! The magnetometer's differences need a reading at the two ends and the centre of each
//! stencil: a magnetometer slower than the IMU (ubk's boards read it at 50 Hz) enters the
//! estimate only where its samples fall on those instants.

use super::FusionError;
use crate::types::Vec3;

/// Standard gravity (m/s²), the accelerometer norm the relation above assumes.
const GRAVITY_M_S2: f64 = 9.806_65;

/// Largest relative deviation of a vector's norm from its reference for the sample to count.
const NORM_TOL: f64 = 0.1;

/// Half the span of the central differences (s).
const HALF_SPAN_SECS: f64 = 0.01;

/// Largest half span in samples (bounds the buffer: 2 × 16 + 1 samples).
const MAX_HALF_SPAN: usize = 16;

const BUFFER_LEN: usize = 2 * MAX_HALF_SPAN + 1;

#[derive(Debug, Clone, Copy, Default)]
struct Reading {
    gyro: Vec3,
    accel: Vec3,
    mag: Option<Vec3>,
}

/// Least-squares sums for one sensor: `Σ u·v`, `Σ v·v` and the samples summed.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct LagSums {
    uv: f64,
    vv: f64,
    samples: u64,
}

impl LagSums {
    fn add(&mut self, u: &Vec3, v: &Vec3) {
        self.uv += u.dot(v);
        self.vv += v.dot(v);
        self.samples += 1;
    }

    fn merge(&mut self, other: &Self) {
        self.uv += other.uv;
        self.vv += other.vv;
        self.samples += other.samples;
    }

    fn lag_secs(&self) -> Option<f64> {
        (self.samples > 0 && self.vv > 0.0).then(|| self.uv / self.vv)
    }
}

/// Estimated lags behind the gyroscope (s); `None` where no usable sample was seen (e.g. no
/// magnetometer, or no motion).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorLags {
    /// Accelerometer lag behind the gyro (s).
    pub accel_lag_secs: Option<f64>,
    /// Magnetometer lag behind the gyro (s).
    pub mag_lag_secs: Option<f64>,
    /// Samples that entered the accelerometer estimate.
    pub accel_samples: u64,
    /// Samples that entered the magnetometer estimate.
    pub mag_samples: u64,
}

/// Accumulates the least-squares sums of the method above over a stream of samples at a
/// fixed rate. No allocation.
#[derive(Debug, Clone)]
pub struct SensorLagEstimator {
    dt_secs: f64,
    half_span: usize,
    buffer: [Reading; BUFFER_LEN],
    /// Samples pushed since the start (or since the last gap).
    filled: usize,
    /// Index of the next write in `buffer`.
    next: usize,
    accel: LagSums,
    mag: LagSums,
    /// Running mean of the magnetometer norm (the reference for disturbance rejection).
    mag_norm_mean: f64,
    mag_norm_count: u64,
}

impl SensorLagEstimator {
    /// An estimator for samples every `sample_period_secs`.
    pub fn new(sample_period_secs: f64) -> Result<Self, FusionError> {
        if !sample_period_secs.is_finite() || sample_period_secs <= 0.0 {
            return Err(FusionError::InvalidConfig);
        }
        let span = libm::round(HALF_SPAN_SECS / sample_period_secs);
        let half_span = if span < 1.0 {
            1
        } else if span > MAX_HALF_SPAN as f64 {
            MAX_HALF_SPAN
        } else {
            span as usize
        };
        Ok(Self {
            dt_secs: sample_period_secs,
            half_span,
            buffer: [Reading::default(); BUFFER_LEN],
            filled: 0,
            next: 0,
            accel: LagSums::default(),
            mag: LagSums::default(),
            mag_norm_mean: 0.0,
            mag_norm_count: 0,
        })
    }

    /// One sample: gyro (rad/s) and accelerometer (m/s²) in the sensor frame, and the
    /// magnetometer (any unit) if one was read at this sample. A non-finite reading breaks
    /// the stream (the differences never span it).
    pub fn push(&mut self, gyro_rad_s: [f32; 3], accel_m_s2: [f32; 3], mag: Option<[f32; 3]>) {
        let finite = |v: &[f32; 3]| v.iter().all(|c| c.is_finite());
        if !finite(&gyro_rad_s) || !finite(&accel_m_s2) {
            self.filled = 0;
            return;
        }
        let reading = Reading {
            gyro: widen(&gyro_rad_s),
            accel: widen(&accel_m_s2),
            mag: mag.filter(finite).map(|m| widen(&m)),
        };
        self.buffer[self.next] = reading;
        self.next = (self.next + 1) % BUFFER_LEN;
        self.filled = self.filled.saturating_add(1);
        if self.filled > 2 * self.half_span {
            self.accumulate();
        }
    }

    /// Adds the sums of `other` (another recording with the same hardware).
    pub fn merge(&mut self, other: &Self) {
        self.accel.merge(&other.accel);
        self.mag.merge(&other.mag);
    }

    /// The lags estimated from everything pushed and merged so far.
    pub fn estimate(&self) -> SensorLags {
        SensorLags {
            accel_lag_secs: self.accel.lag_secs(),
            mag_lag_secs: self.mag.lag_secs(),
            accel_samples: self.accel.samples,
            mag_samples: self.mag.samples,
        }
    }

    /// The sample `k` places after the oldest of the current stencil.
    fn at(&self, k: usize) -> &Reading {
        let span = 2 * self.half_span + 1;
        &self.buffer[(self.next + BUFFER_LEN - span + k) % BUFFER_LEN]
    }

    /// Adds the stencil centred `half_span` samples back.
    fn accumulate(&mut self) {
        let h = self.half_span;
        let (before, centre, after) = (*self.at(0), *self.at(h), *self.at(2 * h));
        let inv_span = 1.0 / (2.0 * h as f64 * self.dt_secs);
        let omega_dot = (after.gyro - before.gyro) * inv_span;

        let accel_norm = centre.accel.norm();
        if libm::fabs(accel_norm - GRAVITY_M_S2) < NORM_TOL * GRAVITY_M_S2 {
            let (u, v) = relation(
                &before.accel,
                &centre.accel,
                &after.accel,
                &centre.gyro,
                &omega_dot,
                inv_span,
            );
            self.accel.add(&u, &v);
        }

        if let (Some(m0), Some(m), Some(m1)) = (before.mag, centre.mag, after.mag) {
            let field = m.norm();
            if field > 0.0 {
                self.mag_norm_count += 1;
                self.mag_norm_mean += (field - self.mag_norm_mean) / self.mag_norm_count as f64;
                if libm::fabs(field - self.mag_norm_mean) < NORM_TOL * self.mag_norm_mean {
                    let (u, v) = relation(&m0, &m, &m1, &centre.gyro, &omega_dot, inv_span);
                    self.mag.add(&u, &v);
                }
            }
        }
    }
}

/// `u = ȧ + ω × a` and `v = ω̇ × a` at the centre of a stencil.
fn relation(
    before: &Vec3,
    centre: &Vec3,
    after: &Vec3,
    omega: &Vec3,
    omega_dot: &Vec3,
    inv_span: f64,
) -> (Vec3, Vec3) {
    let u = (after - before) * inv_span + omega.cross(centre);
    let v = omega_dot.cross(centre);
    (u, v)
}

fn widen(v: &[f32; 3]) -> Vec3 {
    Vec3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};
    use proptest::prelude::*;

    const RATE_HZ: f64 = 200.0;
    /// The truth is integrated on a grid this many times finer than the samples.
    const SUBSTEPS: usize = 10;

    /// A sensor rotating about its own centre (no linear acceleration) through changing
    /// axes for `secs`; the accelerometer describes the instant `accel_lag_sub` grid steps
    /// before the gyro, the magnetometer `mag_lag_sub` steps before.
    fn estimator_for(accel_lag_sub: usize, mag_lag_sub: usize, secs: f64) -> SensorLagEstimator {
        let dt = 1.0 / RATE_HZ;
        let h = dt / SUBSTEPS as f64;
        let omega = |t: f64| {
            Vector3::new(
                2.0 * (1.1 * t).sin(),
                1.5 * (0.7 * t + 0.5).cos(),
                1.8 * (0.9 * t + 1.0).sin(),
            )
        };
        let gravity = Vector3::new(0.0, 0.0, GRAVITY_M_S2);
        let field = Vector3::new(0.0, 20.0, -44.0);
        let mut history = std::vec![UnitQuaternion::<f64>::identity()];
        let Ok(mut estimator) = SensorLagEstimator::new(dt) else {
            panic!("rejected sample period");
        };
        let steps = (secs / h) as usize;
        for i in 1..=steps {
            let t = i as f64 * h;
            let q = history[i - 1] * UnitQuaternion::from_scaled_axis(omega(t - 0.5 * h) * h);
            history.push(q);
            if i % SUBSTEPS != 0 || i <= 40 {
                continue;
            }
            let at = |lag: usize| history[i - lag].inverse();
            let w = omega(t);
            let a = at(accel_lag_sub) * gravity;
            let m = at(mag_lag_sub) * field;
            let f = |v: Vector3<f64>| [v.x as f32, v.y as f32, v.z as f32];
            estimator.push(f(w), f(a), Some(f(m)));
        }
        estimator
    }

    fn estimate_for(accel_lag_sub: usize, mag_lag_sub: usize, secs: f64) -> SensorLags {
        estimator_for(accel_lag_sub, mag_lag_sub, secs).estimate()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(12))]
        /// Lags of 0–15 ms of either sensor are recovered to within 0.3 ms from 30 s of
        /// rotation about the sensor's centre.
        #[test]
        fn known_lags_are_recovered(accel_sub in 0usize..30, mag_sub in 0usize..30) {
            let lags = estimate_for(accel_sub, mag_sub, 30.0);
            let grid_secs = 1.0 / (RATE_HZ * SUBSTEPS as f64);
            let (Some(a), Some(m)) = (lags.accel_lag_secs, lags.mag_lag_secs) else {
                panic!("no estimate: {lags:?}");
            };
            prop_assert!((a - accel_sub as f64 * grid_secs).abs() < 3e-4, "accel {a}");
            prop_assert!((m - mag_sub as f64 * grid_secs).abs() < 3e-4, "mag {m}");
        }
    }

    #[test]
    fn no_motion_gives_no_estimate_and_bad_input_is_skipped() {
        let Ok(mut e) = SensorLagEstimator::new(0.005) else {
            panic!("rejected sample period");
        };
        for _ in 0..100 {
            e.push([0.0; 3], [0.0, 0.0, 9.81], Some([0.0, 20.0, -44.0]));
        }
        e.push([f32::NAN; 3], [0.0, 0.0, 9.81], None);
        let lags = e.estimate();
        assert_eq!(lags.accel_lag_secs, None);
        assert_eq!(lags.mag_lag_secs, None);
        assert!(SensorLagEstimator::new(0.0).is_err());
        assert!(SensorLagEstimator::new(f64::NAN).is_err());
    }

    /// Two recordings of the same hardware, merged, give the lag both share, from the
    /// samples of both.
    #[test]
    fn merged_recordings_pool_their_sums() {
        let mut a = estimator_for(6, 20, 10.0);
        let b = estimator_for(6, 20, 15.0);
        let (ea, eb) = (a.estimate(), b.estimate());
        a.merge(&b);
        let merged = a.estimate();
        assert_eq!(merged.accel_samples, ea.accel_samples + eb.accel_samples);
        assert_eq!(merged.mag_samples, ea.mag_samples + eb.mag_samples);
        let (Some(acc), Some(mag)) = (merged.accel_lag_secs, merged.mag_lag_secs) else {
            panic!("no estimate: {merged:?}");
        };
        assert!((acc - 0.003).abs() < 3e-4, "accel {acc}");
        assert!((mag - 0.010).abs() < 3e-4, "mag {mag}");
    }
}
