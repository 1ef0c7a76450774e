//! Functional hinge-axis estimation: the axis of a hinge joint in both of its sensors' frames,
//! from the motion of the two segments (no knowledge of how the sensors are strapped on).
//!
//! # From orientations ([`RelativeAxisAccumulator`])
//!
//! For a hinge between segment A (proximal) and B, the sensors' relative rotation
//! `a_from_b(t) = world_from_aᵀ · world_from_b` is `Rot(j_a, θ(t)) · a_from_b(t₀)`: every
//! change of it between two instants is a rotation about the one axis `j_a` (sensor-A
//! coordinates). So `v = log(a_from_b(t₂) · a_from_b(t₁)ᵀ)` is parallel to `j_a` for every
//! pair; `j_a` is the dominant eigenvector of `Σ v vᵀ` over pairs that turned at least
//! [`MIN_PAIR_ANGLE_RAD`] (small changes are mostly noise), and `j_b = a_from_bᵀ j_a` for every
//! sample, so `j_b ∝ (Σ a_from_bᵀ) j_a`. Per-sample orientation noise adds to `v` a part that
//! is on average isotropic: it lowers the eigenvalue gap but does not tilt the eigenvector.
//! This form needs both sensors in one world frame (9D fusion, an `.sto`): a heading offset
//! between them that changes with time breaks it; then use [`axes_from_rates`].
//!
//! # From angular rates ([`axes_from_rates`])
//!
//! Seel, Raisch and Schauer (2014): the world angular velocities of the two segments differ
//! only along the axis, so their parts perpendicular to it have equal lengths in either
//! sensor's frame, `‖ω_a × j_a‖ = ‖ω_b × j_b‖`, whatever the sensors' headings. Gauss–Newton
//! on the two unit axes (a tangent-plane update re-centred at each step), from several
//! starting axes; the lowest cost wins. Each axis's sign is free in this form: pair them with
//! [`pair_signs`].
//!
//! Our own implementation of the published ideas; the sign convention (which way is
//! flexion) is the caller's.

use crate::math;
use crate::so3;
use crate::types::{Mat3, Quat, Vec3};

/// Pairs of instants whose relative rotation changed less than this (rad, 20°) are skipped.
pub const MIN_PAIR_ANGLE_RAD: f64 = 20.0 * core::f64::consts::PI / 180.0;

/// Fewer usable pairs than this (about a second of elbow motion at 100 Hz) and the motion is
/// too small to estimate an axis.
pub const MIN_PAIRS: usize = 200;

/// An off-axis ratio (see [`HingeAxes::off_axis_ratio`]) above this is not a hinge (or the
/// data are too noisy): the estimate is refused.
pub const MAX_OFF_AXIS_RATIO: f64 = 0.5;

/// Samples of history the accumulator pairs the newest sample with.
const HISTORY: usize = 128;

/// The lags (in samples) at which the newest sample is paired with an older one.
const LAGS: [usize; 4] = [16, 32, 64, HISTORY - 1];

/// A hinge axis in both sensors' frames, with what it was estimated from.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct HingeAxes {
    /// Unit axis in sensor A's frame (the proximal segment's sensor).
    pub axis_in_a: Vec3,
    /// Unit axis in sensor B's frame, signed so that `a_from_b · axis_in_b = axis_in_a`.
    pub axis_in_b: Vec3,
    /// The pairs (or samples, for the rate form) the estimate rests on.
    pub samples: usize,
    /// RMS rotation about the axis of the pairs used (rad): how much the hinge moved.
    pub on_axis_rms_rad: f64,
    /// RMS rotation off the axis of the pairs used over [`HingeAxes::on_axis_rms_rad`]: 0 for
    /// an ideal hinge, larger with noise or non-hinge motion (the quality figure).
    pub off_axis_ratio: f64,
}

/// Why no axis could be estimated.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum HingeError {
    /// The hinge moved too little: `pairs` usable pairs (samples) of the
    /// [`MIN_PAIRS`] needed.
    TooLittleMotion {
        /// Usable pairs (or samples) found.
        pairs: usize,
    },
    /// The relative motion is not a rotation about one axis (`off_axis_ratio` above
    /// [`MAX_OFF_AXIS_RATIO`]).
    NotAHinge {
        /// The off-axis ratio found.
        off_axis_ratio: f64,
    },
}

