//! The offline smoother: per-frame IK solutions fused over a whole take with a motion prior.
//!
//! # Measurement model: the IK's own least-squares solution
//!
//! Per frame the IK (§II.B, eqs. (7)–(12)) returns the least-squares joint variables `q̂_k` of
//! one block (the waist, or one arm's `(q_s, q_e)`). To first order `q̂_k = q_k + J⁺ r`, with
//! `r` the orientation residuals of eq. (10), so `q̂_k` *is* the frame's measurement of `q_k`,
//! with covariance `R_k = J⁺ Σ_r J⁺ᵀ`. With every sensor's orientation perturbed on the right,
//! `world_from_sensor · exp(n)`, `n ~ N(0, σ² I)` (σ rad per axis, the same for each sensor):
//!
//! * **Arm.** The measured `A_u = torso_from_upper_arm` carries the torso's noise as well as
//!   the upper arm's: `r_u = n_u − A_uᵀ n_t`, `r_f = n_f − A_fᵀ n_t`, so
//!   `Σ_r = σ² [[2I, E], [Eᵀ, 2I]]` with `E = exp(q_e a)`. With the factorisation of [`crate::ik`]
//!   (`J = J' · diag(J_r(q_s), 1)`, `J'ᵀJ' = [[2I, a], [aᵀ, 1]]`), `J'ᵀ Σ_r J' = σ² [[6I, 3a],
//!   [3aᵀ, 2]]` is constant too, and
//!
//!   ```text
//!   R_k = σ² D C Dᵀ,   D = diag(J_r⁻¹(q̂_s), 1),
//!   C = [[1.5 I + 0.5 a aᵀ, −a], [−aᵀ, 2]]          (the body-coordinate covariance)
//!   ```
//!
//!   ([`arm_covariance`]). Orientation-only IK has no singularity (see [`crate::ik`]): `C` is
//!   always positive definite, and `D` is bounded for `|q_s| < 2π`.
//! * **Waist**, eq. (12): `q̂_w = log(world_from_pelvisᵀ · world_from_torso)`, so
//!   `R_k = 2σ² J_r⁻¹(q̂_w) J_r⁻ᵀ(q̂_w)` ([`waist_covariance`]).
//!
//! # Motion prior: white-noise acceleration per variable
//!
//! The state is `x = (q, q̇)` of one block (`N` = 3 or 4 variables); between frames `dt`
//! apart, `x_{k+1} = F x_k + w`, `F = [[I, dt I], [0, I]]`, and `w` the integral of white
//! acceleration of spectral density `q_a` (rad²/s³) per variable:
//! `Q = q_a [[dt³/3 I, dt²/2 I], [dt²/2 I, dt I]]`.
//!
//! `q_a` is not fitted to any data: it is a physiological bound ([`ACCEL_PSD_RAD2_S3`]). Under
//! this prior a joint's velocity changes over a time `τ` by `√(q_a τ)` (one σ). Fast voluntary
//! arm movements reach joint speeds of 5–10 rad/s, and reverse in no less than about 0.1 s
//! (voluntary motion has no content above about 10 Hz). Allowing a 10 rad/s change in 0.1 s
//! at one σ gives `q_a = (10 rad/s)² / 0.1 s = 1000 rad²/s³`: generous, so that the fastest
//! human motion is not smoothed away, and still well below what white sensor noise looks like
//! at 100–200 Hz (the smoother's cut-off is `ω_c ≈ (q_a / (σ² dt))^{1/4}`, e.g. ≈ 18 Hz for
//! 2° at 200 Hz: far above the motion's content and far below the noise's).
//!
//! # Rauch–Tung–Striebel smoother
//!
//! A Kalman filter runs forward over each segment (measurement `z_k = q̂_k`, `H = [I 0]`):
//!
//! ```text
//! predict:  x⁻ = F x,  P⁻ = F P Fᵀ + Q
//! update:   S = P⁻_qq + R_k,  K = P⁻ Hᵀ S⁻¹,  x = x⁻ + K (z_k − x⁻_q),
//!           P_qq = R_k S⁻¹ P⁻_qq (= P⁻_qq − P⁻_qq S⁻¹ P⁻_qq, better conditioned),
//!           P_qq̇ = P⁻_qq̇ − K_q P⁻_qq̇,  P_q̇q̇ = P⁻_q̇q̇ − K_q̇ P⁻_qq̇
//! ```
//!
//! and the backward pass fuses the future: `G_k = P_k Fᵀ (P⁻_{k+1})⁻¹`,
//! `x^s_k = x_k + G_k (x^s_{k+1} − x⁻_{k+1})`, `P^s_k = P_k + G_k (P^s_{k+1} − P⁻_{k+1}) G_kᵀ`.
//! Everything is done in `N × N` blocks (`P⁻⁻¹` by its Schur complement), allocation-free.
//! The segment starts from its first measurement with zero velocity of variance
//! [`INITIAL_SPEED_RAD_S`]².
//!
//! # Gaps, flags, wrap
//!
//! * A frame without a (finite, positive-definite) measurement — a gap, a refused solve — is
//!   predicted and smoothed through, with no update.
//! * Measured frames more than [`SmootherConfig::max_gap_secs`] apart, time going backwards, or
//!   a non-finite time end a segment: the next one starts afresh. Frames outside every
//!   segment's first-to-last measurement get no estimate ([`Smoothed::estimated`] false): the
//!   caller keeps its per-frame value there.
//! * Exponential coordinates are ambiguous near `|q_s| = π`: the caller unwraps the per-frame
//!   solutions onto one continuous branch first ([`unwrap_rotvec`], [`unwrap_angle`]) and
//!   wraps the smoothed ones back ([`wrap_rotvec`]).
//!
//! # The noise σ, measured from the take
//!
//! σ comes from the per-frame solutions themselves: the second difference
//! `d_k = q̂_{k+1} − 2 q̂_k + q̂_{k−1}` of white noise has covariance `6 R_k`, while smooth motion
//! contributes only `q̈ dt²` (0.025° at 10 rad/s² and 200 Hz) and slowly varying (drift-like)
//! errors even less. Whitened by `R_k = σ² D C Dᵀ` ([`arm_whitened`], [`waist_whitened`]) every
//! component of `d_k` is `N(0, 6σ²)`, and σ is their median absolute value over the take
//! divided by `0.6745 √6` ([`sigma_from_whitened`]): robust to the few frames where motion or a
//! glitch dominates. Drift-like errors leave σ small, so the smoother then follows the
//! per-frame solution (no worse than it); fusion output whose noise is correlated in time
//! looks smoother than it is, which also errs on the side of the per-frame solution.

