//! Fixed poses the tracker can show instead of a source (`--test-pose`), for the screenshot
//! check: one static body frame and the camera it is seen from.

use crate::camera::{OrbitCamera, ViewPreset};
use crate::session::BodyFrame;
use ubk_core::kinematics::{self, JointVariables};
use ubk_core::model::{BodyModel, SegmentMap, Sides};
use ubk_core::types::{Quat, Vec3};

/// A named static pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TestPose {
    /// Both forearms folded across the front of the chest, the right one over the left,
    /// resting on it: the forearms cross each other and the trunk, and touch it (the
    /// overlaps a depth buffer must resolve per pixel).
    ArmsCrossed,
}

impl TestPose {
    /// The pose for a command-line name (`arms-crossed`).
    pub fn parse(name: &str) -> Option<Self> {
        match name.trim() {
            "arms-crossed" => Some(Self::ArmsCrossed),
            _ => None,
        }
    }

    /// The joint variables of the pose.
    pub fn joints(self) -> JointVariables {
        match self {
            Self::ArmsCrossed => {
                // The upper arm a little forward (a rotation about the torso's y, the
                // subject's left) and turned inward about its long axis (torso z), so that
                // the flexed forearm points across the body, to the other side.
                let arm = |flex_rad: f64, inward_rad: f64| {
                    let inward = Quat::from_axis_angle(&Vec3::z_axis(), inward_rad);
                    let forward = Quat::from_axis_angle(&Vec3::y_axis(), -flex_rad);
                    (forward * inward).scaled_axis()
                };
                JointVariables {
                    waist: Vec3::zeros(),
                    shoulder: Sides {
                        right: arm(0.45, 1.5),
                        left: arm(0.40, -1.5),
                    },
                    elbow_rad: Sides {
                        right: 1.95,
                        left: 1.85,
                    },
                }
            }
        }
    }

    /// One body frame of the pose, pelvis upright.
    pub fn frame(self, model: &BodyModel) -> BodyFrame {
        let joints = self.joints();
        BodyFrame {
            t_secs: 0.0,
            joints,
            pose: kinematics::forward(model, &Quat::identity(), &joints),
            residual_rad: SegmentMap::splat(0.0),
            gaps: SegmentMap::splat(false),
            mag_disturbed: SegmentMap::splat(false),
        }
    }

    /// The camera the pose is checked from: in front of the subject, at the default
    /// distance and target.
    pub fn camera(self) -> OrbitCamera {
        let mut cam = OrbitCamera::default();
        cam.apply_preset(ViewPreset::Front);
        cam
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn explore() {
        let model = BodyModel::from_height(1.75).unwrap();
        let f = TestPose::ArmsCrossed.frame(&model);
        let p = &f.pose;
        for (n, x) in [
            ("sh R", p.shoulder_in_world_m.right),
            ("el R", p.elbow_in_world_m.right),
            ("wr R", p.wrist_in_world_m.right),
            ("sh L", p.shoulder_in_world_m.left),
            ("el L", p.elbow_in_world_m.left),
            ("wr L", p.wrist_in_world_m.left),
            ("waist", p.waist_in_world_m),
            ("neck", p.neck_in_world_m),
        ] {
            println!("{n}: {:.3} {:.3} {:.3}", x.x, x.y, x.z);
        }
    }
}
