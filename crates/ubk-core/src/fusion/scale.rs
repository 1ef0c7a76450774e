//! Gyroscope scale-factor errors, estimated from the sensor readings alone (no reference
//! orientation) by watching how the filter corrects its own tilt.
//!
//! A MEMS gyroscope's sensitivity is only known to a tolerance (per-axis errors of tenths of
//! a percent are common even after factory calibration). Integrated, a scale error of `κ`
//! on an axis leaves an orientation error of `κ` times every angle turned about it. At rest
//! that is nothing; in sustained fast rotation (BROAD's fast trials turn at 4 rad/s) 0.3 %
//! is 0.7°/s of drift, which the accelerometer correction chases all the time. Correcting
//! the readings with `ω ← (1 + κ) ω` removes it at its source.
//!
//! # Method
//!
//! The filter's inclination correction is linear: after each accelerometer window it turns
//! the 6D frame by the small tilt `c` that its low-pass of the world-frame accelerometer asks
//! for, and the low-pass state turns with the frame, which makes the whole correction equal
//! to a low-pass of the drift it removes (see the filter's method, step 2). A drift of the
//! strapdown integration by `δ(t)` (world frame, horizontal part) therefore shows up in the
//! corrections as `c_k = LP[Δδ]_k`, `LP` being the filter's own second-order low-pass and
//! `Δδ` the drift within window `k`.
//!
//! Scale errors `κ_j` and a residual bias error `β_j` (rad/s) on sensor axis `j` drift the
//! integration by, within a window,
//!
//! ```text
//! Δδ = Σ_j κ_j · Σ_samples r_j ω_j dt  +  Σ_j β_j · Σ_samples r_j dt,
//! ```
//!
//! `r_j` being sensor axis `j` in the world frame (a column of `world_from_sensor`) and `ω_j`
//! the bias-corrected rate about it. Both terms are linear in the unknowns, so each window
//! gives two equations (world x and y)
//!
//! ```text
//! c_k = Σ_j κ_j · LP[x_j]_k + Σ_j β_j · LP[y_j]_k,
//! ```
//!
//! with the regressors `x_j`, `y_j` filtered by the same low-pass as the filter's
//! accelerometer. Least squares over every window after the filter has settled gives
//! `κ` and `β`. The residual bias changes from one recording to the next, so it is
//! eliminated per recording (Schur complement) and only the scale's 3 × 3 normal equations
//! are pooled across recordings ([`GyroScaleEstimator::merge`]).
//!
//! Linear acceleration enters the corrections as noise: it is low-passed by the same filter
//! and, unlike the drift, does not follow the turned angle. Only rotation excites the
//! estimate; an axis that never turns fast gets no estimate
//! ([`GyroScaleEstimator::estimate`] returns `None` when an axis's standard error exceeds
//! 0.05 %). That standard error treats the windows' residuals as independent; they are not
//! (the low-pass correlates them, and the model is first order), so it is a lower bound: on
//! BROAD, the trials that pass it alone lie up to 0.6 % (mostly 0.1–0.3 %) from the estimate
//! pooled over all of them, so estimate from as much turning as there is.
//!
//! # Limits
//!
//! The relation is first order: it holds while the filter tracks (tilt errors of a few
//! degrees at most), which is why the first [`SETTLE_SECS`] seconds of each recording are
//! left out. An accelerometer lag behind the gyro also shows up in the corrections during
//! rotation and is partly absorbed by the scale estimate (on the tests' synthetic motion, a
//! lag of one 5 ms sample reads as up to 0.5 %); it is not estimated here (see
//! [`super::lag`]). The correction then stands for both, which is what the filter needs as
//! long as the motion is of the same kind.

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

use super::quat::{self, Q};
use super::{Biquad, Fusion, FusionConfig, FusionError};

/// Seconds after the filter's start-up phase during which no window enters the estimate:
/// the regressors' low-pass starts from rest and the filter's from its start-up mean, so the
/// two agree only after a few time constants.
pub const SETTLE_SECS: f64 = 10.0;

