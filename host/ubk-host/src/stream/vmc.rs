//! VMC (Virtual Motion Capture protocol, OSC over UDP) messages from solved frames.
//!
//! ubk is a VMC *Performer*: each frame becomes one OSC bundle (time tag "immediately") with
//!
//! | address | arguments |
//! |---|---|
//! | `/VMC/Ext/OK` | `i 1` (loaded), `i calib_state` (3 calibrated, 0 not), `i 0` (normal mode), `i tracking` (1, or 0 when a sensor had a gap) |
//! | `/VMC/Ext/T` | `f t_secs` (the frame's session time) |
//! | `/VMC/Ext/Root/Pos` | `s "root"`, position 0 0 0, rotation 0 0 0 1 |
//! | `/VMC/Ext/Bone/Pos` × 7 | `s name`, `f px py pz`, `f qx qy qz qw` (Unity axes, scalar last) |
//!
//! for the bones [`BONE_NAMES`]. Every float is `f32` and every int `i32`: receivers such as
//! EVMC4U drop doubles, and a malformed message latches them into a stopped state, so a
//! frame with anything non-finite is refused ([`super::StreamError::NotFinite`]) instead of
//! sent.
//!
//! # Rotations: T-pose rest, local to the parent bone
//!
//! VRM avatars rest in a T-pose (arms horizontal along ±X, palms down) and a normalised VRM
//! bone has identity rotation there, so a VMC bone rotation is the bone's rotation relative
//! to its parent, measured from the T-pose. That is what receivers expect, so it is what we
//! send (not ubk's neutral pose, which would leave the avatar's arms sticking out when the
//! subject's hang). For each segment `s`, in the heading frame H ([`super::unity`]):
//!
//! ```text
//! G_s = heading_from_world · world_from_segment_s · T_sᵀ
//! ```
//!
//! where `T_s` ([`super::unity::tpose_from_neutral`]) lifts the hanging arm into the T-pose
//! (ubk's segment frames coincide with H in the neutral pose, so no separate neutral
//! sample is needed). The local rotations are then Hips = `G_pelvis` (the root stays
//! identity, as SlimeVR does), Spine = `G_pelvis⁻¹ G_torso`, Chest = identity (the torso is
//! one rigid segment), UpperArm = `G_torso⁻¹ G_upper_arm`, LowerArm = `G_upper_arm⁻¹
//! G_forearm`, each mapped to Unity with [`super::unity::unity_from_heading_quat`]. This
//! holds when the bones we do not send (UpperChest, Shoulders) stay at their T-pose
//! identity. Self-check: in the neutral pose LeftUpperArm is `(0, 0, 0.7071, 0.7071)`,
//! +90° about Unity +Z.
//!
//! # Positions: rest offsets
//!
//! IMUs observe no translation, so the positions are constant rest offsets from the body
//! model, in the parent bone's T-pose axes (metres): Hips at the hip-centre height above
//! the root, Spine at the waist joint, Chest halfway from the waist to the neck, the upper
//! arms at the shoulder joint centres (from the Chest: a receiver whose avatar has Shoulder
//! bones, and that applies bone positions, places them relative to those instead), the
//! forearms one upper-arm length out. EVMC4U applies bone positions by default, and all
//! zeros would stack every bone on its parent.

use super::StreamError;
use super::unity::{
    UnityQuat, UnityVec, tpose_from_neutral, unity_from_heading_quat, unity_from_heading_vec,
    world_from_heading,
};
use crate::pipeline::BodyFrame;
use rosc::{OscBundle, OscMessage, OscPacket, OscTime, OscType};
use ubk_core::model::{BodyModel, Segment, SegmentMap, Side, ratios};
use ubk_core::types::{Quat, Vec3};

/// The bones each bundle carries, in order (Unity `HumanBodyBones` names, exact case).
pub const BONE_NAMES: [&str; 7] = [
    "Hips",
    "Spine",
    "Chest",
    "LeftUpperArm",
    "RightUpperArm",
    "LeftLowerArm",
    "RightLowerArm",
];

