//! The paper's inverse kinematics (§II.B): six measured segment orientations → the eleven
//! joint variables, per frame, warm-started.
//!
//! # Arms: Newton–Raphson on SO(3), eqs. (7)–(11)
//!
//! Per arm the unknowns are `q = (q_s, q_e)` (shoulder rotation vector, elbow angle). The base
//! is the **measured** torso (eq. (1) starts from `T_t`), so with `A_u = torso_from_upper_arm`
//! and `A_f = torso_from_forearm` measured, the rotational equations (7) are
//! `f_u(q) = exp(q_s) = A_u` and `f_f(q) = exp(q_s)·exp(q_e a) = A_f` (`a` the hinge axis).
//! Each iteration linearises both with their body Jacobians (eq. (9)):
//!
//! ```text
//! r_u = lin(f_u⁻¹ A_u − I) ≈ J_r(q_s) δq_s
//! r_f = lin(f_f⁻¹ A_f − I) ≈ E ᵀ J_r(q_s) δq_s + a δq_e          (E = exp(q_e a))
//! ```
//!
//! stacks them into the 6×4 system of eq. (11), `[r_u; r_f] = J δq`, and steps
//! `q ← q + J⁺ [r_u; r_f]`. The residuals are eq. (10)'s `lin` in vee order (an orthogonal
//! reordering of the paper's rows, which leaves the step unchanged; see [`crate::so3::lin`]);
//! while a residual is large (above [`IkConfig::lin_below_rad`], i.e. far from convergence,
//! typically a cold start) the exact log replaces it, because `lin` ∝ sin θ stalls near π.
//!
//! ## Why the plain pseudo-inverse, not damped normal equations
//!
//! `J` factors as `J = J' · diag(J_r(q_s), 1)` with `J' = [[I, 0], [Eᵀ, a]]`, and since
//! `E a = a`, `J'ᵀJ' = [[2I, a], [aᵀ, 1]]`: a constant matrix with eigenvalues 2, 2, (3 ± √5)/2.
//! `J` therefore has full column rank whenever `J_r(q_s)` is invertible, i.e. for
//! `|q_s| < 2π`, and its condition number is at most 4.3 · cond(J_r) ≤ 4.3 · π/2 for
//! `|q_s| ≤ π`. Orientation-only IK has **no** kinematic singularity: a straight elbow, which
//! is singular for position IK, is harmless here because the forearm sensor measures the
//! elbow rotation directly. Damping would only bias and slow the step, so we use the exact
//! least-squares step `J⁺ r = (JᵀJ)⁻¹Jᵀ r`, solved in closed form through the factorisation
//! (no matrix inverse at run time):
//!
//! ```text
//! b₁ = r_u + E r_f,  b₂ = a·r_f,  α = a·b₁ − b₂
//! ξ  = (b₁ − (a·b₁) a)/2 + α a,   δq_e = 2 b₂ − a·b₁,   δq_s = J_r(q_s)⁻¹ ξ
//! ```
//!
//! The solver works in unit quaternions (the inputs' own form): with `s = exp(q_s)`,
//! `e = exp(q_e a)` and `a_u`, `a_f` the measured orientations, `D_u = s̄ a_u`, and `r_u`
//! is read from it as `lin`'s `vee((D − Dᵀ)/2) = 2 w v` of `D = (w, v)` (cos θ = w² − |v|²
//! chooses `lin` or the log). For the forearm the step needs `E r_f`, not `r_f`, and
//! `E r_f` is the residual of `E D_f Eᵀ = s̄ a_f ē` (the same angle, the axis turned by
//! `E`), which the solver therefore evaluates instead of `D_f = ē s̄ a_f`; `a · r_f` is
//! `a · E r_f` because `E a = a`. `δq_s = J_r(q_s)⁻¹ ξ` is applied without forming the matrix
//! ([`so3::RightJacobianInv`]). Once near the solution the iterates move by short steps, so
//! the half angles' sines and cosines of `|q_s|` and `q_e` are carried from one iterate to the
//! next ([`so3::SinCosMemo`]) rather than computed afresh; that, like the quaternion
//! products, changes the iterates by rounding only.
//!
//! The shoulder's exponential coordinates are kept in `|q_s| ≤ π` (an equivalent vector is
//! taken when an iterate leaves that ball), where `J_r⁻¹` is bounded. Near `|q_s| = π` the
//! coordinates themselves are ambiguous (`q_s` and `q_s − 2π q̂_s` are the same rotation):
//! the solution is flagged [`ArmStatus::shoulder_near_pi`]. Steps longer than
//! [`IkConfig::max_step_rad`] are shortened (a simple trust region for cold starts). The best
//! iterate is returned, flagged not converged, if the iteration budget runs out.
//!
//! # Example
//!
//! ```
//! use ubk_core::ik::IkSolver;
//! use ubk_core::kinematics::{forward, JointVariables};
//! use ubk_core::model::{BodyModel, Side};
//! use ubk_core::types::{Quat, Vec3};
//!
//! let model = BodyModel::from_height(1.75)?;
//! let mut truth = JointVariables::ZERO;
//! truth.shoulder[Side::Right] = Vec3::new(-0.3, -0.8, 0.1);
//! truth.elbow_rad[Side::Right] = 1.2;
//! // What six perfect sensors read in that pose (the pelvis upright here).
//! let world_from_sensor = forward(&model, &Quat::identity(), &truth).world_from_sensor(&model);
//!
//! let mut solver = IkSolver::default(); // keep it across frames: it warm-starts
//! let sol = solver.solve(&model, &world_from_sensor)?;
//! assert!(sol.converged());
//! assert!((sol.joints.elbow_rad[Side::Right] - 1.2).abs() < 1e-9);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # Waist: closed form, eq. (12)
//!
//! `q_w = log(world_from_pelvisᵀ · world_from_torso)`: the rotation part of eq. (12) in our
//! pelvis-up chain (see [`crate::kinematics`]).