pub mod fixed_lag;

use crate::kinematics::JointVariables;
use crate::math;
use crate::so3;
use crate::types::{Mat3, Vec3};
use core::f64::consts::PI;
use core::fmt;
use nalgebra::{Matrix4, SMatrix, SVector, Vector4};

/// The prior's acceleration spectral density per joint variable, rad²/s³: a joint's velocity
/// may change by 10 rad/s within 0.1 s at one σ (module docs).
pub const ACCEL_PSD_RAD2_S3: f64 = 1000.0;

/// The prior's speed at the start of a segment, rad/s (one σ): the fast end of voluntary
/// joint speeds.
pub const INITIAL_SPEED_RAD_S: f64 = 10.0;

/// The smallest σ used (rad): far below any sensor's noise; keeps `R_k` positive definite on
/// noise-free input.
pub const MIN_SIGMA_RAD: f64 = 1e-7;

/// Smoother settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmootherConfig {
    /// Acceleration spectral density of the motion prior, rad²/s³ per variable.
    pub accel_psd_rad2_s3: f64,
    /// Longest time between two measured frames bridged by the prior, s; a longer gap
    /// restarts the smoother.
    pub max_gap_secs: f64,
}

impl Default for SmootherConfig {
    fn default() -> Self {
        Self {
            accel_psd_rad2_s3: ACCEL_PSD_RAD2_S3,
            max_gap_secs: 0.25,
        }
    }
}

/// One frame's measurement of a block of `N` joint variables: the per-frame solution and its
/// covariance (rad²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement<const N: usize> {
    /// The per-frame IK solution (rad), unwrapped onto the take's branch.
    pub q: SVector<f64, N>,
    /// Its covariance, rad² ([`arm_covariance`], [`waist_covariance`]).
    pub cov: SMatrix<f64, N, N>,
}

/// One frame given to the smoother.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample<const N: usize> {
    /// Frame time, s. Only differences matter.
    pub t_secs: f64,
    /// The measurement, `None` for a gap or a refused solve.
    pub measurement: Option<Measurement<N>>,
}