/// The segment each of [`BONE_NAMES`] follows (`None`: sent as identity).
const BONE_SEGMENTS: [Option<Segment>; 7] = [
    Some(Segment::Pelvis),
    Some(Segment::Torso),
    None,
    Some(Segment::UpperArmL),
    Some(Segment::UpperArmR),
    Some(Segment::ForearmL),
    Some(Segment::ForearmR),
];

/// The segment whose rotation a segment's local rotation is taken from (`None`: the root).
fn parent(segment: Segment) -> Option<Segment> {
    match segment {
        Segment::Pelvis => None,
        Segment::Torso => Some(Segment::Pelvis),
        Segment::UpperArmL | Segment::UpperArmR => Some(Segment::Torso),
        Segment::ForearmL => Some(Segment::UpperArmL),
        Segment::ForearmR => Some(Segment::UpperArmR),
    }
}

/// Where the Chest sits between the waist joint (0) and the neck (1).
const CHEST_FRACTION: f64 = 0.5;

/// One bone of a VMC frame, in Unity's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VmcBone {
    /// The Unity `HumanBodyBones` name.
    pub name: &'static str,
    /// Local position (rest offset from the parent bone), metres.
    pub position_m: UnityVec,
    /// Local rotation relative to the parent bone, from the T-pose, `[x, y, z, w]`.
    pub rotation: UnityQuat,
}

/// The rest offsets of [`BONE_NAMES`], from a body model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VmcSkeleton {
    /// Per bone, in [`BONE_NAMES`] order: the local position, metres, Unity axes.
    pub positions_m: [UnityVec; 7],
}

impl VmcSkeleton {
    /// The rest offsets of `model` for a subject of `body_height_m` (the hips' height above
    /// the floor is `ratios::HIP_HEIGHT` of it; the rest comes from the model).
    pub fn from_model(model: &BodyModel, body_height_m: f64) -> Result<Self, StreamError> {
        if !(body_height_m.is_finite() && (0.5..=2.8).contains(&body_height_m)) {
            return Err(StreamError::BodyHeight(body_height_m));
        }
        let in_tpose = |segment: Segment, offset: Vec3| {
            unity_from_heading_vec(&(tpose_from_neutral(segment) * offset))
        };
        let chest_in_torso = model.neck_in_torso_m * CHEST_FRACTION;
        let upper = |side: Side| {
            in_tpose(
                Segment::Torso,
                model.arms[side].shoulder_in_torso_m - chest_in_torso,
            )
        };
        let lower = |side: Side| in_tpose(side.upper_arm(), model.arms[side].elbow_in_upper_arm_m);
        Ok(Self {
            positions_m: [
                [0.0, ratios::HIP_HEIGHT * body_height_m, 0.0],
                in_tpose(Segment::Pelvis, model.waist_in_pelvis_m),
                in_tpose(Segment::Torso, chest_in_torso),
                upper(Side::Left),
                upper(Side::Right),
                lower(Side::Left),
                lower(Side::Right),
            ],
        })
    }
}

/// Each segment's rotation away from the T-pose in H: `G_s = heading_from_world ·
/// world_from_segment · T_sᵀ`.
fn tpose_rotations(heading: &Quat, frame: &BodyFrame) -> SegmentMap<Quat> {
    let heading_from_world = heading.inverse();
    SegmentMap::from_fn(|s| {
        heading_from_world * frame.pose.world_from_segment[s] * tpose_from_neutral(s).inverse()
    })
}

/// The local rotations of [`BONE_NAMES`] for one frame, in Unity's frame, given the heading
/// frame `world_from_heading`.
pub fn local_rotations(world_from_heading: &Quat, frame: &BodyFrame) -> [UnityQuat; 7] {
    let g = tpose_rotations(world_from_heading, frame);
    BONE_SEGMENTS.map(|segment| match segment {
        None => [0.0, 0.0, 0.0, 1.0],
        Some(s) => {
            let local = match parent(s) {
                None => g[s],
                Some(p) => g[p].inverse() * g[s],
            };
            unity_from_heading_quat(&local)
        }
    })
}

