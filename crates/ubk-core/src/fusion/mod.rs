//! Orientation fusion: gyroscope, accelerometer and magnetometer into `world_from_sensor`.
//!
//! `no_std`, no allocation, `f32`, and every square root or transcendental function from
//! `libm`, with no fused multiply-add and no target-dependent path: the Cortex-M3 firmware
//! and the host compute the same bits from the same samples.
//!
//! # Method
//!
//! The filter follows the structure that the VQF paper (Laidig & Seel 2023) describes —
//! strapdown integration, an accelerometer low-pass in an almost-inertial frame, bias
//! estimation, heading-only magnetometer correction with disturbance rejection — with its
//! own, cheaper mechanics:
//!
//! 1. **Strapdown on the manifold.** Every sample, `q ← q ⊗ exp(½ (ω − b) dt)` with the gyro
//!    bias `b` removed; `exp` is a fourth-order series, exact to f32 resolution for the step
//!    sizes of a 100–1000 Hz stream, so no `sin`/`cos` runs per sample.
//! 2. **Inclination from the accelerometer, low-passed in the quasi-inertial frame.** The
//!    accelerometer is averaged over a short window ([`FusionConfig::correction_period_secs`],
//!    25 ms) and rotated into the 6D world frame with the orientation of the instant the mean
//!    describes (the window's middle, less [`FusionConfig::accel_lag_secs`]). There gravity
//!    is constant while the linear accelerations of a moving body average out, so a
//!    second-order Butterworth low-pass ([`FusionConfig::tau_accel_secs`]) removes them
//!    (40 dB per decade) without lagging the rotation. After each window the estimate is
//!    turned by the smallest rotation that aligns the low-passed vector with +z — a tilt,
//!    never a heading change — and the filter's state is turned with it.
//! 3. **Gyro bias.** At rest (gyro and accelerometer steady for
//!    [`FusionConfig::rest_min_secs`]) the low-passed gyro is the bias. In motion, the tilt
//!    corrections are what an uncorrected bias leaves behind: expressed in the sensor frame,
//!    they are integrated slowly into the bias ([`FusionConfig::motion_bias_tau_secs`]).
//!    Until a rest (or that much motion) has settled the bias, the gain starts higher and
//!    falls as `1/t` (the mean of the corrections so far), so that a board that starts in
//!    motion learns its bias in tens of seconds rather than minutes.
//! 4. **Heading from the magnetometer**, as a rotation about world z only: the reading is
//!    expressed in the 6D frame (with the orientation [`FusionConfig::mag_lag_secs`] back)
//!    and its horizontal part is turned towards north with time constant
//!    [`FusionConfig::tau_heading_secs`]. Fields whose norm or dip angle disagree with a
//!    learned reference are rejected (heading then follows the gyro); a new steady field is
//!    adopted after [`FusionConfig::mag_new_field_secs`] of motion in it.
//!
//! Sensor calibration stays outside the filter: gyro readings come in already corrected for
//! the sensor's scale factors, which [`scale::GyroScaleEstimator`] measures from a recording
//! of the IMU readings (the filter's own tilt corrections, regressed on the angle turned
//! about each axis), and [`lag`] measures how far the other sensors lag the gyro.
//!
//! Start-up is fast: the first accelerometer sample sets the inclination (so that no output
//! is the identity start, which after a reboot in any other pose is off by up to 180°), and
//! for the low-pass's first `tau_accel` seconds every sample turns the estimate to the
//! running mean of the accelerometer so far (gain `1/n`), which then starts the low-pass;
//! the first magnetometer sample after the first window sets the heading. Its time constant
//! then starts at zero and grows with the time since (half of it, up to
//! [`FusionConfig::tau_heading_secs`]), so that the first fields, measured while the
//! inclination may still be wrong, are soon forgotten; for as long as the low-pass starts up
//! no field is rejected as disturbed (its dip in a not yet settled frame proves nothing), and
//! a field that disagrees with the reference replaces it.
//!
//! Bad samples (NaN, infinity, zero norm, saturation) are rejected: the state is left as it
//! was, an error is returned and [`FusionFlags::last_sample_rejected`] is raised.
//!
//! # Frames
//!
//! World is ENU (x east, y north, z up); [`Fusion::world_from_sensor`] rotates sensor-frame
//! vectors into it. [`Fusion::world_from_sensor_6d`] is the same run without the magnetometer:
//! its heading is arbitrary (it starts at zero and follows the gyro) but its inclination is
//! the filter's best.
//!
//! # Cost
//!
//! Counted from the code, at 200 Hz with the magnetometer at 50 Hz (5-sample windows):
//! per sample about 60 float additions or multiplications (strapdown, window sums); per
//! window about 225 and one division (steady state; start-up corrections add two square
//! roots); per magnetometer sample about 105, two square roots and two divisions. On
//! average about 130 operations, 0.4 square roots and 0.7 divisions per sample, no
//! trigonometric call: 7,149 Cortex-M3 instructions per update as `ubk bench firmware`
//! counts them under QEMU.

