//! The one place the pipeline calls ubk-core's IK (§II.B: eqs. (7)–(12)), so that a change
//! of its API touches one file.

use ubk_core::ik::{self, IkConfig, IkSolution};
use ubk_core::kinematics::JointVariables;
use ubk_core::model::{BodyModel, SegmentMap};
use ubk_core::types::Quat;

/// Solves one frame from every sensor's `world_from_sensor`, warm-started at `initial`.
/// `None` when the IK refuses the input (a non-unit quaternion, an invalid model).
pub fn solve(
    model: &BodyModel,
    world_from_sensor: &SegmentMap<Quat>,
    initial: &JointVariables,
    config: &IkConfig,
) -> Option<IkSolution> {
    ik::solve_from(model, world_from_sensor, initial, config).ok()
}