use crate::kinematics::{self, JointVariables};
use crate::math;
use crate::model::{ArmModel, BodyModel, ModelError, Segment, SegmentMap, Side, Sides};
use crate::so3;
use crate::types::{Quat, RotMat, Vec3};
use core::f64::consts::PI;
use core::fmt;

/// Solver settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkConfig {
    /// Iteration cap per arm.
    pub max_iterations: u16,
    /// Stop after a step whose largest component is below this (rad). Newton converges
    /// quadratically here, so the error left after such a step is about its square.
    pub step_tolerance_rad: f64,
    /// Stop when both residuals are below this (rad).
    pub residual_tolerance_rad: f64,
    /// Longest step allowed (rad, Euclidean over the four variables); longer ones are scaled.
    pub max_step_rad: f64,
    /// Use eq. (10)'s `lin` while a residual angle is below this (rad), the exact log above.
    pub lin_below_rad: f64,
    /// Flag a shoulder whose `|q_s|` is within this of π (rad).
    pub near_pi_margin_rad: f64,
    /// Flag an elbow whose `|q_e|` is below this (rad). Informational: not a singularity here.
    pub elbow_straight_below_rad: f64,
    /// Accepted deviation of an input quaternion's norm from 1.
    pub quat_norm_tolerance: f64,
    /// Warm-start [`IkSolver::solve`] from a constant-velocity extrapolation of the two
    /// previous solutions (when no variable moved more than 0.5 rad between them) instead of
    /// the previous solution itself: along a smooth motion this saves about one iteration.
    pub extrapolate_warm_start: bool,
}

impl Default for IkConfig {
    fn default() -> Self {
        Self {
            max_iterations: 30,
            step_tolerance_rad: 1e-8,
            residual_tolerance_rad: 1e-10,
            max_step_rad: 1.0,
            lin_below_rad: 0.3,
            near_pi_margin_rad: 10f64.to_radians(),
            elbow_straight_below_rad: 5f64.to_radians(),
            quat_norm_tolerance: 1e-6,
            extrapolate_warm_start: true,
        }
    }
}

/// Why the IK refused a frame (bad input; a hard pose is a flag, never an error).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum IkError {
    /// A sensor orientation is NaN/infinite or not of unit norm.
    InvalidOrientation {
        /// The segment whose sensor gave it.
        segment: Segment,
    },
    /// The body model is invalid.
    InvalidModel(ModelError),
}