mod heading;
pub mod lag;
mod quat;
mod rest;
pub mod scale;

#[cfg(test)]
mod tests;

use heading::{Heading, HeadingParams};
use quat::{Q, Q_IDENTITY, V3};
use rest::RestDetector;

/// A unit quaternion, Hamilton convention, scalar first, as the filter reports it.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct FusionQuat {
    /// Scalar part.
    pub w: f32,
    /// Vector part, x.
    pub x: f32,
    /// Vector part, y.
    pub y: f32,
    /// Vector part, z.
    pub z: f32,
}

impl FusionQuat {
    /// The identity rotation.
    pub const IDENTITY: Self = Self {
        w: 1.0,
        x: 0.0,
        y: 0.0,
        z: 0.0,
    };

    fn from_q(q: &Q) -> Self {
        Self {
            w: q[0],
            x: q[1],
            y: q[2],
            z: q[3],
        }
    }

    /// Rotates a vector given in the `from` frame into the `to` frame.
    pub fn rotate(&self, v: [f32; 3]) -> [f32; 3] {
        quat::rotate(&[self.w, self.x, self.y, self.z], &v)
    }
}

impl From<FusionQuat> for crate::types::Quat {
    fn from(q: FusionQuat) -> Self {
        nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            f64::from(q.w),
            f64::from(q.x),
            f64::from(q.y),
            f64::from(q.z),
        ))
    }
}

/// Why a sample was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum FusionError {
    /// A reading contained NaN or an infinity.
    NonFinite,
    /// The accelerometer or magnetometer vector had zero norm.
    ZeroNorm,
    /// A gyro or accelerometer component reached its saturation limit.
    Saturated,
    /// The configuration or the sample period is not finite and positive.
    InvalidConfig,
}

impl core::fmt::Display for FusionError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::NonFinite => "sample contains NaN or infinity",
            Self::ZeroNorm => "sample vector has zero norm",
            Self::Saturated => "sample reached the sensor's saturation limit",
            Self::InvalidConfig => "fusion configuration or sample period is invalid",
        })
    }
}

impl core::error::Error for FusionError {}

/// Status flags of the filter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct FusionFlags {
    /// The sensor is at rest (gyro and accelerometer steady for `rest_min_secs`).
    pub rest: bool,
    /// The current magnetic field is rejected as disturbed; heading follows the gyro.
    pub mag_disturbed: bool,
    /// The inclination has been set from a first valid accelerometer window. Before that,
    /// from the first valid sample on, the outputs hold the inclination of that one sample
    /// (rough in motion, but never the identity start).
    pub initialized: bool,
    /// The heading has been set from a first magnetometer sample.
    pub heading_initialized: bool,
    /// The gyro bias estimate has had enough rest or motion to be trusted.
    pub bias_converged: bool,
    /// The last sample passed to an update was rejected (state left unchanged).
    pub last_sample_rejected: bool,
}