/// The inverse of [`local_rotations`], for receivers and tests: every segment's
/// `world_from_segment` from the bones' local rotations (in [`BONE_NAMES`] order, Unity
/// `[x, y, z, w]`, normalised here) and the heading frame the sender used.
pub fn world_from_segment_of_bones(
    world_from_heading: &Quat,
    rotations: &[UnityQuat; 7],
) -> SegmentMap<Quat> {
    let local = rotations.map(|r| super::unity::heading_from_unity_quat(&r));
    let mut g = SegmentMap::splat(Quat::identity());
    // Parents come before children in BONE_NAMES; the Chest (identity) is skipped.
    for (i, segment) in BONE_SEGMENTS.iter().enumerate() {
        if let Some(s) = *segment {
            g[s] = match parent(s) {
                None => local[i],
                Some(p) => g[p] * local[i],
            };
        }
    }
    SegmentMap::from_fn(|s| world_from_heading * g[s] * tpose_from_neutral(s))
}

/// Turns frames into VMC bundles.
#[derive(Debug, Clone)]
pub struct VmcEncoder {
    skeleton: VmcSkeleton,
    world_from_heading: Option<Quat>,
    calibrated: bool,
}

impl VmcEncoder {
    /// An encoder with `skeleton`'s rest offsets. The heading frame is taken from the first
    /// frame encoded (the avatar faces Unity +Z the way the subject faced then), unless set
    /// with [`VmcEncoder::set_world_from_heading`].
    pub fn new(skeleton: VmcSkeleton) -> Self {
        Self {
            skeleton,
            world_from_heading: None,
            calibrated: false,
        }
    }

    /// Fixes the heading frame H (a rotation about world z).
    pub fn set_world_from_heading(&mut self, world_from_heading: Quat) {
        self.world_from_heading = Some(world_from_heading);
    }

    /// The heading frame in use, once known.
    pub fn world_from_heading(&self) -> Option<Quat> {
        self.world_from_heading
    }

    /// Whether `/VMC/Ext/OK` reports the mounts as calibrated (state 3) or not (0).
    pub fn set_calibrated(&mut self, calibrated: bool) {
        self.calibrated = calibrated;
    }

    /// The bones of one frame (latches the heading frame on the first call).
    pub fn bones(&mut self, frame: &BodyFrame) -> [VmcBone; 7] {
        let heading = *self.world_from_heading.get_or_insert_with(|| {
            world_from_heading(&frame.pose.world_from_segment[Segment::Pelvis])
        });
        let rotations = local_rotations(&heading, frame);
        let mut i = 0;
        BONE_NAMES.map(|name| {
            let bone = VmcBone {
                name,
                position_m: self.skeleton.positions_m[i],
                rotation: rotations[i],
            };
            i += 1;
            bone
        })
    }

    /// Writes one frame's bundle into `out`, replacing what it held; on an error nothing is
    /// written.
    pub fn encode(&mut self, frame: &BodyFrame, out: &mut Vec<u8>) -> Result<(), StreamError> {
        let bones = self.bones(frame);
        let mut content = Vec::with_capacity(3 + bones.len());
        content.push(message(
            "/VMC/Ext/OK",
            vec![
                OscType::Int(1),
                OscType::Int(if self.calibrated { 3 } else { 0 }),
                OscType::Int(0),
                OscType::Int(i32::from(!frame.any_gap())),
            ],
        ));
        content.push(message("/VMC/Ext/T", vec![float(frame.t_secs, frame)?]));
        content.push(message(
            "/VMC/Ext/Root/Pos",
            vec![
                OscType::String("root".into()),
                OscType::Float(0.0),
                OscType::Float(0.0),
                OscType::Float(0.0),
                OscType::Float(0.0),
                OscType::Float(0.0),
                OscType::Float(0.0),
                OscType::Float(1.0),
            ],
        ));
        for bone in &bones {
            let mut args = Vec::with_capacity(8);
            args.push(OscType::String(bone.name.into()));
            for v in bone.position_m.iter().chain(&bone.rotation) {
                args.push(float(*v, frame)?);
            }
            content.push(message("/VMC/Ext/Bone/Pos", args));
        }
        super::encode_bundle(content, out)
    }
}