impl fmt::Display for IkError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::InvalidOrientation { segment } => {
                write!(
                    f,
                    "the {segment} sensor orientation is not a finite unit quaternion"
                )
            }
            Self::InvalidModel(e) => write!(f, "invalid body model: {e}"),
        }
    }
}

impl core::error::Error for IkError {}

impl From<ModelError> for IkError {
    fn from(e: ModelError) -> Self {
        Self::InvalidModel(e)
    }
}

/// How one arm's solve went.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ArmStatus {
    /// Newton–Raphson steps taken.
    pub iterations: u16,
    /// A tolerance was met before the iteration cap.
    pub converged: bool,
    /// `|q_e|` is below [`IkConfig::elbow_straight_below_rad`] (informational).
    pub elbow_straight: bool,
    /// `|q_s|` is within [`IkConfig::near_pi_margin_rad`] of π: the exponential coordinates
    /// may jump to the equivalent vector of the other sign between frames.
    pub shoulder_near_pi: bool,
}

/// One arm's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmSolution {
    /// Shoulder rotation vector `q_s` (rad), `|q_s| ≤ π`.
    pub shoulder: Vec3,
    /// Elbow angle `q_e` (rad), in (−π, π].
    pub elbow_rad: f64,
    /// Angle between model and measurement for the upper-arm and forearm sensors (rad), at
    /// the returned iterate (after a final short step, from the linear model `r − J δq`,
    /// exact to the step's square).
    pub residual_rad: [f64; 2],
    /// Flags and iteration count.
    pub status: ArmStatus,
}

/// The solution of one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct IkSolution {
    /// The eleven joint variables.
    pub joints: JointVariables,
    /// Per sensor, the angle between the model's and the measured segment orientation,
    /// rad. Pelvis and torso are exact by construction (0).
    pub residual_rad: SegmentMap<f64>,
    /// Per arm: iterations and flags.
    pub arms: Sides<ArmStatus>,
    /// Iterations of both arms together.
    pub iterations: u16,
    /// Wrist positions by forward kinematics (§III.B), world frame, m.
    pub wrist_in_world_m: Sides<Vec3>,
}

impl IkSolution {
    /// Both arms converged.
    pub fn converged(&self) -> bool {
        self.arms.right.converged && self.arms.left.converged
    }

    /// Any flag is raised (not converged, near π, straight elbow).
    pub fn flagged(&self) -> bool {
        let f = |a: &ArmStatus| !a.converged || a.shoulder_near_pi || a.elbow_straight;
        f(&self.arms.right) || f(&self.arms.left)
    }
}

/// The joint part of an [`IkSolution`]: everything but the wrists, for a caller that runs
/// the forward kinematics itself ([`IkSolver::solve_checked`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct JointSolution {
    /// The eleven joint variables.
    pub joints: JointVariables,
    /// Per sensor, the angle between the model's and the measured segment orientation,
    /// rad. Pelvis and torso are exact by construction (0).
    pub residual_rad: SegmentMap<f64>,
    /// Per arm: iterations and flags.
    pub arms: Sides<ArmStatus>,
    /// Iterations of both arms together.
    pub iterations: u16,
}

impl JointSolution {
    /// Both arms converged.
    pub fn converged(&self) -> bool {
        self.arms.right.converged && self.arms.left.converged
    }
}

/// A body model that passed [`BodyModel::validate`], for solving many frames with one
/// model: [`IkSolver::solve_checked`] takes it and skips the per-frame check that
/// [`IkSolver::solve`] makes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CheckedModel(BodyModel);

impl CheckedModel {
    /// `model`, if it is valid ([`BodyModel::validate`]).
    pub fn new(model: &BodyModel) -> Result<Self, IkError> {
        model.validate()?;
        Ok(Self(*model))
    }

    /// The model.
    pub fn model(&self) -> &BodyModel {
        &self.0
    }
}