/// One smoothed frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Smoothed<const N: usize> {
    /// Smoothed joint variables (rad, on the input's branch).
    pub q: SVector<f64, N>,
    /// Their covariance, rad².
    pub cov: SMatrix<f64, N, N>,
    /// False where the smoother has no estimate (outside every segment's measured span, or a
    /// numerical failure): `q` and `cov` are then zero and the caller keeps its own value.
    pub estimated: bool,
}

impl<const N: usize> Default for Smoothed<N> {
    fn default() -> Self {
        Self {
            q: SVector::zeros(),
            cov: SMatrix::zeros(),
            estimated: false,
        }
    }
}

/// The smoother's working memory for one frame (the caller allocates one per frame): the
/// filtered state. The backward pass recomputes each prediction from it (the prediction is a
/// deterministic function of the previous filtered state), which halves the memory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scratch<const N: usize> {
    filtered: State<N>,
}

impl<const N: usize> Default for Scratch<N> {
    fn default() -> Self {
        Self {
            filtered: State::zero(),
        }
    }
}

/// The slices given to [`smooth`] differ in length.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LengthMismatch {
    /// Samples given.
    pub samples: usize,
    /// Scratch entries given.
    pub scratch: usize,
    /// Output entries given.
    pub out: usize,
}

impl fmt::Display for LengthMismatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "smoother: {} samples but {} scratch and {} output entries",
            self.samples, self.scratch, self.out
        )
    }
}

impl core::error::Error for LengthMismatch {}

type M<const N: usize> = SMatrix<f64, N, N>;
type V<const N: usize> = SVector<f64, N>;

/// `(q, q̇)` and its covariance in `N × N` blocks (`vq` is `qvᵀ`).
#[derive(Debug, Clone, Copy, PartialEq)]
struct State<const N: usize> {
    q: V<N>,
    v: V<N>,
    qq: M<N>,
    qv: M<N>,
    vv: M<N>,
}

impl<const N: usize> State<N> {
    fn zero() -> Self {
        Self {
            q: V::zeros(),
            v: V::zeros(),
            qq: M::zeros(),
            qv: M::zeros(),
            vv: M::zeros(),
        }
    }

    fn predict(&self, dt: f64, psd: f64) -> Self {
        let i = M::<N>::identity();
        let qq = self.qq + (self.qv + self.qv.transpose()) * dt + self.vv * (dt * dt);
        Self {
            q: self.q + self.v * dt,
            v: self.v,
            qq: sym(&qq) + i * (psd * dt * dt * dt / 3.0),
            qv: self.qv + self.vv * dt + i * (psd * dt * dt / 2.0),
            vv: self.vv + i * (psd * dt),
        }
    }

    /// The update with one measurement; `None` if `S` is not positive definite.
    fn update(&self, m: &Measurement<N>) -> Option<Self> {
        let s = self.qq + m.cov;
        let s_inv = s.cholesky()?.inverse();
        let k_q = self.qq * s_inv;
        let k_v = self.qv.transpose() * s_inv;
        let y = m.q - self.q;
        let next = Self {
            q: self.q + k_q * y,
            v: self.v + k_v * y,
            qq: sym(&(m.cov * s_inv * self.qq)),
            qv: self.qv - k_q * self.qv,
            vv: sym(&(self.vv - k_v * self.qv)),
        };
        next.is_finite().then_some(next)
    }

    fn is_finite(&self) -> bool {
        let f = |m: &M<N>| m.iter().all(|x| x.is_finite());
        self.q.iter().chain(self.v.iter()).all(|x| x.is_finite())
            && f(&self.qq)
            && f(&self.qv)
            && f(&self.vv)
    }
}

fn sym<const N: usize>(m: &M<N>) -> M<N> {
    (m + m.transpose()) * 0.5
}

/// The inverse of the symmetric block matrix `[[a, b], [bᵀ, d]]` as `(i11, i12, i22)`, by the
/// Schur complement of `a`; `None` if it is not positive definite.
fn block_inverse<const N: usize>(a: &M<N>, b: &M<N>, d: &M<N>) -> Option<(M<N>, M<N>, M<N>)> {
    let a_inv = a.cholesky()?.inverse();
    let w = a_inv * b;
    let schur = sym(&(d - b.transpose() * w));
    let s_inv = schur.cholesky()?.inverse();
    let i12 = -(w * s_inv);
    let i11 = sym(&(a_inv - i12 * w.transpose()));
    Some((i11, i12, s_inv))
}

