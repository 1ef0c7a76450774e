//! From six time-aligned sensor orientations to a solved body frame.
//!
//! [`FrameSolver`] owns the body model (with its sensor mounts) and the IK warm start; given
//! every sensor's `world_from_sensor` at one instant it returns a [`BodyFrame`]: the eleven
//! joint variables, every segment's orientation, the joint positions by forward kinematics
//! and the per-sensor residuals.

use ubk_core::ik::IkConfig;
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
}

impl BodyFrame {
    /// Every segment's orientation `world_from_segment` (from the solved pose).
    pub fn world_from_segment(&self) -> &SegmentMap<Quat> {
        &self.pose.world_from_segment
    }

    /// True if any sensor had a gap.
    pub fn any_gap(&self) -> bool {
        self.gaps.0.iter().any(|g| *g)
    }
}

/// Solves frames for one body model.
#[derive(Debug, Clone)]
pub struct FrameSolver {
    model: BodyModel,
    config: IkConfig,
    warm_start: JointVariables,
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
            config: IkConfig::default(),
            warm_start: JointVariables::ZERO,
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
    }

    /// Starts the next solve from the neutral pose.
    pub fn reset(&mut self) {
        self.warm_start = JointVariables::ZERO;
    }

    /// Solves one instant from every sensor's `world_from_sensor`.
    pub fn solve(
        &mut self,
        t_secs: f64,
        world_from_sensor: &SegmentMap<Quat>,
        gaps: SegmentMap<bool>,
        mag_disturbed: SegmentMap<bool>,
    ) -> BodyFrame {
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
        match crate::ik_bridge::solve(
            &self.model,
            world_from_sensor,
            &self.warm_start,
            &self.config,
        ) {
            Some(solution) if solution.joints.is_finite() => {
                self.warm_start = solution.joints;
                residual_rad = solution.residual_deg.map(|_, d| d.to_radians());
            }
            // A refused frame keeps the previous pose (flagged as a gap by the caller's data).
            _ => {}
        }
        let pose = kinematics::forward(&self.model, &world_from_pelvis, &self.warm_start);
        BodyFrame {
            t_secs,
            joints: self.warm_start,
            pose,
            residual_rad,
            gaps,
            mag_disturbed,
        }
    }
}