/// Windows whose tilt correction exceeds this (rad) are left out: they are start-ups or
/// flips, not the small steady corrections the linear relation describes.
const MAX_CORRECTION_RAD: f64 = 0.01;

/// Largest standard error (relative) for which an axis's estimate is reported.
const MAX_STD_ERROR: f64 = 5e-4;

/// Largest scale correction the estimator reports (a larger one is not a gyro's tolerance
/// but a broken premise, e.g. a wrong unit).
const MAX_SCALE_CORRECTION: f64 = 0.05;

/// Second-order low-pass in f64 with the coefficients of the filter's accelerometer
/// low-pass.
#[derive(Debug, Clone, Copy)]
struct LowPass64 {
    b: [f64; 3],
    a: [f64; 2],
}

impl LowPass64 {
    fn from(f: &Biquad) -> Self {
        Self {
            b: [f64::from(f.b0), f64::from(f.b1), f64::from(f.b2)],
            a: [f64::from(f.a1), f64::from(f.a2)],
        }
    }

    fn step(&self, state: &mut [f64; 2], x: f64) -> f64 {
        let y = self.b[0] * x + state[0];
        state[0] = self.b[1] * x - self.a[0] * y + state[1];
        state[1] = self.b[2] * x - self.a[1] * y;
        y
    }
}

/// Regressors: scale about sensor x, y, z, then bias about sensor x, y, z.
const REGRESSORS: usize = 6;

type Normal = SMatrix<f64, REGRESSORS, REGRESSORS>;
type Rhs = SVector<f64, REGRESSORS>;

/// Scale corrections estimated for a gyroscope: multiply its readings by `1 + correction`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GyroScale {
    /// Per sensor axis, the relative correction `κ` (e.g. 0.002 for a gyro that reads 0.2 %
    /// low).
    pub correction: [f64; 3],
    /// Standard error of each correction, from the residual of the fit as if the windows'
    /// residuals were independent.
    pub std_error: [f64; 3],
    /// Accelerometer windows that entered the estimate.
    pub windows: u64,
}

/// The scale part of the least-squares problem, the bias eliminated: normal matrix,
/// right-hand side, sum of squared corrections left after the bias, windows.
#[derive(Debug, Clone, Copy)]
struct ScaleEquations {
    normal: Matrix3<f64>,
    rhs: Vector3<f64>,
    cc: f64,
    windows: u64,
}

impl ScaleEquations {
    fn zero() -> Self {
        Self {
            normal: Matrix3::zeros(),
            rhs: Vector3::zeros(),
            cc: 0.0,
            windows: 0,
        }
    }

    fn add(&mut self, other: &Self) {
        self.normal += other.normal;
        self.rhs += other.rhs;
        self.cc += other.cc;
        self.windows += other.windows;
    }
}

/// Runs the filter over a recording and accumulates the least-squares sums of the method
/// above. No allocation.
#[derive(Debug, Clone)]
pub struct GyroScaleEstimator {
    fusion: Fusion,
    low_pass: LowPass64,
    /// Windows of the filter before windows enter the estimate.
    first_window: u32,
    /// This window's regressor sums, world x and y.
    sums: [[f64; 2]; REGRESSORS],
    /// The regressors' low-pass states.
    states: [[[f64; 2]; 2]; REGRESSORS],
    normal: Normal,
    rhs: Rhs,
    /// Sum of the squared corrections.
    cc: f64,
    windows: u64,
    /// Scale equations of merged recordings, their bias already eliminated.
    pooled: ScaleEquations,
}