/// The per-frame solver: holds the configuration and the previous solution for warm starts.
#[derive(Debug, Clone)]
pub struct IkSolver {
    config: IkConfig,
    /// The previous frame's solution.
    warm: Option<JointVariables>,
    /// The solution of the frame before that (for extrapolation).
    before: Option<JointVariables>,
}

impl Default for IkSolver {
    fn default() -> Self {
        Self::new(IkConfig::default())
    }
}

impl IkSolver {
    /// A solver with no previous frame (the first solve is cold, from the neutral pose).
    pub fn new(config: IkConfig) -> Self {
        Self {
            config,
            warm: None,
            before: None,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &IkConfig {
        &self.config
    }

    /// Forgets the previous frame: the next [`IkSolver::solve`] starts from the neutral pose.
    pub fn reset(&mut self) {
        self.warm = None;
        self.before = None;
    }

    /// The previous frame's solution, which the next solve starts from (extrapolated when
    /// [`IkConfig::extrapolate_warm_start`] is set); `None`: the next solve is cold.
    pub fn warm_start(&self) -> Option<&JointVariables> {
        self.warm.as_ref()
    }

    /// Sets the next solve's starting point (e.g. a pose known from calibration). Non-finite
    /// values are ignored (the next solve then starts cold).
    pub fn set_warm_start(&mut self, q: JointVariables) {
        self.warm = q.is_finite().then_some(q);
        self.before = None;
    }

    /// The starting point of the next solve.
    fn start(&self) -> JointVariables {
        let Some(last) = self.warm else {
            return JointVariables::ZERO;
        };
        let Some(before) = self.before.filter(|_| self.config.extrapolate_warm_start) else {
            return last;
        };
        let (a, b) = (last.to_array(), before.to_array());
        let mut next = a;
        for ((n, x), y) in next.iter_mut().zip(a).zip(b) {
            let d = x - y;
            if !d.is_finite() || math::abs(d) >= 0.5 {
                // A jump (e.g. the shoulder's coordinates flipping near π): no extrapolation.
                return last;
            }
            *n = x + d;
        }
        JointVariables::from_array(&next)
    }

    /// Solves one frame from the six sensor orientations `world_from_sensor` (indexed by
    /// segment), warm-started from the previous solution, which it then replaces.
    pub fn solve(
        &mut self,
        model: &BodyModel,
        world_from_sensor: &SegmentMap<Quat>,
    ) -> Result<IkSolution, IkError> {
        let start = self.start();
        let sol = solve_from(model, world_from_sensor, &start, &self.config)?;
        self.before = self.warm;
        self.warm = Some(sol.joints);
        Ok(sol)
    }

    /// [`IkSolver::solve`] for a model checked once ([`CheckedModel`]), without the wrists:
    /// the same joints, residuals and flags bit for bit, and the same warm start for the
    /// next frame. For a caller that runs the forward kinematics of the solution itself
    /// (the host's pipeline: every joint position, not only the wrists).
    pub fn solve_checked(
        &mut self,
        model: &CheckedModel,
        world_from_sensor: &SegmentMap<Quat>,
    ) -> Result<JointSolution, IkError> {
        let start = self.start();
        let (sol, _) = solve_joints(model.model(), world_from_sensor, &start, &self.config)?;
        self.before = self.warm;
        self.warm = Some(sol.joints);
        Ok(sol)
    }
}

/// Solves one frame starting from `initial` (a non-finite `initial` is replaced by the neutral
/// pose). Stateless form of [`IkSolver::solve`].
pub fn solve_from(
    model: &BodyModel,
    world_from_sensor: &SegmentMap<Quat>,
    initial: &JointVariables,
    config: &IkConfig,
) -> Result<IkSolution, IkError> {
    model.validate()?;
    let (sol, measured) = solve_joints(model, world_from_sensor, initial, config)?;
    // §III.B: the wrists by forward kinematics from the measured torso and the solution.
    let waist_in_world = measured.world_from_pelvis * model.waist_in_pelvis_m;
    let wrists = Sides::from_fn(|side| {
        kinematics::arm_pose(
            model,
            side,
            &waist_in_world,
            &measured.world_from_torso,
            &sol.joints.shoulder[side],
            sol.joints.elbow_rad[side],
        )
        .wrist_in_world_m
    });
    Ok(IkSolution {
        joints: sol.joints,
        residual_rad: sol.residual_rad,
        arms: sol.arms,
        iterations: sol.iterations,
        wrist_in_world_m: wrists,
    })
}

/// The measured pelvis and torso orientations a solve used (validated, normalized, through
/// the mounts).
struct MeasuredTrunk {
    world_from_pelvis: Quat,
    world_from_torso: Quat,
}

/// [`solve_from`] for a model already validated, without the wrists: the joints and the
/// measured trunk orientations they were solved from.
fn solve_joints(
    model: &BodyModel,
    world_from_sensor: &SegmentMap<Quat>,
    initial: &JointVariables,
    config: &IkConfig,
) -> Result<(JointSolution, MeasuredTrunk), IkError> {
    let initial = if initial.is_finite() {
        *initial
    } else {
        JointVariables::ZERO
    };
    // world_from_segment = world_from_sensor · sensor_from_segment.
    let mut seg = [Quat::identity(); Segment::COUNT];
    for s in Segment::ALL {
        let q = so3::validate_quat(
            world_from_sensor[s].quaternion(),
            config.quat_norm_tolerance,
        )
        .map_err(|_| IkError::InvalidOrientation { segment: s })?;
        seg[s.index()] = q * model.segment_from_sensor[s].inverse();
    }
    let world_from_pelvis = seg[Segment::Pelvis.index()];
    let world_from_torso = seg[Segment::Torso.index()];
    let waist = solve_waist(&world_from_pelvis, &world_from_torso);

    let mut joints = JointVariables {
        waist,
        ..JointVariables::ZERO
    };
    let mut residual_rad = SegmentMap::splat(0.0);
    let mut arms = Sides::<ArmStatus>::default();
    let torso_from_world = world_from_torso.inverse();
    // Once for both arms.
    let cos_lin = math::cos(config.lin_below_rad);
    for side in Side::ALL {
        let arm = &model.arms[side];
        let a_u = torso_from_world * seg[side.upper_arm().index()];
        let a_f = torso_from_world * seg[side.forearm().index()];
        let sol = solve_arm_quat(
            arm,
            &a_u,
            &a_f,
            &initial.shoulder[side],
            initial.elbow_rad[side],
            config,
            cos_lin,
        );
        joints.shoulder[side] = sol.shoulder;
        joints.elbow_rad[side] = sol.elbow_rad;
        residual_rad[side.upper_arm()] = sol.residual_rad[0];
        residual_rad[side.forearm()] = sol.residual_rad[1];
        arms[side] = sol.status;
    }
    Ok((
        JointSolution {
            joints,
            residual_rad,
            arms,
            iterations: arms.right.iterations + arms.left.iterations,
        },
        MeasuredTrunk {
            world_from_pelvis,
            world_from_torso,
        },
    ))
}

/// The waist in closed form, eq. (12): `q_w = log(world_from_pelvisᵀ · world_from_torso)`
/// (rad, `|q_w| ≤ π`).
pub fn solve_waist(world_from_pelvis: &Quat, world_from_torso: &Quat) -> Vec3 {
    so3::log_quat(&(world_from_pelvis.inverse() * world_from_torso))
}

/// Solves one arm, eq. (11), from the measured `torso_from_upper_arm` and
/// `torso_from_forearm` (segment orientations relative to the measured torso), starting at
/// `(q_s, q_e)`. Never NaN for rotation inputs; see the module docs for the step. (The
/// solver works on quaternions: the matrices are converted first.)
pub fn solve_arm(
    arm: &ArmModel,
    torso_from_upper_arm: &RotMat,
    torso_from_forearm: &RotMat,
    initial_shoulder: &Vec3,
    initial_elbow_rad: f64,
    config: &IkConfig,
) -> ArmSolution {
    let (s0, e0) =
        if initial_shoulder.iter().all(|v| v.is_finite()) && initial_elbow_rad.is_finite() {
            (*initial_shoulder, initial_elbow_rad)
        } else {
            (Vec3::zeros(), 0.0)
        };
    solve_arm_quat(
        arm,
        &Quat::from_rotation_matrix(torso_from_upper_arm),
        &Quat::from_rotation_matrix(torso_from_forearm),
        &s0,
        e0,
        config,
        math::cos(config.lin_below_rad),
    )
}

/// The stacked body Jacobian `J` of eq. (11) for one arm (rows: upper-arm sensor, then
/// forearm sensor, in vee order; columns: `q_s` then `q_e`):
/// `J = [[J_r(q_s), 0], [exp(q_e a)ᵀ J_r(q_s), a]]`. The solver never forms it (it uses the
/// closed-form step of the module docs); it is here for tests and analysis.
pub fn arm_jacobian(elbow_axis: &Vec3, q_s: &Vec3, q_e: f64) -> nalgebra::Matrix6x4<f64> {
    let jr = so3::right_jacobian(q_s);
    let lower = so3::exp_unit_axis(elbow_axis, q_e).transpose() * jr;
    let mut j = nalgebra::Matrix6x4::zeros();
    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&jr);
    j.fixed_view_mut::<3, 3>(3, 0).copy_from(&lower);
    j.fixed_view_mut::<3, 1>(3, 3).copy_from(elbow_axis);
    j
}

/// The residual of eq. (9)–(10) for the discrepancy `D = f⁻¹ A` as a unit quaternion
/// `(w, v)`: `lin` (in vee order, `vee((D − Dᵀ)/2) = 2 w v`) while the angle is below the
/// threshold whose cosine is `cos_lin`, the exact log beyond. The second value is true for
/// `lin` (norm = sin θ), false for the log (norm = θ). Both are the same for `−D`.
#[inline(always)]
fn residual(d: &Quat, cos_lin: f64) -> (Vec3, bool) {
    let (w, v) = (d.w, d.imag());
    // cos θ = 2w² − 1 = w² − |v|² for a unit quaternion.
    let cos_theta = w * w - v.norm_squared();
    if cos_theta >= cos_lin {
        (v * (2.0 * w), true)
    } else {
        (so3::log_quat(d), false)
    }
}

/// The angle of a residual vector: `asin |r|` for `lin` residuals, `|r|` for logs.
#[inline]
fn residual_angle(r: &Vec3, is_lin: bool) -> f64 {
    let n = r.norm();
    if !is_lin {
        return n;
    }
    // |lin| = sin θ, and `lin` is used only below `lin_below_rad` (0.3 rad by default, well
    // inside π/2): θ = asin |lin|.
    so3::angle_from_sin(n)
}

/// The least-squares step `J⁺ [r_u; r_f]` of eq. (11), in closed form (module docs), given
/// `E = exp(q_e a)` and `J_r(q_s)⁻¹` (the solver inlines it; tests check it against an SVD).
#[cfg(test)]
fn least_squares_step(
    axis: &Vec3,
    e: &crate::types::Mat3,
    jr_inv: &crate::types::Mat3,
    r_u: &Vec3,
    r_f: &Vec3,
) -> (Vec3, f64) {
    let (xi, d_e) = body_step(axis, r_u, &(e * r_f));
    (jr_inv * xi, d_e)
}

/// The step in the shoulder's body coordinates `ξ = J_r(q_s) δq_s`, and `δq_e`, from `r_u`
/// and `e_r_f = E r_f` (module docs: the solver evaluates `E r_f` directly).
#[inline(always)]
fn body_step(axis: &Vec3, r_u: &Vec3, e_r_f: &Vec3) -> (Vec3, f64) {
    let b1 = r_u + e_r_f;
    // a · r_f = a · E r_f, since E a = a.
    let b2 = axis.dot(e_r_f);
    let ab1 = axis.dot(&b1);
    let alpha = ab1 - b2;
    let xi = (b1 - axis * ab1) * 0.5 + axis * alpha;
    (xi, 2.0 * b2 - ab1)
}

/// Wraps a rotation vector into `|w| ≤ π` (same rotation).
#[inline]
fn wrap_rotvec(w: Vec3) -> Vec3 {
    // The square first: no square root for the usual iterate inside the ball.
    let n_sq = w.norm_squared();
    if n_sq <= PI * PI {
        return w;
    }
    let n = math::sqrt(n_sq);
    if n > PI { w * (1.0 - 2.0 * PI / n) } else { w }
}

/// Wraps an angle into (−π, π].
#[inline]
fn wrap_angle(a: f64) -> f64 {
    if a > -PI && a <= PI {
        return a;
    }
    let two_pi = 2.0 * PI;
    let k = ((a + PI) / two_pi) as i64 as f64;
    let mut r = a - k * two_pi;
    while r > PI {
        r -= two_pi;
    }
    while r <= -PI {
        r += two_pi;
    }
    r
}

/// How an arm's iteration ended.
enum ArmExit {
    /// Both residuals below the tolerance at the last evaluated iterate, whose discrepancies
    /// ([`discrepancies`]) these are.
    Residual(Quat, Quat),
    /// A step below the tolerance was taken: the residual angles after it (linear model).
    Step([f64; 2]),
    /// The iteration cap, or a step that is not finite: not converged.
    Stopped,
}

/// The measured `a_f = torso_from_forearm` and `a_f ⊗ (0, a)` (`a` the unit hinge axis), once
/// per arm solve: for `e = exp(q_e a) = (cos(q_e/2), sin(q_e/2) a)`,
/// `a_f ē = cos(q_e/2) a_f − sin(q_e/2) a_f (0, a)`, two scalings instead of a product.
struct Forearm {
    a_f: nalgebra::Quaternion<f64>,
    a_f_axis: nalgebra::Quaternion<f64>,
}

impl Forearm {
    fn new(a_f: &Quat, axis: &Vec3) -> Self {
        let pure_axis = nalgebra::Quaternion::from_imag(*axis);
        Self {
            a_f: *a_f.quaternion(),
            a_f_axis: a_f.quaternion() * pure_axis,
        }
    }