/// Parameters of the filter. [`FusionConfig::DEFAULT`] is one set for all motions; it is
/// what `ubk eval fusion` scores on the BROAD trials (with the magnetometer lag and the gyro
/// scale of BROAD's hardware measured from its IMU readings). None of the defaults was fitted to a
/// reference orientation: the two time constants are the VQF paper's published values, the
/// thresholds are physical bounds stated with each field.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct FusionConfig {
    /// Time constant of the accelerometer low-pass in the quasi-inertial frame (s).
    /// Longer rejects linear acceleration better, shorter follows gyro drift faster.
    /// Default 3, the value the VQF paper publishes for its own low-pass (not fitted here).
    pub tau_accel_secs: f32,
    /// Length of the accelerometer window between inclination corrections (s); also the rate
    /// of rest detection and motion bias updates. Default 0.025 (40 Hz): an odd number of
    /// samples at 200 Hz (5) and at BROAD's 286 Hz (7), so one sample is the window's
    /// middle and no two orientations need averaging.
    pub correction_period_secs: f32,
    /// How much later the accelerometer reading describes the motion than the gyro reading
    /// of the same sample, e.g. from the accelerometer's internal filter (s). The window mean
    /// is rotated with the orientation of that earlier instant. Default 0 (sensors sampled
    /// together, as on ubk's boards); [`lag::SensorLagEstimator`] measures lags from a
    /// recording.
    pub accel_lag_secs: f32,
    /// How much later the magnetometer reading describes the motion than the gyro reading of
    /// the same instant (s); the reading is rotated with the orientation of that many samples
    /// before (at most 4). Default 0; [`lag::SensorLagEstimator`] measures it from a
    /// recording (on BROAD's hardware about 10.6 ms, three samples).
    pub mag_lag_secs: f32,
    /// Time constant of the heading correction from the magnetometer (s). Default 9, the
    /// value the VQF paper publishes for its own heading correction (not fitted here).
    pub tau_heading_secs: f32,
    /// Time constant with which tilt corrections in motion are integrated into the gyro bias
    /// (s); 0 disables motion bias estimation. Default 400.
    pub motion_bias_tau_secs: f32,
    /// Time constant of the bias update from the low-passed gyro at rest (s). Default 1.0.
    pub rest_bias_tau_secs: f32,
    /// Largest gyro bias the estimate may take, per axis (rad/s). Default 2°/s.
    pub bias_max_rad_s: f32,
    /// Rest: largest deviation of the gyro from its low-pass, and largest low-passed rate
    /// (rad/s). Default 2°/s.
    pub rest_gyro_rad_s: f32,
    /// Rest: largest deviation of the accelerometer from its low-pass (m/s²). Default 0.5.
    pub rest_accel_m_s2: f32,
    /// Rest: the conditions must hold this long (s). Default 1.5.
    pub rest_min_secs: f32,
    /// Rest: time constant of the gyro and accelerometer low-passes (s). Default 0.5.
    pub rest_filter_tau_secs: f32,
    /// Magnetic disturbance: largest relative deviation of the field norm from the
    /// reference. Default 0.1.
    pub mag_norm_tol: f32,
    /// Magnetic disturbance: largest deviation of the dip angle from the reference (rad).
    /// Default 10°.
    pub mag_dip_tol_rad: f32,
    /// Time constant of the short low-pass on the current field's norm and dip (s).
    /// Default 0.05.
    pub mag_current_tau_secs: f32,
    /// Time constant with which the reference field follows accepted fields (s). Default 20.
    pub mag_reference_tau_secs: f32,
    /// A field must be accepted this long before it corrects heading (s). Default 0.5.
    pub mag_min_undisturbed_secs: f32,
    /// A steady disturbed field becomes the new reference after this long (s). Default 20.
    pub mag_new_field_secs: f32,
    /// ...provided the sensor turned at least this much meanwhile (rad). Default 20 rad.
    pub mag_new_field_min_turn_rad: f32,
    /// Gyro saturation: a component at or above this magnitude rejects the sample (rad/s).
    /// Default 2000°/s.
    pub gyro_saturation_rad_s: f32,
    /// Accelerometer saturation: a component at or above this magnitude rejects the sample
    /// (m/s²). Default 16 g (the ADXL345's full-resolution range).
    pub accel_saturation_m_s2: f32,
}

const DEG: f32 = core::f32::consts::PI / 180.0;

/// Windows whose tilt corrections are summed before one motion bias update.
const MOTION_BIAS_WINDOWS: u8 = 5;

/// The shortest time constant of the motion bias estimate, in accelerometer low-pass time
/// constants: the bias loop must be slower than the low-pass it reads, or it takes up linear
/// accelerations as bias. Measured (research/fusion-coldstart): 2 does best on BROAD trials
/// cut to start in motion and on simulated slow swings together; 0.5 gains on the swings but
/// loses on BROAD's hand-held motion, 3 the reverse.
const MOTION_BIAS_START_TAUS: f32 = 2.0;

/// Start-up of the heading correction: its time constant is this many times the seconds
/// since the first magnetometer sample set the heading, until that reaches
/// [`FusionConfig::tau_heading_secs`] (at 18 s with the defaults). Measured
/// (research/fusion-coldstart, BROAD cold starts in motion, first 5 s, 9D total): 1 (the
/// running mean) 14.88°, 0.8 14.74°, 0.65 14.71°, 0.5 14.78°, 0.33 15.07°, 0.25 15.32°; on the
/// trials cut to start in motion (whole takes) 0.5 is best of these (4.95° against 5.43° for
/// the running mean).
const HEADING_START_TAU_PER_SEC: f32 = 0.5;

impl FusionConfig {
    /// The documented defaults (see each field).
    pub const DEFAULT: Self = Self {
        tau_accel_secs: 3.0,
        correction_period_secs: 0.025,
        accel_lag_secs: 0.0,
        mag_lag_secs: 0.0,
        tau_heading_secs: 9.0,
        motion_bias_tau_secs: 400.0,
        rest_bias_tau_secs: 1.0,
        bias_max_rad_s: 2.0 * DEG,
        rest_gyro_rad_s: 2.0 * DEG,
        rest_accel_m_s2: 0.5,
        rest_min_secs: 1.5,
        rest_filter_tau_secs: 0.5,
        mag_norm_tol: 0.1,
        mag_dip_tol_rad: 10.0 * DEG,
        mag_current_tau_secs: 0.05,
        mag_reference_tau_secs: 20.0,
        mag_min_undisturbed_secs: 0.5,
        mag_new_field_secs: 20.0,
        mag_new_field_min_turn_rad: 20.0,
        gyro_saturation_rad_s: 2000.0 * DEG,
        accel_saturation_m_s2: 16.0 * 9.80665,
    };