impl core::fmt::Display for HingeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::TooLittleMotion { pairs } => write!(
                f,
                "the joint moved too little ({pairs} usable sample pairs of {MIN_PAIRS}): \
                 bend and straighten it a few times through at least 40°"
            ),
            Self::NotAHinge { off_axis_ratio } => write!(
                f,
                "the motion is not a hinge (off-axis ratio {off_axis_ratio:.2}, at most \
                 {MAX_OFF_AXIS_RATIO}): keep the joint's other axes still"
            ),
        }
    }
}

impl core::error::Error for HingeError {}

/// Streaming estimate of a hinge axis from the two sensors' orientations (module docs). Push
/// every sample in time order; [`RelativeAxisAccumulator::estimate`] may be called at any
/// time and uses only what was pushed so far.
#[derive(Debug, Clone)]
pub struct RelativeAxisAccumulator {
    history: [Quat; HISTORY],
    pushed: usize,
    scatter: Mat3,
    sum_b_from_a: Mat3,
    pairs: usize,
}

impl Default for RelativeAxisAccumulator {
    fn default() -> Self {
        Self::new()
    }
}

impl RelativeAxisAccumulator {
    /// An empty accumulator.
    pub fn new() -> Self {
        Self {
            history: [Quat::identity(); HISTORY],
            pushed: 0,
            scatter: Mat3::zeros(),
            sum_b_from_a: Mat3::zeros(),
            pairs: 0,
        }
    }

    /// Adds one sample of both sensors' orientations (same world frame). Non-finite
    /// readings are skipped.
    pub fn push(&mut self, world_from_a: &Quat, world_from_b: &Quat) {
        let a_from_b = world_from_a.inverse() * world_from_b;
        if !a_from_b.coords.iter().all(|c| c.is_finite()) {
            return;
        }
        for lag in LAGS {
            if lag > self.pushed {
                continue;
            }
            let older = self.history[(self.pushed - lag) % HISTORY];
            let v = so3::log_quat(&(a_from_b * older.inverse()));
            if v.norm() >= MIN_PAIR_ANGLE_RAD {
                self.scatter += v * v.transpose();
                self.pairs += 1;
            }
        }
        self.sum_b_from_a += so3::quat_to_mat(&a_from_b.inverse()).into_inner();
        self.history[self.pushed % HISTORY] = a_from_b;
        self.pushed += 1;
    }

    /// Usable pairs so far.
    pub fn pairs(&self) -> usize {
        self.pairs
    }

    /// The axis from what was pushed so far.
    pub fn estimate(&self) -> Result<HingeAxes, HingeError> {
        if self.pairs < MIN_PAIRS {
            return Err(HingeError::TooLittleMotion { pairs: self.pairs });
        }
        let axis_in_a = dominant_eigenvector(&self.scatter);
        let on = (axis_in_a.transpose() * self.scatter * axis_in_a)[0].max(0.0);
        let off = (self.scatter.trace() - on).max(0.0);
        let ratio = math::sqrt(off / on.max(1e-300));
        let b = self.sum_b_from_a * axis_in_a;
        if ratio.is_nan() || ratio > MAX_OFF_AXIS_RATIO || b.norm() < 1e-9 {
            return Err(HingeError::NotAHinge {
                off_axis_ratio: ratio,
            });
        }
        Ok(HingeAxes {
            axis_in_a,
            axis_in_b: b.normalize(),
            samples: self.pairs,
            on_axis_rms_rad: math::sqrt(on / self.pairs as f64),
            off_axis_ratio: ratio,
        })
    }
}

