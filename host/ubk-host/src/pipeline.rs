//! From six time-aligned sensor orientations to a solved body frame.
//!
//! [`FrameSolver`] owns the body model (with its sensor mounts) and an [`IkSolver`], whose warm
//! start (extrapolated along the motion, as `ubk bench ik` measures it) it keeps; given
//! every sensor's `world_from_sensor` at one instant it returns a [`BodyFrame`]: the eleven
//! joint variables, every segment's orientation, the joint positions by forward kinematics
//! and the per-sensor residuals.

use crate::confidence::{self, FrameQuality};
use ubk_core::ik::{CheckedModel, IkError, IkSolver};
use ubk_core::kinematics::{self, BodyPose, JointVariables};
use ubk_core::model::{BodyModel, Segment, SegmentMap};
use ubk_core::types::Quat;

/// One solved instant of the body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyFrame {
    /// Time of the frame, seconds (session time for live sources, recording time offline).
    pub t_secs: f64,
    /// The eleven joint variables.
    pub joints: JointVariables,
    /// Forward kinematics of `joints`: every segment's orientation and the waist, shoulder,
    /// elbow and wrist positions (world frame, pelvis origin at the world origin).
    pub pose: BodyPose,
    /// Per sensor: the angle between its measured segment orientation and the solved one,
    /// radians (what the IK could not explain: mount error, soft tissue, a bad sensor).
    pub residual_rad: SegmentMap<f64>,
    /// Per sensor: its orientation at `t_secs` was not a genuine interpolation (samples
    /// missing around it, or the board is silent).
    pub gaps: SegmentMap<bool>,
    /// Per sensor: the board reported a disturbed magnetic field.
    pub mag_disturbed: SegmentMap<bool>,
    /// Per sensor: the board's fusion reported it at rest (its orientation is then more
    /// accurate: [`crate::confidence::REST_FACTOR`]).
    pub rest: SegmentMap<bool>,
    /// The IK refused this frame's orientations (not finite, not rotations, or a model it
    /// cannot use): the joints and pose are the previous frame's, held, and nothing here was
    /// measured.
    pub refused: bool,
    /// Each arm's IK residual and every joint's confidence ([`crate::confidence`]); every
    /// joint unknown (confidence 0) for a refused solve.
    pub quality: FrameQuality,
}

impl BodyFrame {
    /// The frame of a pose stated exactly (a fixed test pose, a scripted frame): `joints` at
    /// `t_secs` with the pelvis at `world_from_pelvis`, its forward kinematics through
    /// `model`, no residual and nothing flagged. The quality is the default one (it is not
    /// measured).
    pub fn exact(
        t_secs: f64,
        model: &BodyModel,
        world_from_pelvis: &Quat,
        joints: &JointVariables,
    ) -> Self {
        Self {
            t_secs,
            joints: *joints,
            pose: kinematics::forward(model, world_from_pelvis, joints),
            residual_rad: SegmentMap::splat(0.0),
            gaps: SegmentMap::splat(false),
            mag_disturbed: SegmentMap::splat(false),
            quality: FrameQuality::default(),
            rest: SegmentMap::splat(false),
            refused: false,
        }
    }

    /// Every segment's orientation `world_from_segment` (from the solved pose).
    pub fn world_from_segment(&self) -> &SegmentMap<Quat> {
        &self.pose.world_from_segment
    }

    /// True if any sensor had a gap.
    pub fn any_gap(&self) -> bool {
        self.gaps.0.iter().any(|g| *g)
    }
}

/// What is known of each sensor at a frame's instant besides its orientation: the flags a
/// [`BodyFrame`] carries. All clear by default.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorStates {
    /// The orientation was not a genuine interpolation (samples missing around it, or the
    /// board is silent).
    pub gaps: SegmentMap<bool>,
    /// The board reported a disturbed magnetic field.
    pub mag_disturbed: SegmentMap<bool>,
    /// The board's fusion reported it at rest.
    pub rest: SegmentMap<bool>,
}