    fn is_valid(&self) -> bool {
        let positive = [
            self.tau_accel_secs,
            self.correction_period_secs,
            self.tau_heading_secs,
            self.rest_bias_tau_secs,
            self.rest_gyro_rad_s,
            self.rest_accel_m_s2,
            self.rest_filter_tau_secs,
            self.mag_norm_tol,
            self.mag_dip_tol_rad,
            self.mag_current_tau_secs,
            self.mag_reference_tau_secs,
            self.gyro_saturation_rad_s,
            self.accel_saturation_m_s2,
        ];
        let non_negative = [
            self.accel_lag_secs,
            self.mag_lag_secs,
            self.motion_bias_tau_secs,
            self.bias_max_rad_s,
            self.rest_min_secs,
            self.mag_min_undisturbed_secs,
            self.mag_new_field_secs,
            self.mag_new_field_min_turn_rad,
        ];
        positive.iter().all(|v| v.is_finite() && *v > 0.0)
            && non_negative.iter().all(|v| v.is_finite() && *v >= 0.0)
            && self.mag_dip_tol_rad < 0.5 * core::f32::consts::PI
    }
}

impl Default for FusionConfig {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Coefficients derived once from the configuration and the sample period.
#[derive(Debug, Clone, Copy)]
struct Coefficients {
    dt_secs: f32,
    /// Samples per accelerometer window.
    window_len: u16,
    window_secs: f32,
    inv_window_len: f32,
    /// The window's accelerometer mean is rotated with the orientation after sample
    /// `mid_first` of the window, averaged with that after `mid_second` if they differ.
    mid_first: u16,
    mid_second: u16,
    /// The magnetometer is rotated with the orientation this many samples back (0..=4).
    mag_lag_samples: u8,
    /// Second-order Butterworth low-pass (per window) for the accelerometer in the world
    /// frame.
    accel_filter: Biquad,
    /// Gain per window from tilt correction (rad) to bias (rad/s); 0 disables.
    k_motion_bias: f32,
    k_rest_filter: f32,
    k_rest_bias: f32,
    rest_gyro_sq: f32,
    rest_accel_sq: f32,
    /// Windows of steady low-pass before motion bias estimation starts.
    warmup_windows: u32,
    /// Seconds of motion the bias estimate counts as having had when motion bias estimation
    /// starts (its start-up gain is `1/(this + motion seconds)`).
    motion_bias_start_secs: f32,
    heading: HeadingParams,
}

/// The orientation filter. Construct with [`Fusion::new`]; feed [`Fusion::update_imu`] at the
/// sampling rate and [`Fusion::update_mag`] whenever a magnetometer sample exists.
#[derive(Debug, Clone, Copy)]
pub struct Fusion {
    config: FusionConfig,
    c: Coefficients,
    /// `world6_from_sensor`: inclination corrected, heading from the gyro only.
    q6: Q,
    /// `q6` after the last samples, newest first (the magnetometer may describe an earlier
    /// instant than the latest gyro sample).
    q6_history: [Q; 4],
    /// `q6` at the middle of the current window (rotates the window's mean accelerometer).
    q6_mid: Q,
    heading: Heading,
    bias: V3,
    /// During start-up: running mean of the accelerometer in the 6D world frame (m/s²).
    accel_mean: V3,
    /// Afterwards: the two state vectors of the accelerometer low-pass (6D world frame).
    accel_state: [V3; 2],
    /// Sums over the current window: accelerometer and gyro in the sensor frame.
    accel_sum: V3,
    gyro_sum: V3,
    window_fill: u16,
    /// Windows seen since the first (for the 1/n start of the low-pass).
    windows: u32,
    rest: RestDetector,
    /// Tilt corrections (quaternion x, y) summed for the next motion bias update, and the
    /// windows summed so far.
    bias_corr_world: [f32; 2],
    bias_windows: u8,
    rest_secs_total: f32,
    motion_secs_total: f32,
    /// Rotation (rad, as the L1 norm of the rotation vector: within √3 of the angle, without
    /// a square root) since the last magnetometer sample, and IMU samples since then.
    turn_since_mag: f32,
    samples_since_mag: u32,
    flags: FusionFlags,
}

impl Fusion {
    /// A filter with `config` for IMU samples every `sample_period_secs` (the gyro and
    /// accelerometer rate). No allocation; the value can live in a `static` cell.
    pub fn new(config: FusionConfig, sample_period_secs: f32) -> Result<Self, FusionError> {
        if !config.is_valid() || !sample_period_secs.is_finite() || sample_period_secs <= 0.0 {
            return Err(FusionError::InvalidConfig);
        }
        let dt = sample_period_secs;
        let len_f = libm::roundf(config.correction_period_secs / dt);
        let window_len = if len_f < 1.0 {
            1
        } else if len_f > 1000.0 {
            1000
        } else {
            len_f as u16
        };
        let window_secs = f32::from(window_len) * dt;
        // Position (in samples, 1..=n) of the instant the window mean describes, to the
        // nearest half sample.
        let mid = 0.5 * (f32::from(window_len) + 1.0) - config.accel_lag_secs / dt;
        let half_steps = libm::roundf(2.0 * mid);
        let half_steps = if half_steps < 2.0 {
            2.0
        } else if half_steps > 2.0 * f32::from(window_len) {
            2.0 * f32::from(window_len)
        } else {
            half_steps
        };
        let mid_first = (half_steps as u16) / 2;
        let mid_second = (half_steps as u16).div_ceil(2);
        let accel_filter = Biquad::butterworth(config.tau_accel_secs, window_secs);
        let k_motion_bias = if config.motion_bias_tau_secs > 0.0 {
            1.0 / config.motion_bias_tau_secs
        } else {
            0.0
        };
        let c = Coefficients {
            dt_secs: dt,
            window_len,
            window_secs,
            inv_window_len: 1.0 / f32::from(window_len),
            mid_first,
            mid_second,
            mag_lag_samples: {
                let n = libm::roundf(config.mag_lag_secs / dt);
                if n > 4.0 { 4 } else { n as u8 }
            },
            accel_filter,
            k_motion_bias,
            k_rest_filter: 1.0 - libm::expf(-window_secs / config.rest_filter_tau_secs),
            k_rest_bias: 1.0 - libm::expf(-window_secs / config.rest_bias_tau_secs),
            rest_gyro_sq: config.rest_gyro_rad_s * config.rest_gyro_rad_s,
            rest_accel_sq: config.rest_accel_m_s2 * config.rest_accel_m_s2,
            warmup_windows: libm::ceilf(config.tau_accel_secs / window_secs) as u32,
            motion_bias_start_secs: MOTION_BIAS_START_TAUS * config.tau_accel_secs,
            heading: HeadingParams {
                inv_tau: 1.0 / config.tau_heading_secs,
                inv_current_tau: 1.0 / config.mag_current_tau_secs,
                inv_reference_tau: 1.0 / config.mag_reference_tau_secs,
                norm_tol: config.mag_norm_tol,
                sin_dip_tol: libm::sinf(config.mag_dip_tol_rad),
                min_undisturbed_secs: config.mag_min_undisturbed_secs,
                new_field_secs: config.mag_new_field_secs,
                new_field_min_turn_rad: config.mag_new_field_min_turn_rad,
                start_tau_per_sec: HEADING_START_TAU_PER_SEC,
            },
        };
        Ok(Self {
            config,
            c,
            q6: Q_IDENTITY,
            q6_mid: Q_IDENTITY,
            q6_history: [Q_IDENTITY; 4],
            heading: Heading::new(),
            bias: [0.0; 3],
            accel_mean: [0.0; 3],
            accel_state: [[0.0; 3]; 2],
            accel_sum: [0.0; 3],
            gyro_sum: [0.0; 3],
            window_fill: 0,
            windows: 0,
            rest: RestDetector::new(),
            bias_corr_world: [0.0; 2],
            bias_windows: 0,
            rest_secs_total: 0.0,
            motion_secs_total: 0.0,
            turn_since_mag: 0.0,
            samples_since_mag: 0,
            flags: FusionFlags::default(),
        })
    }