impl GyroScaleEstimator {
    /// An estimator that runs the filter with `config` on IMU samples every
    /// `sample_period_secs` (the correction depends on the filter's low-pass, so estimate
    /// with the configuration the readings will be fused with).
    pub fn new(config: FusionConfig, sample_period_secs: f32) -> Result<Self, FusionError> {
        let mut fusion = Fusion::new(config, sample_period_secs)?;
        // The model holds the residual bias constant over a recording; the filter's faster
        // start of the motion bias estimate (for boards that start in motion) would move it
        // during the first minutes, so this filter keeps the steady gain throughout.
        fusion.c.motion_bias_start_secs = config.motion_bias_tau_secs;
        let settle_windows = libm::ceil(SETTLE_SECS / f64::from(fusion.c.window_secs));
        Ok(Self {
            low_pass: LowPass64::from(&fusion.c.accel_filter),
            first_window: fusion
                .c
                .warmup_windows
                .saturating_add(settle_windows as u32),
            fusion,
            sums: [[0.0; 2]; REGRESSORS],
            states: [[[0.0; 2]; 2]; REGRESSORS],
            normal: Normal::zeros(),
            rhs: Rhs::zeros(),
            cc: 0.0,
            windows: 0,
            pooled: ScaleEquations::zero(),
        })
    }

    /// One gyro (rad/s) and accelerometer (m/s²) sample, sensor frame, as for
    /// [`Fusion::update_imu`]. A sample the filter rejects is skipped.
    pub fn push(&mut self, gyro_rad_s: [f32; 3], accel_m_s2: [f32; 3]) {
        let before: Q = self.fusion.q6;
        let bias = self.fusion.bias;
        let windows = self.fusion.windows;
        if self.fusion.update_imu(gyro_rad_s, accel_m_s2).is_err() {
            return;
        }
        let dt = self.fusion.c.dt_secs;
        let rate = [
            gyro_rad_s[0] - bias[0],
            gyro_rad_s[1] - bias[1],
            gyro_rad_s[2] - bias[2],
        ];
        // Sensor axes in the world frame at the start of the sample, horizontal parts.
        for j in 0..3 {
            let mut axis = [0.0; 3];
            axis[j] = 1.0;
            let r = quat::rotate(&before, &axis);
            let dt64 = f64::from(dt);
            let turned = f64::from(rate[j]) * dt64;
            for (c, r_c) in r.iter().take(2).enumerate() {
                self.sums[j][c] += f64::from(*r_c) * turned;
                self.sums[3 + j][c] += f64::from(*r_c) * dt64;
            }
        }
        if self.fusion.windows == windows {
            return;
        }
        // The window ended with this sample: the tilt correction is what turned the
        // strapdown prediction (computed exactly as the filter computes it) into the state.
        let step = [rate[0] * dt, rate[1] * dt, rate[2] * dt];
        let predicted = quat::mul(&before, &quat::exp_rotation(&step));
        let corr = quat::mul(&self.fusion.q6, &quat::conj(&predicted));
        let sign = if corr[0] < 0.0 { -2.0 } else { 2.0 };
        let correction = [sign * f64::from(corr[1]), sign * f64::from(corr[2])];

        let mut rows = [[0.0; REGRESSORS]; 2];
        for (k, (sum, state)) in self.sums.iter().zip(self.states.iter_mut()).enumerate() {
            for c in 0..2 {
                rows[c][k] = self.low_pass.step(&mut state[c], sum[c]);
            }
        }
        self.sums = [[0.0; 2]; REGRESSORS];
        let steady = self.fusion.windows > self.first_window
            && correction
                .iter()
                .all(|c| libm::fabs(*c) < MAX_CORRECTION_RAD);
        if !steady {
            return;
        }
        for (row, c) in rows.iter().zip(correction) {
            let row = Rhs::from_row_slice(row);
            self.normal += row * row.transpose();
            self.rhs += row * c;
            self.cc += c * c;
        }
        self.windows += 1;
    }

    /// Adds the sums of `other` (another recording of the same gyroscope). Each recording
    /// keeps its own residual bias.
    pub fn merge(&mut self, other: &Self) {
        self.pooled.add(&other.scale_equations());
    }