/// One OSC message.
pub(super) fn message(addr: &str, args: Vec<OscType>) -> OscPacket {
    OscPacket::Message(OscMessage {
        addr: addr.into(),
        args,
    })
}

/// A finite value as an OSC `f`; a non-finite one refuses the frame.
pub(super) fn float(v: f64, frame: &BodyFrame) -> Result<OscType, StreamError> {
    let f = v as f32;
    if f.is_finite() {
        Ok(OscType::Float(f))
    } else {
        Err(StreamError::NotFinite {
            t_secs: frame.t_secs,
        })
    }
}

/// The OSC time tag "immediately" (1 in the fraction, 0 seconds).
pub(super) const IMMEDIATELY: OscTime = OscTime {
    seconds: 0,
    fractional: 1,
};

/// A bundle of `content` with the "immediately" time tag.
pub(super) fn bundle(content: Vec<OscPacket>) -> OscPacket {
    OscPacket::Bundle(OscBundle {
        timetag: IMMEDIATELY,
        content,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ubk_core::kinematics::JointVariables;

    fn frame(world_from_pelvis: Quat, joints: JointVariables) -> BodyFrame {
        let model = BodyModel::default();
        BodyFrame::exact(1.25, &model, &world_from_pelvis, &joints)
    }

    fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < tol)
    }

    #[test]
    fn the_neutral_pose_hangs_the_arms_from_the_tpose() {
        // The subject faces north-west: the heading frame takes it out.
        let pelvis = Quat::from_axis_angle(&Vec3::z_axis(), 2.3);
        let mut encoder = VmcEncoder::new(
            VmcSkeleton::from_model(&BodyModel::default(), 1.75).expect("valid height"),
        );
        let bones = encoder.bones(&frame(pelvis, JointVariables::ZERO));
        let h = core::f64::consts::FRAC_1_SQRT_2;
        let identity = [0.0, 0.0, 0.0, 1.0];
        for (bone, expected) in bones.iter().zip([
            identity,
            identity,
            identity,
            [0.0, 0.0, h, h],
            [0.0, 0.0, -h, h],
            identity,
            identity,
        ]) {
            assert!(
                close(&bone.rotation, &expected, 1e-12),
                "{}: {:?}",
                bone.name,
                bone.rotation
            );
        }
        // Rest offsets: the left forearm hangs one upper-arm length out along −X, the right
        // along +X; the hips are above the root.
        assert!(bones[5].position_m[0] < -0.3 && bones[6].position_m[0] > 0.3);
        assert!(bones[0].position_m[1] > 0.8);
    }

    #[test]
    fn bones_invert_back_to_the_solved_segments() {
        let joints = JointVariables {
            waist: Vec3::new(0.1, 0.2, -0.3),
            shoulder: ubk_core::model::Sides {
                right: Vec3::new(0.4, -0.6, 0.2),
                left: Vec3::new(-0.9, 0.3, 0.5),
            },
            elbow_rad: ubk_core::model::Sides {
                right: 1.1,
                left: 0.4,
            },
        };
        let pelvis = Quat::from_euler_angles(0.1, -0.2, 0.7);
        let f = frame(pelvis, joints);
        let mut encoder = VmcEncoder::new(
            VmcSkeleton::from_model(&BodyModel::default(), 1.75).expect("valid height"),
        );
        let rotations = encoder.bones(&f).map(|b| b.rotation);
        let heading = encoder.world_from_heading().expect("latched");
        let back = world_from_segment_of_bones(&heading, &rotations);
        for s in Segment::ALL {
            assert!(
                back[s].angle_to(&f.pose.world_from_segment[s]) < 1e-12,
                "{s:?}"
            );
        }
    }

    #[test]
    fn a_non_finite_frame_is_refused_not_sent() {
        let mut f = frame(Quat::identity(), JointVariables::ZERO);
        f.t_secs = f64::NAN;
        let mut encoder = VmcEncoder::new(
            VmcSkeleton::from_model(&BodyModel::default(), 1.75).expect("valid height"),
        );
        let mut out = vec![1, 2, 3];
        assert!(matches!(
            encoder.encode(&f, &mut out),
            Err(StreamError::NotFinite { .. })
        ));
    }
}