    /// The configuration this filter runs with.
    pub fn config(&self) -> &FusionConfig {
        &self.config
    }

    /// The sample period given to [`Fusion::new`] (s).
    pub fn sample_period_secs(&self) -> f32 {
        self.c.dt_secs
    }

    /// One gyro (rad/s) and accelerometer (m/s², specific force: +9.81 along the sensor's
    /// up axis at rest) sample, both in the sensor frame, at the sampling rate.
    ///
    /// On error the sample is ignored entirely (the state is as before the call) and
    /// [`FusionFlags::last_sample_rejected`] is set.
    pub fn update_imu(
        &mut self,
        gyro_rad_s: [f32; 3],
        accel_m_s2: [f32; 3],
    ) -> Result<(), FusionError> {
        if let Err(e) = self
            .check_gyro(&gyro_rad_s)
            .and_then(|()| check_vector(&accel_m_s2, self.config.accel_saturation_m_s2))
        {
            self.flags.last_sample_rejected = true;
            return Err(e);
        }
        self.flags.last_sample_rejected = false;
        self.integrate_gyro(&gyro_rad_s);
        if self.windows < self.c.warmup_windows {
            self.start_tilt(&accel_m_s2);
        }

        for i in 0..3 {
            self.accel_sum[i] += accel_m_s2[i];
            self.gyro_sum[i] += gyro_rad_s[i];
        }
        self.window_fill += 1;
        // The window's mean belongs to its middle instant, less the accelerometer's lag
        // behind the gyro: the orientation after sample `mid_at` (halves average two).
        if self.window_fill == self.c.mid_first {
            self.q6_mid = self.q6;
        }
        if self.window_fill == self.c.mid_second && self.c.mid_second != self.c.mid_first {
            let m = &self.q6_mid;
            let q = &self.q6;
            self.q6_mid = quat::renormalize(&[
                0.5 * (m[0] + q[0]),
                0.5 * (m[1] + q[1]),
                0.5 * (m[2] + q[2]),
                0.5 * (m[3] + q[3]),
            ]);
        }
        if self.window_fill >= self.c.window_len {
            self.end_window();
        }
        Ok(())
    }