/// One backward (RTS) step: the smoothed state at `k` from the filtered one at `k`, the
/// prediction for `k + 1` and the smoothed state at `k + 1`. `None` on a numerical failure.
fn backward<const N: usize>(
    filtered: &State<N>,
    predicted: &State<N>,
    next: &State<N>,
    dt: f64,
) -> Option<State<N>> {
    let (i11, i12, i22) = block_inverse(&predicted.qq, &predicted.qv, &predicted.vv)?;
    // X = P Fᵀ, then G = X P⁻⁻¹.
    let x11 = filtered.qq + filtered.qv * dt;
    let x12 = filtered.qv;
    let x21 = filtered.qv.transpose() + filtered.vv * dt;
    let x22 = filtered.vv;
    let g11 = x11 * i11 + x12 * i12.transpose();
    let g12 = x11 * i12 + x12 * i22;
    let g21 = x21 * i11 + x22 * i12.transpose();
    let g22 = x21 * i12 + x22 * i22;
    let dq = next.q - predicted.q;
    let dv = next.v - predicted.v;
    let dqq = next.qq - predicted.qq;
    let dqv = next.qv - predicted.qv;
    let dvv = next.vv - predicted.vv;
    let y11 = g11 * dqq + g12 * dqv.transpose();
    let y12 = g11 * dqv + g12 * dvv;
    let y21 = g21 * dqq + g22 * dqv.transpose();
    let y22 = g21 * dqv + g22 * dvv;
    let s = State {
        q: filtered.q + g11 * dq + g12 * dv,
        v: filtered.v + g21 * dq + g22 * dv,
        qq: sym(&(filtered.qq + y11 * g11.transpose() + y12 * g12.transpose())),
        qv: filtered.qv + y11 * g21.transpose() + y12 * g22.transpose(),
        vv: sym(&(filtered.vv + y21 * g21.transpose() + y22 * g22.transpose())),
    };
    s.is_finite().then_some(s)
}

/// A measurement the smoother can use: finite, with a positive-definite covariance.
fn usable<const N: usize>(m: &Option<Measurement<N>>) -> Option<&Measurement<N>> {
    m.as_ref().filter(|m| {
        m.q.iter().chain(m.cov.iter()).all(|x| x.is_finite()) && m.cov.cholesky().is_some()
    })
}

/// Smooths one block of joint variables over a take (module docs): `out[k]` is the
/// smoothed value of `samples[k]`. `scratch` and `out` must be as long as `samples`.
/// Never NaN: frames it cannot estimate are marked [`Smoothed::estimated`] false.
pub fn smooth<const N: usize>(
    samples: &[Sample<N>],
    config: &SmootherConfig,
    scratch: &mut [Scratch<N>],
    out: &mut [Smoothed<N>],
) -> Result<(), LengthMismatch> {
    let n = samples.len();
    if scratch.len() != n || out.len() != n {
        return Err(LengthMismatch {
            samples: n,
            scratch: scratch.len(),
            out: out.len(),
        });
    }
    out.fill(Smoothed::default());
    let psd = if config.accel_psd_rad2_s3.is_finite() && config.accel_psd_rad2_s3 > 0.0 {
        config.accel_psd_rad2_s3
    } else {
        ACCEL_PSD_RAD2_S3
    };
    let max_gap = if config.max_gap_secs.is_nan() {
        0.0
    } else {
        config.max_gap_secs
    };
    // Segments: [first measured, last measured] with finite, non-decreasing times and no
    // longer gap between measurements than `max_gap`.
    let mut start: Option<usize> = None;
    let mut last: Option<(usize, f64)> = None;
    let mut prev_t = f64::NEG_INFINITY;
    for (i, s) in samples.iter().enumerate() {
        let t = s.t_secs;
        let broken = !t.is_finite() || t < prev_t;
        prev_t = if t.is_finite() { t } else { f64::NEG_INFINITY };
        let measured = t.is_finite() && usable(&s.measurement).is_some();
        let too_far = measured && last.is_some_and(|(_, tl)| t - tl > max_gap);
        if broken || too_far {
            if let (Some(a), Some((b, _))) = (start, last) {
                run_segment(samples, a, b, psd, scratch, out);
            }
            start = None;
            last = None;
        }
        if measured {
            start.get_or_insert(i);
            last = Some((i, t));
        }
    }
    if let (Some(a), Some((b, _))) = (start, last) {
        run_segment(samples, a, b, psd, scratch, out);
    }
    Ok(())
}