    /// The scale corrections from everything pushed and merged so far; `None` if some axis
    /// did not turn enough for a standard error below 0.05 %, or the correction is beyond a
    /// gyro's tolerance.
    pub fn estimate(&self) -> Option<GyroScale> {
        let eq = self.scale_equations();
        let inverse = eq.normal.try_inverse()?;
        let k = inverse * eq.rhs;
        // Residual sum of squares of the fit, and its variance per equation (two per
        // window, three unknowns left).
        let rss = eq.cc - k.dot(&eq.rhs);
        let dof = 2.0 * eq.windows as f64 - 3.0;
        if !(dof > 0.0 && rss.is_finite()) {
            return None;
        }
        let variance = rss.max(0.0) / dof;
        let mut std_error = [0.0; 3];
        for (i, e) in std_error.iter_mut().enumerate() {
            *e = libm::sqrt((variance * inverse[(i, i)]).max(0.0));
        }
        let plausible = k
            .iter()
            .all(|v| v.is_finite() && libm::fabs(*v) <= MAX_SCALE_CORRECTION);
        let precise = std_error
            .iter()
            .all(|e| e.is_finite() && *e <= MAX_STD_ERROR);
        (plausible && precise).then_some(GyroScale {
            correction: [k[0], k[1], k[2]],
            std_error,
            windows: eq.windows,
        })
    }

    /// This recording's scale equations with its bias eliminated, plus the merged ones.
    fn scale_equations(&self) -> ScaleEquations {
        let a_ss: Matrix3<f64> = self.normal.fixed_view::<3, 3>(0, 0).into_owned();
        let a_sb: Matrix3<f64> = self.normal.fixed_view::<3, 3>(0, 3).into_owned();
        let a_bb: Matrix3<f64> = self.normal.fixed_view::<3, 3>(3, 3).into_owned();
        let r_s: Vector3<f64> = self.rhs.fixed_rows::<3>(0).into_owned();
        let r_b: Vector3<f64> = self.rhs.fixed_rows::<3>(3).into_owned();
        let mut eq = match a_bb.try_inverse() {
            Some(inv) if self.windows > 0 => {
                let k = a_sb * inv;
                ScaleEquations {
                    normal: a_ss - k * a_sb.transpose(),
                    rhs: r_s - k * r_b,
                    cc: self.cc - r_b.dot(&(inv * r_b)),
                    windows: self.windows,
                }
            }
            // No window, or no bias information at all (the bias does not drift a sensor
            // that never turns): nothing to eliminate.
            _ => ScaleEquations {
                normal: a_ss,
                rhs: r_s,
                cc: self.cc,
                windows: self.windows,
            },
        };
        eq.add(&self.pooled);
        eq
    }
}