    /// One gyro sample (rad/s) without an accelerometer reading, e.g. when the
    /// accelerometer saturated: the strapdown goes on, nothing is corrected.
    pub fn update_gyro(&mut self, gyro_rad_s: [f32; 3]) -> Result<(), FusionError> {
        if let Err(e) = self.check_gyro(&gyro_rad_s) {
            self.flags.last_sample_rejected = true;
            return Err(e);
        }
        self.flags.last_sample_rejected = false;
        self.integrate_gyro(&gyro_rad_s);
        Ok(())
    }

    /// One magnetometer sample in the sensor frame, in any unit (only its direction, and
    /// its norm relative to earlier samples, are used). Call it whenever one exists, at any
    /// rate up to the IMU rate, after the `update_imu` of the same instant.
    pub fn update_mag(&mut self, mag: [f32; 3]) -> Result<(), FusionError> {
        if let Err(e) = check_vector(&mag, f32::INFINITY) {
            self.flags.last_sample_rejected = true;
            return Err(e);
        }
        self.flags.last_sample_rejected = false;
        if !self.flags.initialized {
            // Heading needs an inclination to be measured against: that of a whole window
            // (a single sample's would also bias the field's learned dip angle).
            return Ok(());
        }
        let samples = if self.samples_since_mag == 0 {
            1
        } else {
            self.samples_since_mag
        };
        let dt = samples as f32 * self.c.dt_secs;
        let turn = self.turn_since_mag;
        self.samples_since_mag = 0;
        self.turn_since_mag = 0.0;
        let q_then = match self.c.mag_lag_samples {
            0 => &self.q6,
            n => &self.q6_history[usize::from(n - 1)],
        };
        let mag_in_6d = quat::rotate(q_then, &mag);
        let inclination_settled = self.windows >= self.c.warmup_windows;
        self.heading
            .update(&mag_in_6d, dt, turn, inclination_settled, &self.c.heading);
        self.flags.mag_disturbed = self.heading.disturbed;
        self.flags.heading_initialized = self.heading.initialized;
        Ok(())
    }

    /// `world_from_sensor` with heading from the magnetometer (9D), ENU.
    pub fn world_from_sensor(&self) -> FusionQuat {
        let h = [self.heading.q[0], 0.0, 0.0, self.heading.q[1]];
        FusionQuat::from_q(&quat::mul(&h, &self.q6))
    }

    /// `world_from_sensor` without the magnetometer (6D): inclination as in 9D, heading
    /// from the gyro only (arbitrary origin).
    pub fn world_from_sensor_6d(&self) -> FusionQuat {
        FusionQuat::from_q(&self.q6)
    }

    /// The current gyro bias estimate in the sensor frame (rad/s), already subtracted from
    /// the gyro readings.
    pub fn gyro_bias_rad_s(&self) -> [f32; 3] {
        self.bias
    }

    /// Status flags.
    pub fn flags(&self) -> FusionFlags {
        self.flags
    }

    fn check_gyro(&self, g: &[f32; 3]) -> Result<(), FusionError> {
        if !(g[0].is_finite() && g[1].is_finite() && g[2].is_finite()) {
            return Err(FusionError::NonFinite);
        }
        let lim = self.config.gyro_saturation_rad_s;
        if g.iter().any(|v| *v >= lim || *v <= -lim) {
            return Err(FusionError::Saturated);
        }
        Ok(())
    }

    fn integrate_gyro(&mut self, gyro: &V3) {
        let dt = self.c.dt_secs;
        let theta = [
            (gyro[0] - self.bias[0]) * dt,
            (gyro[1] - self.bias[1]) * dt,
            (gyro[2] - self.bias[2]) * dt,
        ];
        let dq = quat::exp_rotation(&theta);
        self.q6_history = [
            self.q6,
            self.q6_history[0],
            self.q6_history[1],
            self.q6_history[2],
        ];
        // No renormalisation here: a product of unit quaternions drifts from unit norm by
        // about 1e-7 per step, and the tilt correction at the end of every window
        // renormalises.
        self.q6 = quat::mul(&self.q6, &dq);
        self.samples_since_mag = self.samples_since_mag.saturating_add(1);
    }