/// Filter and smooth `samples[a..=b]` (`a` and `b` measured, times finite and ordered).
fn run_segment<const N: usize>(
    samples: &[Sample<N>],
    a: usize,
    b: usize,
    psd: f64,
    scratch: &mut [Scratch<N>],
    out: &mut [Smoothed<N>],
) {
    let Some(first) = usable(&samples[a].measurement) else {
        return;
    };
    let speed_var = INITIAL_SPEED_RAD_S * INITIAL_SPEED_RAD_S;
    let mut state = State {
        q: first.q,
        v: V::zeros(),
        qq: first.cov,
        qv: M::zeros(),
        vv: M::identity() * speed_var,
    };
    scratch[a].filtered = state;
    for k in a + 1..=b {
        let dt = samples[k].t_secs - samples[k - 1].t_secs;
        let predicted = state.predict(dt, psd);
        state = usable(&samples[k].measurement)
            .and_then(|m| predicted.update(m))
            .unwrap_or(predicted);
        scratch[k].filtered = state;
    }
    let mut next = scratch[b].filtered;
    let mut next_ok = next.is_finite();
    put(&mut out[b], &next, next_ok);
    for k in (a..b).rev() {
        let dt = samples[k + 1].t_secs - samples[k].t_secs;
        let filtered = scratch[k].filtered;
        let smoothed = if next_ok {
            backward(&filtered, &filtered.predict(dt, psd), &next, dt)
        } else {
            None
        };
        // A numerical failure falls back to the filtered state (the past only).
        next = smoothed.unwrap_or(filtered);
        next_ok = next.is_finite();
        put(&mut out[k], &next, next_ok);
    }
}

fn put<const N: usize>(out: &mut Smoothed<N>, s: &State<N>, ok: bool) {
    *out = if ok {
        Smoothed {
            q: s.q,
            cov: s.qq,
            estimated: true,
        }
    } else {
        Smoothed::default()
    };
}

/// The arm's body-coordinate covariance `C` per σ² (module docs), for the hinge axis `a`.
fn arm_body_covariance(axis: &Vec3) -> Matrix4<f64> {
    let mut c = Matrix4::zeros();
    let css = Mat3::identity() * 1.5 + axis * axis.transpose() * 0.5;
    c.fixed_view_mut::<3, 3>(0, 0).copy_from(&css);
    c.fixed_view_mut::<3, 1>(0, 3).copy_from(&(-axis));
    c.fixed_view_mut::<1, 3>(3, 0)
        .copy_from(&(-axis.transpose()));
    c[(3, 3)] = 2.0;
    c
}

/// The covariance of one arm's per-frame solution `(q_s, q_e)` (rad²), `σ² D C Dᵀ` of the
/// module docs, for sensors of orientation noise `sigma_rad` per axis and the hinge axis
/// `elbow_axis` (unit, upper-arm frame).
pub fn arm_covariance(elbow_axis: &Vec3, q_s: &Vec3, sigma_rad: f64) -> Matrix4<f64> {
    let mut d = Matrix4::identity();
    d.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&so3::right_jacobian_inv(q_s));
    let c = arm_body_covariance(elbow_axis);
    // `powi` is not in `core`: the Cortex-M3 build has no std.
    let sigma = sigma_rad.max(MIN_SIGMA_RAD);
    let s2 = sigma * sigma;
    sym(&(d * c * d.transpose() * s2))
}

/// The covariance of the per-frame waist `q_w` (rad²), `2σ² J_r⁻¹ J_r⁻ᵀ` (module docs).
pub fn waist_covariance(q_w: &Vec3, sigma_rad: f64) -> Mat3 {
    let d = so3::right_jacobian_inv(q_w);
    // `powi` is not in `core`: the Cortex-M3 build has no std.
    let sigma = sigma_rad.max(MIN_SIGMA_RAD);
    let s2 = sigma * sigma;
    sym(&(d * d.transpose() * (2.0 * s2)))
}