    /// `a_f ē` for the elbow's half-angle `(sin(q_e/2), cos(q_e/2))`.
    #[inline(always)]
    fn times_elbow_inverse(&self, (sin, cos): (f64, f64)) -> nalgebra::Quaternion<f64> {
        self.a_f * cos - self.a_f_axis * sin
    }
}

/// `D_u = f_u⁻¹ A_u = s̄ a_u` and the forearm's discrepancy turned by the elbow,
/// `E D_f Eᵀ = s̄ a_f ē` (`D_f = f_f⁻¹ A_f = ē s̄ a_f`, eq. (9)), for `s = exp(q_s)` and the
/// elbow's half-angle sine and cosine: what the residuals of eq. (10) are read from (module
/// docs).
#[inline(always)]
fn discrepancies(s: &Quat, elbow_half: (f64, f64), a_u: &Quat, forearm: &Forearm) -> (Quat, Quat) {
    let s_bar = s.inverse();
    let d_f = s_bar.quaternion() * forearm.times_elbow_inverse(elbow_half);
    (s_bar * a_u, Quat::new_unchecked(d_f))
}

/// Solves one arm from the measured `a_u = torso_from_upper_arm` and
/// `a_f = torso_from_forearm` (unit quaternions), starting at finite `(q_s, q_e)`;
/// `cos_lin = cos(config.lin_below_rad)`.
fn solve_arm_quat(
    arm: &ArmModel,
    a_u: &Quat,
    a_f: &Quat,
    initial_shoulder: &Vec3,
    initial_elbow_rad: f64,
    config: &IkConfig,
    cos_lin: f64,
) -> ArmSolution {
    let axis = arm.elbow_axis_in_upper_arm;
    let forearm = Forearm::new(a_f, &axis);
    let mut q_s = wrap_rotvec(*initial_shoulder);
    let mut q_e = wrap_angle(initial_elbow_rad);
    // The iterates move by short steps once near the solution: their half angles' sines and
    // cosines are updated from the last ones instead of computed afresh.
    let (mut shoulder_memo, mut elbow_memo) = (so3::SinCosMemo::EMPTY, so3::SinCosMemo::EMPTY);
    // The best evaluated iterate: (cost, q_s, q_e, exp(q_s), the elbow's half-angle sine and
    // cosine), for the discrepancies of the rare exit that needs them again.
    let mut best = (f64::INFINITY, q_s, q_e, Quat::identity(), (0.0, 1.0));
    let mut iterations: u16 = 0;
    let tol_r = config.residual_tolerance_rad;
    let max_step_sq = config.max_step_rad * config.max_step_rad;
    let exit = loop {
        let (s, jr_inv) = so3::exp_quat_and_right_jacobian_inv_near(&q_s, &mut shoulder_memo);
        let elbow_half = elbow_memo.sin_cos(0.5 * q_e);
        let (d_u, d_f_turned) = discrepancies(&s, elbow_half, a_u, &forearm);
        let (r_u, lin_u) = residual(&d_u, cos_lin);
        // E r_f (module docs): |E r_f| = |r_f|, so the cost is the same.
        let (e_r_f, lin_f) = residual(&d_f_turned, cos_lin);
        let cost = r_u.norm_squared() + e_r_f.norm_squared();
        if cost < best.0 {
            best = (cost, q_s, q_e, s, elbow_half);
        }
        if cost <= tol_r * tol_r {
            // Every earlier cost was above the tolerance: this iterate is the best.
            best = (cost, q_s, q_e, s, elbow_half);
            break ArmExit::Residual(d_u, d_f_turned);
        }
        if iterations >= config.max_iterations {
            break ArmExit::Stopped;
        }
        let (xi, mut d_e) = body_step(&axis, &r_u, &e_r_f);
        let mut d_s = jr_inv.apply(&xi);
        // The step's length squared: its root only for a step the trust region shortens.
        let step_sq = d_s.norm_squared() + d_e * d_e;
        if !step_sq.is_finite() {
            break ArmExit::Stopped;
        }
        if step_sq > max_step_sq {
            let k = config.max_step_rad / math::sqrt(step_sq);
            d_s *= k;
            d_e *= k;
        }
        let next_s = wrap_rotvec(q_s + d_s);
        let next_e = wrap_angle(q_e + d_e);
        iterations += 1;
        // The largest component (the step is finite here).
        let tol_s = config.step_tolerance_rad;
        if math::abs(d_s.x) <= tol_s
            && math::abs(d_s.y) <= tol_s
            && math::abs(d_s.z) <= tol_s
            && math::abs(d_e) <= tol_s
        {
            // Newton converges quadratically: after a step this short the remaining error is
            // of the order of its square, so take it and stop without another evaluation.
            // Its residual is the linear model's, r − J δq, to O(|δq|²); the forearm's
            // turned by E, which keeps its norm: E (r_f − Eᵀ ξ − a δq_e) = E r_f − ξ − a δq_e.
            let post_u = r_u - xi;
            let post_f = e_r_f - xi - axis * d_e;
            best.1 = next_s;
            best.2 = next_e;
            break ArmExit::Step([
                residual_angle(&post_u, lin_u),
                residual_angle(&post_f, lin_f),
            ]);
        }
        q_s = next_s;
        q_e = next_e;
    };
    let (best_cost, q_s, q_e, best_s, best_elbow_half) = best;
    let converged = !matches!(exit, ArmExit::Stopped);
    let [res_u, res_f] = match exit {
        ArmExit::Step(residuals) => residuals,
        ArmExit::Residual(d_u, d_f) => [so3::angle_quat(&d_u), so3::angle_quat(&d_f)],
        // No iterate was ever better than infinity (a cost that is not finite): as the
        // identity discrepancies this used to keep.
        ArmExit::Stopped if best_cost == f64::INFINITY => [0.0, 0.0],
        ArmExit::Stopped => {
            let (d_u, d_f) = discrepancies(&best_s, best_elbow_half, a_u, &forearm);
            [so3::angle_quat(&d_u), so3::angle_quat(&d_f)]
        }
    };
    ArmSolution {
        shoulder: q_s,
        elbow_rad: q_e,
        residual_rad: [res_u, res_f],
        status: ArmStatus {
            iterations,
            converged,
            elbow_straight: math::abs(q_e) < config.elbow_straight_below_rad,
            shoulder_near_pi: q_s.norm() > PI - config.near_pi_margin_rad,
        },
    }
}

#[cfg(test)]
mod tests;