    /// End of an accelerometer window: low-pass in the world frame, tilt correction, rest
    /// detection and bias estimation.
    fn end_window(&mut self) {
        let inv = self.c.inv_window_len;
        let accel = [
            self.accel_sum[0] * inv,
            self.accel_sum[1] * inv,
            self.accel_sum[2] * inv,
        ];
        let gyro = [
            self.gyro_sum[0] * inv,
            self.gyro_sum[1] * inv,
            self.gyro_sum[2] * inv,
        ];
        self.accel_sum = [0.0; 3];
        self.gyro_sum = [0.0; 3];
        let turn =
            abs(gyro[0] - self.bias[0]) + abs(gyro[1] - self.bias[1]) + abs(gyro[2] - self.bias[2]);
        self.turn_since_mag += turn * self.c.window_secs;
        self.window_fill = 0;

        if quat::dot(&accel, &accel) <= 0.0 {
            // The mean of valid samples can cancel to zero only in a pathological window.
            return;
        }

        // Rest detection and the bias at rest.
        let at_rest = self.rest.update(
            &gyro,
            &accel,
            self.c.k_rest_filter,
            self.c.window_secs,
            self.c.rest_gyro_sq,
            self.c.rest_accel_sq,
            self.config.rest_min_secs,
        );
        self.flags.rest = at_rest;
        if at_rest {
            for i in 0..3 {
                self.bias[i] += self.c.k_rest_bias * (self.rest.gyro_lp[i] - self.bias[i]);
            }
            self.clip_bias();
            self.rest_secs_total += self.c.window_secs;
        }

        // The window's mean accelerometer in the 6D world frame, low-passed there: a running
        // mean for the first `tau_accel` seconds (fast start), then the Butterworth filter
        // started from that mean.
        let accel_world = quat::rotate(&self.q6_mid, &accel);
        self.windows = self.windows.saturating_add(1);
        let f = &self.c.accel_filter;
        let lp = if self.windows <= self.c.warmup_windows {
            // During start-up the mean is kept sample by sample (`start_tilt`), in the frame
            // as it was turned meanwhile, and is already up: this window adds nothing.
            if self.windows == self.c.warmup_windows {
                self.accel_state = f.steady_state(&self.accel_mean);
            }
            self.accel_mean
        } else {
            f.step(&mut self.accel_state, &accel_world)
        };

        // Tilt correction: the smallest rotation taking the low-passed vector onto +z; the
        // filter's state turns with the frame (the filter is linear and the same on every
        // axis, so this equals having filtered the turned inputs).
        let Some(corr) = quat::align_to_z(&lp) else {
            // Exactly upside down (or zero): turn by π about x and try again next window.
            let flip = [0.0, 1.0, 0.0, 0.0];
            self.q6 = quat::mul(&flip, &self.q6);
            self.turn_filter_state(&flip);
            return;
        };
        self.q6 = quat::renormalize(&quat::mul(&corr, &self.q6));
        if !quat::is_small_tilt(&corr) {
            // A large correction (start-up): the stored past orientations predate it and
            // would mislead the magnetometer; restart them from now. Small steady
            // corrections (< 0.1°) are left out of them on purpose: a few samples old, they
            // change a heading measurement by far less than its noise.
            self.q6_history = [self.q6; 4];
        }
        self.turn_filter_state(&corr);
        self.flags.initialized = true;

        // Motion bias: a steady tilt correction is what a bias error leaves; in the sensor
        // frame it is integrated into the bias (sign: a correction c means the gyro read c
        // too little, i.e. the bias is c too large).
        // The corrections of `MOTION_BIAS_WINDOWS` windows are summed in the world frame and
        // mapped into the sensor frame once: the bias moves slowly, and this saves a
        // rotation in most windows.
        if !at_rest && self.c.k_motion_bias > 0.0 && self.windows > self.c.warmup_windows {
            self.bias_corr_world[0] += corr[1];
            self.bias_corr_world[1] += corr[2];
            self.bias_windows += 1;
            if self.bias_windows >= MOTION_BIAS_WINDOWS {
                let corr_world = [
                    2.0 * self.bias_corr_world[0],
                    2.0 * self.bias_corr_world[1],
                    0.0,
                ];
                let corr_sensor = quat::rotate_inv(&self.q6, &corr_world);
                // Until a rest or long motion has settled the bias, its gain starts higher and
                // falls as 1/t: the mean of the corrections so far, as if the corrections of
                // `motion_bias_start_secs` had already read zero. A board that starts in
                // motion (no rest to measure the bias) would otherwise carry its whole bias
                // for minutes, each °/s of it a steady tilt error of about 1.5°.
                let trust_secs = self.motion_secs_total + self.c.motion_bias_start_secs;
                let k = if self.flags.bias_converged || trust_secs * self.c.k_motion_bias >= 1.0 {
                    self.c.k_motion_bias
                } else {
                    1.0 / trust_secs
                };
                for (b, c) in self.bias.iter_mut().zip(&corr_sensor) {
                    *b -= k * c;
                }
                self.clip_bias();
                self.bias_corr_world = [0.0; 2];
                self.bias_windows = 0;
            }
            self.motion_secs_total += self.c.window_secs;
        }
        if self.rest_secs_total >= 3.0 * self.config.rest_bias_tau_secs
            || self.motion_secs_total >= 3.0 * self.config.motion_bias_tau_secs
        {
            self.flags.bias_converged = true;
        }
    }