/// One arm's second difference `d = q̂_{k+1} − 2q̂_k + q̂_{k−1}` whitened by `C` and `D` at
/// `q_s` (the middle frame's shoulder): four values of variance `6σ²` for white noise.
pub fn arm_whitened(elbow_axis: &Vec3, q_s: &Vec3, d: &Vector4<f64>) -> Option<Vector4<f64>> {
    let jr = so3::right_jacobian(q_s);
    let ds = jr * Vec3::new(d[0], d[1], d[2]);
    let body = Vector4::new(ds.x, ds.y, ds.z, d[3]);
    let l = arm_body_covariance(elbow_axis).cholesky()?;
    l.l().solve_lower_triangular(&body)
}

/// The waist's second difference whitened by `√2 D` at `q_w`: three values of variance `6σ²`.
pub fn waist_whitened(q_w: &Vec3, d: &Vec3) -> Vec3 {
    so3::right_jacobian(q_w) * d / core::f64::consts::SQRT_2
}

/// σ from whitened second-difference components (each `N(0, 6σ²)`): `median |w| / (0.6745 √6)`.
/// Reorders `values`; non-finite ones are ignored. `None` without a finite value.
pub fn sigma_from_whitened(values: &mut [f64]) -> Option<f64> {
    let mut n = 0;
    for i in 0..values.len() {
        if values[i].is_finite() {
            values[n] = math::abs(values[i]);
            n += 1;
        }
    }
    let v = &mut values[..n];
    if v.is_empty() {
        return None;
    }
    let mid = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(mid, f64::total_cmp);
    // 0.6745: the median of |x| for x ~ N(0, 1).
    Some(*m / (0.674_489_750_196_081_7 * math::sqrt(6.0)))
}

/// The rotation vector equivalent to `q` (the same rotation) closest to `reference`: `q`
/// itself or `q − 2π q/|q|` or `q + 2π q/|q|`. Keeps a shoulder's exponential coordinates
/// continuous through `|q| = π`.
pub fn unwrap_rotvec(q: &Vec3, reference: &Vec3) -> Vec3 {
    let n = q.norm();
    if !n.is_finite() || n <= 1e-9 {
        return *q;
    }
    let unit = q / n;
    let mut best = *q;
    let mut best_d = (q - reference).norm_squared();
    for k in [-1.0, 1.0] {
        let c = q + unit * (2.0 * PI * k);
        let d = (c - reference).norm_squared();
        if d < best_d {
            best = c;
            best_d = d;
        }
    }
    best
}

/// The angle equivalent to `a` (modulo 2π) closest to `reference`.
pub fn unwrap_angle(a: f64, reference: f64) -> f64 {
    let d = a - reference;
    if !d.is_finite() || math::abs(d) <= PI {
        return a;
    }
    let turns = libm::round(d / (2.0 * PI));
    a - turns * 2.0 * PI
}

/// The rotation vector with `|q| ≤ π` for the same rotation (the IK's convention).
pub fn wrap_rotvec(q: &Vec3) -> Vec3 {
    let n = q.norm();
    if !n.is_finite() || n <= PI {
        return *q;
    }
    // Remove whole turns, then take the equivalent vector of the other sign if past π.
    let r = n - 2.0 * PI * libm::floor(n / (2.0 * PI));
    let r = if r > PI { r - 2.0 * PI } else { r };
    q * (r / n)
}

/// An angle wrapped into (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    if !a.is_finite() || (a > -PI && a <= PI) {
        return a;
    }
    let r = a - 2.0 * PI * libm::round(a / (2.0 * PI));
    if r <= -PI { r + 2.0 * PI } else { r }
}

/// The variable slices of the three blocks in [`JointVariables::to_array`] order: waist
/// `0..3`, right arm `3..7`, left arm `7..11`.
pub const BLOCKS: [core::ops::Range<usize>; 3] = [0..3, 3..7, 7..11];

/// The joint variables with every shoulder and the waist wrapped to `|q| ≤ π` and the elbows
/// to (−π, π].
pub fn wrap_joints(q: &JointVariables) -> JointVariables {
    let mut out = *q;
    out.waist = wrap_rotvec(&q.waist);
    for side in crate::model::Side::ALL {
        out.shoulder[side] = wrap_rotvec(&q.shoulder[side]);
        out.elbow_rad[side] = wrap_angle(q.elbow_rad[side]);
    }
    out
}

#[cfg(test)]
mod tests;