/// The unit eigenvector of the largest eigenvalue of a symmetric positive semi-definite 3×3
/// matrix (power iteration from the column of largest norm, which is never orthogonal to
/// it unless the matrix is zero).
pub(crate) fn dominant_eigenvector(m: &Mat3) -> Vec3 {
    let mut v = (0..3)
        .map(|i| m.column(i).into_owned())
        .fold(
            Vec3::x(),
            |best, c| {
                if c.norm() > best.norm() { c } else { best }
            },
        );
    for _ in 0..200 {
        let next = m * v;
        let n = next.norm();
        if n.is_nan() || n <= 1e-300 {
            break;
        }
        v = next / n;
    }
    if v.norm() > 0.0 {
        v.normalize()
    } else {
        Vec3::x()
    }
}

/// Two unit vectors spanning the plane perpendicular to unit `j`.
fn tangent_basis(j: &Vec3) -> (Vec3, Vec3) {
    let seed = if math::abs(j.x) < 0.6 {
        Vec3::x()
    } else {
        Vec3::y()
    };
    let b1 = j.cross(&seed).normalize();
    (b1, j.cross(&b1))
}

/// Samples whose perpendicular rate is below this (rad/s) carry no information and are skipped.
const MIN_RATE_RAD_S: f64 = 0.05;

fn rate_cost(omega_a: &[Vec3], omega_b: &[Vec3], ja: &Vec3, jb: &Vec3) -> (f64, usize) {
    let mut cost = 0.0;
    let mut n = 0;
    for (wa, wb) in omega_a.iter().zip(omega_b) {
        let (pa, pb) = (wa.cross(ja).norm(), wb.cross(jb).norm());
        if pa.is_finite() && pb.is_finite() && (pa > MIN_RATE_RAD_S || pb > MIN_RATE_RAD_S) {
            cost += (pa - pb) * (pa - pb);
            n += 1;
        }
    }
    (cost, n)
}

/// Gauss–Newton from one start; returns the axes and their cost.
fn rates_from(omega_a: &[Vec3], omega_b: &[Vec3], ja: Vec3, jb: Vec3) -> (Vec3, Vec3, f64, usize) {
    let start = rate_cost(omega_a, omega_b, &ja, &jb);
    let normal_equations = |ja: &Vec3, jb: &Vec3, [a1, a2, b1, b2]: [&Vec3; 4]| {
        let mut jtj = nalgebra::Matrix4::<f64>::zeros();
        let mut jte = nalgebra::Vector4::<f64>::zeros();
        for (wa, wb) in omega_a.iter().zip(omega_b) {
            let (ca, cb) = (wa.cross(ja), wb.cross(jb));
            let (pa, pb) = (ca.norm(), cb.norm());
            if !(pa.is_finite() && pb.is_finite()) || pa < MIN_RATE_RAD_S || pb < MIN_RATE_RAD_S {
                continue;
            }
            let ga = ca.cross(wa) / pa;
            let gb = -cb.cross(wb) / pb;
            let row = nalgebra::Vector4::new(ga.dot(a1), ga.dot(a2), gb.dot(b1), gb.dot(b2));
            jtj += row * row.transpose();
            jte += row * (pa - pb);
        }
        (jtj, jte)
    };
    let cost = |ja: &Vec3, jb: &Vec3| Some(rate_cost(omega_a, omega_b, ja, jb));
    refine_two_axes(
        (ja, jb, start.0, start.1),
        normal_equations,
        cost,
        |_, _| true,
    )
}