impl Default for SensorStates {
    fn default() -> Self {
        Self {
            gaps: SegmentMap::splat(false),
            mag_disturbed: SegmentMap::splat(false),
            rest: SegmentMap::splat(false),
        }
    }
}

/// Solves frames for one body model.
#[derive(Debug, Clone)]
pub struct FrameSolver {
    model: BodyModel,
    /// `model`, checked once for the IK (a model it cannot use refuses every frame, as a
    /// per-frame check would).
    checked: Result<CheckedModel, IkError>,
    /// The IK, with its warm start from the previous frames.
    ik: IkSolver,
    /// The last solved joint variables: what a refused frame shows.
    joints: JointVariables,
    /// Per sensor, the heading alignment applied to its readings before anything else;
    /// `None` when every one is the identity (no two-pose calibration), which keeps the
    /// six rotations off the per-frame path.
    alignment: Option<SegmentMap<Quat>>,
}

impl FrameSolver {
    /// A solver for `model` (its mounts turn sensor orientations into segment ones).
    pub fn new(model: BodyModel) -> Self {
        Self {
            model,
            checked: CheckedModel::new(&model),
            ik: IkSolver::default(),
            joints: JointVariables::ZERO,
            alignment: None,
        }
    }

    /// Sets the per-sensor heading alignment `R_z(h_n)` applied to every reading
    /// (`CalibrationOutcome::alignment`; identity after a one-pose calibration).
    pub fn set_alignment(&mut self, alignment: SegmentMap<Quat>) {
        let identity = alignment.iter().all(|(_, q)| *q == Quat::identity());
        self.alignment = (!identity).then_some(alignment);
    }

    /// The body model in use.
    pub fn model(&self) -> &BodyModel {
        &self.model
    }

    /// Replaces the model (e.g. with calibrated mounts).
    pub fn set_model(&mut self, model: BodyModel) {
        self.model = model;
        self.checked = CheckedModel::new(&model);
    }

    /// Starts the next solve from the neutral pose.
    pub fn reset(&mut self) {
        self.ik.reset();
        self.joints = JointVariables::ZERO;
    }