/// Multiplies each gyro axis by `1 + correction` (the calibration [`GyroScale`] asks for).
pub fn apply_scale(gyro_rad_s: [f32; 3], correction: &[f64; 3]) -> [f32; 3] {
    let mut out = gyro_rad_s;
    for (g, k) in out.iter_mut().zip(correction) {
        *g = (f64::from(*g) * (1.0 + k)) as f32;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;
    use proptest::prelude::*;

    const RATE_HZ: f64 = 200.0;
    const GRAVITY: f64 = 9.81;

    /// Runs `secs` of sustained turning through changing axes, with a sensor whose gyro axes
    /// read `1 / (1 + correction)` of the truth and are biased by `bias_rad_s`; the
    /// accelerometer adds a zero-mean linear acceleration of about 2 m/s² (a hand's).
    fn estimator_for(correction: [f64; 3], bias_rad_s: [f64; 3], secs: f64) -> GyroScaleEstimator {
        let dt = 1.0 / RATE_HZ;
        let omega = |t: f64| {
            Vector3::new(
                1.2 + 2.0 * (1.1 * t).sin(),
                -0.8 + 1.5 * (0.7 * t + 0.5).cos(),
                0.9 + 1.8 * (0.9 * t + 1.0).sin(),
            )
        };
        let linear = |t: f64| {
            Vector3::new(
                2.0 * (5.3 * t).sin(),
                1.5 * (4.1 * t + 0.3).sin(),
                1.0 * (6.7 * t + 1.1).cos(),
            )
        };
        let Ok(mut estimator) = GyroScaleEstimator::new(FusionConfig::DEFAULT, dt as f32) else {
            panic!("default config rejected");
        };
        let mut world_from_sensor = UnitQuaternion::<f64>::identity();
        let steps = (secs * RATE_HZ) as usize;
        for i in 0..steps {
            let t = i as f64 * dt;
            // The reading of sample i describes the rotation over the following period
            // (the filter integrates it forward); the midpoint rate makes that exact to
            // second order; the accelerometer describes the instant at its end, as the
            // filter pairs them.
            let w = omega(t + 0.5 * dt);
            world_from_sensor *= UnitQuaternion::from_scaled_axis(w * dt);
            let a =
                world_from_sensor.inverse() * (Vector3::new(0.0, 0.0, GRAVITY) + linear(t + dt));
            let gyro = [0, 1, 2].map(|j| (w[j] / (1.0 + correction[j]) + bias_rad_s[j]) as f32);
            estimator.push(gyro, [a.x as f32, a.y as f32, a.z as f32]);
        }
        estimator
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(8))]
        /// Scale errors of up to ±0.5 % per axis are recovered to within 0.04 % from two
        /// minutes of turning, with a bias error the filter has to track meanwhile. (Over
        /// 1,000 random cases the worst error was 0.032 %: the bias the filter is still
        /// tracking leaks a little into the scale.)
        #[test]
        fn known_scale_errors_are_recovered(
            kx in -0.005f64..0.005,
            ky in -0.005f64..0.005,
            kz in -0.005f64..0.005,
            bias in -0.005f64..0.005,
        ) {
            let e = estimator_for([kx, ky, kz], [bias, -bias, 0.5 * bias], 120.0);
            let Some(est) = e.estimate() else { panic!("no estimate") };
            for (got, want) in est.correction.iter().zip([kx, ky, kz]) {
                prop_assert!((got - want).abs() < 4e-4, "{:?} vs {:?}", est.correction, [kx, ky, kz]);
            }
        }
    }

    #[test]
    fn a_sensor_at_rest_gives_no_estimate_and_bad_samples_are_skipped() {
        let Ok(mut e) = GyroScaleEstimator::new(FusionConfig::DEFAULT, 0.005) else {
            panic!("default config rejected");
        };
        for _ in 0..20_000 {
            e.push([0.0; 3], [0.0, 0.0, 9.81]);
        }
        e.push([f32::NAN; 3], [0.0, 0.0, 9.81]);
        e.push([0.0; 3], [0.0; 3]);
        assert_eq!(e.estimate(), None);
        assert!(GyroScaleEstimator::new(FusionConfig::DEFAULT, 0.0).is_err());
    }

    /// Two recordings of one gyro, each with its own bias, pool into one estimate.
    #[test]
    fn merged_recordings_share_the_scale_not_the_bias() {
        let k = [0.003, -0.002, 0.001];
        let mut a = estimator_for(k, [0.004, 0.0, -0.002], 60.0);
        let b = estimator_for(k, [-0.003, 0.002, 0.003], 60.0);
        let (wa, wb) = (a.windows, b.windows);
        a.merge(&b);
        let Some(est) = a.estimate() else {
            panic!("no estimate")
        };
        assert_eq!(est.windows, wa + wb);
        for (got, want) in est.correction.iter().zip(k) {
            assert!((got - want).abs() < 3e-4, "{:?}", est.correction);
        }
    }

    #[test]
    fn apply_scale_multiplies_each_axis() {
        let g = apply_scale([1.0, -2.0, 0.5], &[0.01, 0.0, -0.02]);
        assert_eq!(g, [1.01, -2.0, 0.49]);
    }
}