/// Gauss–Newton on two unit axes from `start` (the axes, their cost and the samples it
/// counts), shared by the rate form here and the two-axis elbow
/// ([`super::two_dof`]): each step solves the normal equations `(JᵀJ + λI) δ = −Jᵀe` in the
/// two axes' tangent planes (re-centred at every step, `normal_equations` given the axes
/// and the tangent bases `[a₁, a₂, b₁, b₂]`), Levenberg damping `λ` keeping a direction the
/// data leave unobserved still, and halves the step until `cost` falls (and `accept(new,
/// old samples)` holds: a fit must not pass for better by counting fewer samples). Stops
/// when no step improves the cost by a relative 1e-10, or after 50 steps.
pub(crate) fn refine_two_axes(
    start: (Vec3, Vec3, f64, usize),
    normal_equations: impl Fn(
        &Vec3,
        &Vec3,
        [&Vec3; 4],
    ) -> (nalgebra::Matrix4<f64>, nalgebra::Vector4<f64>),
    cost: impl Fn(&Vec3, &Vec3) -> Option<(f64, usize)>,
    accept: impl Fn(usize, usize) -> bool,
) -> (Vec3, Vec3, f64, usize) {
    let (mut ja, mut jb, mut c, mut n) = start;
    for _ in 0..50 {
        let (a1, a2) = tangent_basis(&ja);
        let (b1, b2) = tangent_basis(&jb);
        let (jtj, jte) = normal_equations(&ja, &jb, [&a1, &a2, &b1, &b2]);
        let damped = jtj + nalgebra::Matrix4::identity() * (1e-9 + 1e-6 * jtj.trace());
        let Some(chol) = damped.cholesky() else {
            break;
        };
        let step = chol.solve(&(-jte));
        let mut scale = 1.0;
        let mut improved = false;
        for _ in 0..8 {
            let na = (ja + (a1 * step[0] + a2 * step[1]) * scale).normalize();
            let nb = (jb + (b1 * step[2] + b2 * step[3]) * scale).normalize();
            if let Some((nc, k)) = cost(&na, &nb)
                && nc < c
                && accept(k, n)
            {
                improved = (c - nc) / c.max(1e-300) > 1e-10;
                ja = na;
                jb = nb;
                c = nc;
                n = k;
                break;
            }
            scale *= 0.5;
        }
        if !improved {
            break;
        }
    }
    (ja, jb, c, n)
}

/// The axes the two-axis Gauss–Newton fits start from: the three coordinate axes and three
/// diagonals, so that one start lies within 55° of any axis (as a line: the sign is free).
pub(crate) fn start_axes() -> [Vec3; 6] {
    [
        Vec3::x(),
        Vec3::y(),
        Vec3::z(),
        Vec3::new(1.0, 1.0, 1.0).normalize(),
        Vec3::new(1.0, -1.0, 1.0).normalize(),
        Vec3::new(-1.0, 1.0, 1.0).normalize(),
    ]
}

/// The hinge axis in both sensors' frames from their angular rates (rad/s, each in its own
/// sensor frame, sample by sample), Seel's form (module docs). The axes' signs are
/// arbitrary: pair them with [`pair_signs`]. The quality figure is the RMS residual over the
/// RMS perpendicular rate.
pub fn axes_from_rates(omega_a: &[Vec3], omega_b: &[Vec3]) -> Result<HingeAxes, HingeError> {
    let starts = start_axes();
    let mut best: Option<(Vec3, Vec3, f64, usize)> = None;
    for sa in starts {
        for sb in starts {
            let r = rates_from(omega_a, omega_b, sa, sb);
            if best.is_none_or(|b| r.2 < b.2) {
                best = Some(r);
            }
        }
    }
    let Some((ja, jb, cost, n)) = best else {
        return Err(HingeError::TooLittleMotion { pairs: 0 });
    };
    if n < MIN_PAIRS {
        return Err(HingeError::TooLittleMotion { pairs: n });
    }
    let mut perp = 0.0;
    let mut on = 0.0;
    for (wa, wb) in omega_a.iter().zip(omega_b) {
        let (pa, pb) = (wa.cross(&ja).norm(), wb.cross(&jb).norm());
        if pa.is_finite() && pb.is_finite() && (pa > MIN_RATE_RAD_S || pb > MIN_RATE_RAD_S) {
            perp += 0.5 * (pa * pa + pb * pb);
            let d = wb.dot(&jb) - wa.dot(&ja);
            on += d * d;
        }
    }
    let ratio = math::sqrt(cost / perp.max(1e-300));
    if ratio.is_nan() || ratio > MAX_OFF_AXIS_RATIO {
        return Err(HingeError::NotAHinge {
            off_axis_ratio: ratio,
        });
    }
    Ok(HingeAxes {
        axis_in_a: ja,
        axis_in_b: jb,
        samples: n,
        on_axis_rms_rad: math::sqrt(on / n as f64),
        off_axis_ratio: ratio,
    })
}

