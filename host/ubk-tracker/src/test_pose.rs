//! Fixed poses the tracker can show instead of a source (`--test-pose`), for the screenshot
//! check: one static body frame and the camera it is seen from.

use crate::camera::{OrbitCamera, ViewPreset};
use crate::session::BodyFrame;
use ubk_core::kinematics::JointVariables;
use ubk_core::model::{BodyModel, Sides};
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
        BodyFrame::exact(0.0, model, &Quat::identity(), &joints)
    }

    /// The camera the pose is checked from: in front of the subject, close enough that
    /// the forearms are some twenty pixels thick in the tracker's view.
    pub fn camera(self) -> OrbitCamera {
        let mut cam = OrbitCamera::default();
        cam.apply_preset(ViewPreset::Front);
        cam.distance_m = 1.5;
        cam.target_in_world = [0.0, 0.0, 0.35];
        cam
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The forearms lie in front of the chest and the hands reach across the midline, each
    /// to the other side, the right forearm a little in front of the left.
    #[test]
    fn the_arms_cross_in_front_of_the_chest() {
        let model = BodyModel::from_height(1.75).unwrap();
        let f = TestPose::ArmsCrossed.frame(&model);
        let p = &f.pose;
        let (wr, wl) = (p.wrist_in_world_m.right, p.wrist_in_world_m.left);
        let (hr, hl) = (p.hand_tip_in_world_m.right, p.hand_tip_in_world_m.left);
        let (er, el) = (p.elbow_in_world_m.right, p.elbow_in_world_m.left);
        assert!(hr.y > 0.05 && hl.y < -0.05, "hands across: {hr} {hl}");
        assert!(
            er.y < -0.15 && el.y > 0.15,
            "elbows at the sides: {er} {el}"
        );
        for w in [wr, wl, er, el] {
            assert!(w.x > 0.08, "in front of the chest: {w}");
            assert!(
                w.z > p.waist_in_world_m.z && w.z < p.neck_in_world_m.z,
                "{w}"
            );
        }
        assert!(wr.x + er.x > wl.x + el.x, "right in front: {wr} {wl}");
        assert_eq!(TestPose::parse("arms-crossed"), Some(TestPose::ArmsCrossed));
        assert_eq!(TestPose::parse("arms"), None);
        assert!(
            TestPose::ArmsCrossed
                .camera()
                .clip_from_world(2.0)
                .is_finite()
        );
    }
}