    /// Solves one instant from every sensor's `world_from_sensor` and what is known of
    /// each sensor then (`states`, carried into the frame).
    pub fn solve(
        &mut self,
        t_secs: f64,
        world_from_sensor: &SegmentMap<Quat>,
        states: SensorStates,
    ) -> BodyFrame {
        let SensorStates {
            gaps,
            mag_disturbed,
            rest,
        } = states;
        let aligned;
        let world_from_sensor = match &self.alignment {
            Some(a) => {
                aligned = SegmentMap::from_fn(|s| a[s] * world_from_sensor[s]);
                &aligned
            }
            None => world_from_sensor,
        };
        let world_from_pelvis = self
            .model
            .world_from_segment(Segment::Pelvis, &world_from_sensor[Segment::Pelvis]);
        let mut residual_rad = SegmentMap::splat(0.0);
        let mut quality = FrameQuality::default();
        let mut refused = true;
        // The IK's own wrists are not asked for: the forward kinematics below gives every
        // joint position, the wrists included.
        let solved = match &self.checked {
            Ok(model) => self.ik.solve_checked(model, world_from_sensor),
            Err(e) => Err(*e),
        };
        match solved {
            Ok(solution) if solution.joints.is_finite() => {
                self.joints = solution.joints;
                residual_rad = solution.residual_rad;
                quality = confidence::frame_quality(
                    &residual_rad,
                    &gaps,
                    &mag_disturbed,
                    &rest,
                    confidence::FUSION_SIGMA_RAD,
                    None,
                );
                refused = false;
            }
            // The IK never returns non-finite joints for valid input; should it, the next
            // solve must not start from them.
            Ok(_) => self.ik.set_warm_start(self.joints),
            // A refused frame keeps the previous pose (flagged `refused`); the IK's warm
            // start is untouched by it.
            Err(_) => {}
        }
        let pose = kinematics::forward(&self.model, &world_from_pelvis, &self.joints);
        BodyFrame {
            t_secs,
            joints: self.joints,
            pose,
            residual_rad,
            gaps,
            mag_disturbed,
            rest,
            refused,
            quality,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ubk_core::model::{Side, Sides};
    use ubk_core::so3;
    use ubk_core::types::Vec3;

    /// Six sensor readings along a smooth 100 Hz motion, through non-trivial mounts.
    fn trajectory(model: &BodyModel, frames: usize) -> Vec<SegmentMap<Quat>> {
        (0..frames)
            .map(|k| {
                let t = k as f64 / 100.0;
                let q = JointVariables {
                    waist: Vec3::new(0.1 * t.sin(), 0.2 * t, -0.1),
                    shoulder: Sides {
                        right: Vec3::new(-0.4, -0.7 + 0.5 * t.cos(), 0.3 * t),
                        left: Vec3::new(0.5, -0.3, -0.6 * t),
                    },
                    elbow_rad: Sides {
                        right: 1.2 + 0.8 * t,
                        left: 0.8 - 0.4 * t,
                    },
                };
                let pelvis = so3::exp_quat(&Vec3::new(0.02, -0.03, 0.5 + t));
                kinematics::forward(model, &pelvis, &q).world_from_sensor(model)
            })
            .collect()
    }

    fn model() -> BodyModel {
        let mounts = SegmentMap::from_fn(|s| {
            let i = s.index() as f64;
            so3::exp_quat(&Vec3::new(0.3 * i - 0.7, 0.5 - 0.2 * i, 0.9 * (i - 2.5)))
        });
        BodyModel::from_height(1.75).unwrap().with_mounts(mounts)
    }

    #[test]
    fn frames_are_solved_as_the_ik_solver_solves_them() {
        // The live path must be the one `ubk bench ik` measures: IkSolver with its
        // extrapolated warm start, not a solve from the previous frame's solution.
        let model = model();
        let mut frames = FrameSolver::new(model);
        let mut ik = IkSolver::default();
        for sensors in trajectory(&model, 50) {
            let frame = frames.solve(0.0, &sensors, SensorStates::default());
            let expected = ik.solve(&model, &sensors).unwrap();
            assert_eq!(frame.joints, expected.joints);
            for side in Side::ALL {
                let seg = side.forearm();
                assert_eq!(frame.residual_rad[seg], expected.residual_rad[seg]);
            }
        }
    }

    #[test]
    fn a_refused_frame_keeps_the_pose_and_the_warm_start() {
        let model = model();
        let readings = trajectory(&model, 20);
        let mut frames = FrameSolver::new(model);
        let mut ik = IkSolver::default();
        let no = SensorStates::default();
        for (k, sensors) in readings.iter().enumerate() {
            if k == 10 {
                let mut bad = *sensors;
                bad[Segment::ForearmL] =
                    Quat::new_unchecked(nalgebra::Quaternion::new(f64::NAN, 0.0, 0.0, 0.0));
                let before = frames.solve(0.0, &readings[k - 1], no).joints;
                let frame = frames.solve(0.0, &bad, no);
                assert_eq!(frame.joints, before);
                assert!(frame.refused);
                assert!(
                    frame
                        .pose
                        .wrist_in_world_m
                        .left
                        .iter()
                        .all(|v| v.is_finite())
                );
                // Re-solving frame k − 1 above moved both solvers the same way.
                ik.solve(&model, &readings[k - 1]).unwrap();
            }
            let frame = frames.solve(0.0, sensors, no);
            assert!(!frame.refused);
            assert_eq!(frame.joints, ik.solve(&model, sensors).unwrap().joints);
        }
    }
}