/// Pairs the signs of rate-form axes with the sensors' inclinations (which need no common
/// heading): the world axis `world_from_a · j_a` and `world_from_b · j_b` must have vertical
/// parts of one sign. Flips `axis_in_b` if the sum over the samples says otherwise.
pub fn pair_signs(axes: &mut HingeAxes, world_from_a: &[Quat], world_from_b: &[Quat]) {
    let sum: f64 = world_from_a
        .iter()
        .zip(world_from_b)
        .map(|(a, b)| (a * axes.axis_in_a).z * (b * axes.axis_in_b).z)
        .filter(|v| v.is_finite())
        .sum();
    if sum < 0.0 {
        axes.axis_in_b = -axes.axis_in_b;
    }
}

/// The hinge angle (rad) of `a_from_b` relative to `a_from_b_at_zero`: the twist of their
/// difference about `axis_in_a` (the swing part, non-hinge motion, is dropped).
pub fn hinge_angle_rad(a_from_b: &Quat, a_from_b_at_zero: &Quat, axis_in_a: &Vec3) -> f64 {
    let d = a_from_b * a_from_b_at_zero.inverse();
    let along = d.imag().dot(axis_in_a);
    let mut angle = 2.0 * math::atan2(along, d.w);
    // The twist of a quaternion and of its negative differ by 2π: wrap into (−π, π].
    let two_pi = 2.0 * core::f64::consts::PI;
    if angle > core::f64::consts::PI {
        angle -= two_pi;
    } else if angle <= -core::f64::consts::PI {
        angle += two_pi;
    }
    angle
}

#[cfg(test)]
mod tests {
    use super::super::test_support::{Lcg, axis, rotation};
    use super::*;
    use proptest::prelude::*;

    /// A hinge with axis `j_a` in sensor A (B's mount chosen so that `j_b` is its axis):
    /// A wanders in the world, B turns about the hinge. Returns orientations and body rates.
    fn hinge_motion(
        j_a: &Vec3,
        a_from_b0: &Quat,
        seed: u64,
        noise_rad: f64,
        n: usize,
        dt: f64,
    ) -> (Vec<Quat>, Vec<Quat>, Vec<Vec3>, Vec<Vec3>) {
        let mut rng = Lcg(seed);
        let (p1, p2, p3) = (
            rng.uniform() * 6.0,
            rng.uniform() * 6.0,
            rng.uniform() * 6.0,
        );
        let world_from_a_at = |t: f64| {
            so3::exp_quat(&Vec3::new(
                0.6 * (0.7 * t + p1).sin(),
                0.5 * (0.9 * t + p2).sin(),
                1.0 * (0.4 * t + p3).sin(),
            ))
        };
        let theta_at = |t: f64| 1.0 - (1.7 * t).cos();
        let world_from_b_at =
            |t: f64| world_from_a_at(t) * so3::exp_quat(&(j_a * theta_at(t))) * a_from_b0;
        let (mut qa, mut qb, mut wa, mut wb) = (vec![], vec![], vec![], vec![]);
        for k in 0..n {
            let t = k as f64 * dt;
            let h = 1e-4;
            let rate = |f: &dyn Fn(f64) -> Quat| {
                so3::log_quat(&(f(t - h).inverse() * f(t + h))) / (2.0 * h)
            };
            wa.push(rate(&world_from_a_at) + rng.normal3(noise_rad));
            wb.push(rate(&world_from_b_at) + rng.normal3(noise_rad));
            qa.push(world_from_a_at(t) * so3::exp_quat(&rng.normal3(noise_rad)));
            qb.push(world_from_b_at(t) * so3::exp_quat(&rng.normal3(noise_rad)));
        }
        (qa, qb, wa, wb)
    }