    /// A sample of the low-pass start-up (its first `tau_accel` seconds): the running mean
    /// of the accelerometer samples so far, in the 6D frame, is turned up, sample by sample.
    /// Without it the outputs would be the identity start until the first window ends
    /// (7 samples at 286 Hz), off by up to 180° after a reboot in another pose, and each
    /// window would hold its predecessor's tilt while the mean's gain is still large (on
    /// BROAD cut to start in motion, the first 5 s score 5.83° against 5.91° window by
    /// window). Only the start-up pays for it; the steady state corrects once per window.
    fn start_tilt(&mut self, accel: &V3) {
        let up = quat::rotate(&self.q6, accel);
        let n = self.windows * u32::from(self.c.window_len) + u32::from(self.window_fill) + 1;
        let k = 1.0 / n as f32;
        for (m, a) in self.accel_mean.iter_mut().zip(&up) {
            *m += k * (a - *m);
        }
        // Exactly upside down (or a cancelled mean): left to the window's end, which turns
        // it over.
        if let Some(corr) = quat::align_to_z(&self.accel_mean) {
            self.q6 = quat::renormalize(&quat::mul(&corr, &self.q6));
            self.turn_history(&corr);
            self.accel_mean = quat::rotate(&corr, &self.accel_mean);
        }
    }

    /// Turns the stored past orientations by the tilt correction `corr` that turned `q6`:
    /// the magnetometer, read with one of them, then sees the corrected inclination at the
    /// instant its reading describes. (Restarting them from the new `q6` instead drops the
    /// lag compensation, which during the start-up's per-sample corrections meant several
    /// degrees of heading error per magnetometer sample at BROAD's fastest rotations.)
    fn turn_history(&mut self, corr: &Q) {
        for q in &mut self.q6_history {
            *q = quat::mul(corr, q);
        }
    }

    /// Turns the accelerometer low-pass state (mean or filter) by `q` with the 6D frame.
    fn turn_filter_state(&mut self, q: &Q) {
        if self.windows <= self.c.warmup_windows {
            self.accel_mean = quat::rotate(q, &self.accel_mean);
        } else {
            self.accel_state = [
                quat::turn_by_tilt(q, &self.accel_state[0]),
                quat::turn_by_tilt(q, &self.accel_state[1]),
            ];
        }
    }

    fn clip_bias(&mut self) {
        let m = self.config.bias_max_rad_s;
        for b in &mut self.bias {
            if *b > m {
                *b = m;
            } else if *b < -m {
                *b = -m;
            }
        }
    }
}

/// A second-order low-pass on 3-vectors (direct form II transposed), identical on each axis.
#[derive(Debug, Clone, Copy)]
struct Biquad {
    b0: f32,
    b1: f32,
    b2: f32,
    a1: f32,
    a2: f32,
}

impl Biquad {
    /// Butterworth low-pass with cut-off frequency `√2 / (2π tau)`, by the bilinear transform
    /// with pre-warping, for a step of `dt_secs`. Above the cut-off it attenuates 40 dB per
    /// decade (a first-order filter only 20), which is what keeps the strong, zero-mean
    /// linear accelerations of a moving body out of the inclination.
    fn butterworth(tau_secs: f32, dt_secs: f32) -> Self {
        let fc = core::f32::consts::SQRT_2 / (2.0 * core::f32::consts::PI * tau_secs);
        let k = libm::tanf(core::f32::consts::PI * fc * dt_secs);
        let r2 = core::f32::consts::SQRT_2;
        let norm = 1.0 / (1.0 + r2 * k + k * k);
        let b0 = k * k * norm;
        Self {
            b0,
            b1: 2.0 * b0,
            b2: b0,
            a1: 2.0 * (k * k - 1.0) * norm,
            a2: (1.0 - r2 * k + k * k) * norm,
        }
    }

    /// The state in which a constant input `x` is passed through unchanged.
    fn steady_state(&self, x: &V3) -> [V3; 2] {
        let g1 = 1.0 - self.b0;
        let g2 = self.b2 - self.a2;
        [
            [g1 * x[0], g1 * x[1], g1 * x[2]],
            [g2 * x[0], g2 * x[1], g2 * x[2]],
        ]
    }

    /// One step: filters `x`, updates `state`, returns the output.
    fn step(&self, state: &mut [V3; 2], x: &V3) -> V3 {
        let mut y = [0.0; 3];
        for i in 0..3 {
            y[i] = self.b0 * x[i] + state[0][i];
            state[0][i] = self.b1 * x[i] - self.a1 * y[i] + state[1][i];
            state[1][i] = self.b2 * x[i] - self.a2 * y[i];
        }
        y
    }
}

/// `|x|` without a float call (clears the sign bit: identical on every target).
fn abs(x: f32) -> f32 {
    f32::from_bits(x.to_bits() & 0x7fff_ffff)
}

/// Finite, non-zero and below `saturation` in every component.
fn check_vector(v: &[f32; 3], saturation: f32) -> Result<(), FusionError> {
    if !(v[0].is_finite() && v[1].is_finite() && v[2].is_finite()) {
        return Err(FusionError::NonFinite);
    }
    if v.iter().any(|c| *c >= saturation || *c <= -saturation) {
        return Err(FusionError::Saturated);
    }
    if v[0] == 0.0 && v[1] == 0.0 && v[2] == 0.0 {
        return Err(FusionError::ZeroNorm);
    }
    Ok(())
}