    fn axis_error(a: &Vec3, b: &Vec3) -> f64 {
        a.dot(b).clamp(-1.0, 1.0).acos()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        #[test]
        fn orientations_recover_a_random_axis_with_noise(
            j_a in axis(),
            a_from_b0 in rotation(),
            seed in 0..1000u64,
        ) {
            // 3° of white noise per axis per sample: about 5° in total.
            let (qa, qb, _, _) = hinge_motion(&j_a, &a_from_b0, seed, 3f64.to_radians(), 2000, 0.01);
            let mut acc = RelativeAxisAccumulator::new();
            for (a, b) in qa.iter().zip(&qb) {
                acc.push(a, b);
            }
            let est = acc.estimate().unwrap();
            let j_b = a_from_b0.inverse() * j_a;
            let sign = est.axis_in_a.dot(&j_a).signum();
            prop_assert!(axis_error(&(est.axis_in_a * sign), &j_a) < 1.5f64.to_radians(),
                "a: {}", axis_error(&(est.axis_in_a * sign), &j_a).to_degrees());
            prop_assert!(axis_error(&(est.axis_in_b * sign), &j_b) < 1.5f64.to_radians());
            prop_assert!(est.off_axis_ratio < 0.4);
        }

        #[test]
        fn rates_recover_a_random_axis_with_noise(
            j_a in axis(),
            a_from_b0 in rotation(),
            seed in 0..1000u64,
        ) {
            let (qa, qb, wa, wb) = hinge_motion(&j_a, &a_from_b0, seed, 0.02, 2000, 0.01);
            let mut est = axes_from_rates(&wa, &wb).unwrap();
            pair_signs(&mut est, &qa, &qb);
            let j_b = a_from_b0.inverse() * j_a;
            let sign = est.axis_in_a.dot(&j_a).signum();
            prop_assert!(axis_error(&(est.axis_in_a * sign), &j_a) < 1.5f64.to_radians(),
                "a: {}", axis_error(&(est.axis_in_a * sign), &j_a).to_degrees());
            prop_assert!(axis_error(&(est.axis_in_b * sign), &j_b) < 1.5f64.to_radians(),
                "b: {}", axis_error(&(est.axis_in_b * sign), &j_b).to_degrees());
        }
    }

    #[test]
    fn noise_free_orientations_give_the_axis_exactly() {
        let j_a = Vec3::new(0.2, -0.9, 0.3).normalize();
        let a_from_b0 = so3::exp_quat(&Vec3::new(0.3, 1.2, -0.4));
        let (qa, qb, _, _) = hinge_motion(&j_a, &a_from_b0, 3, 0.0, 1500, 0.01);
        let mut acc = RelativeAxisAccumulator::new();
        for (a, b) in qa.iter().zip(&qb) {
            acc.push(a, b);
        }
        let est = acc.estimate().unwrap();
        let sign = est.axis_in_a.dot(&j_a).signum();
        assert!((est.axis_in_a * sign - j_a).norm() < 1e-9);
        assert!((est.axis_in_b * sign - a_from_b0.inverse() * j_a).norm() < 1e-9);
        assert!(est.off_axis_ratio < 1e-6);
        // The angle about the axis is the one that made the motion.
        let a_from_b = |k: usize| qa[k].inverse() * qb[k];
        let t = 700.0 * 0.01;
        let theta = hinge_angle_rad(&a_from_b(700), &a_from_b(0), &(est.axis_in_a * sign));
        assert!((theta - (1.0 - (1.7f64 * t).cos())).abs() < 1e-9, "{theta}");
    }

    #[test]
    fn too_little_motion_and_non_hinge_motion_are_refused() {
        let mut still = RelativeAxisAccumulator::new();
        for _ in 0..1000 {
            still.push(&Quat::identity(), &Quat::identity());
        }
        assert_eq!(
            still.estimate(),
            Err(HingeError::TooLittleMotion { pairs: 0 })
        );
        // B tumbling about all three axes relative to A.
        let mut tumble = RelativeAxisAccumulator::new();
        for k in 0..1500 {
            let t = k as f64 * 0.01;
            let b = so3::exp_quat(&Vec3::new(
                1.2 * (1.3 * t).sin(),
                1.2 * (1.1 * t + 1.0).sin(),
                1.2 * (0.9 * t + 2.0).sin(),
            ));
            tumble.push(&Quat::identity(), &b);
        }
        assert!(matches!(
            tumble.estimate(),
            Err(HingeError::NotAHinge { .. })
        ));
        assert!(matches!(
            axes_from_rates(&[Vec3::zeros(); 50], &[Vec3::zeros(); 50]),
            Err(HingeError::TooLittleMotion { .. })
        ));
    }
}
