//! The body-model file (TOML on the host, feature `serde`): a body height from which every
//! length defaults ([`BodyModel::from_height`]), plus optional overrides of any offset, axis
//! or sensor mount. A documented example is `crates/ubk-core/body-model.example.toml`.
//!
//! Quaternions are tables `{ w, x, y, z }` (Hamilton, scalar first), vectors `[x, y, z]` in
//! metres in the parent segment's frame. Unknown keys are errors, so a typo is not silently
//! ignored. Parse with any serde format, e.g. `toml::from_str::<BodyModelFile>(text)?.to_model()?`.

use super::{BodyModel, ModelError, Segment, SegmentMap, Side};
use crate::types::{Quat, Vec3};
use nalgebra::Quaternion;

/// A quaternion as a file shows it: Hamilton, scalar first.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QuatWxyz {
    /// Scalar part.
    pub w: f64,
    /// First vector part.
    pub x: f64,
    /// Second vector part.
    pub y: f64,
    /// Third vector part.
    pub z: f64,
}

impl From<Quat> for QuatWxyz {
    fn from(q: Quat) -> Self {
        Self {
            w: q.w,
            x: q.i,
            y: q.j,
            z: q.k,
        }
    }
}

impl QuatWxyz {
    /// The unit quaternion, if finite and of norm 1 within 1e-6 (then renormalised).
    pub fn to_quat(self) -> Option<Quat> {
        crate::so3::validate_quat(&Quaternion::new(self.w, self.x, self.y, self.z), 1e-6).ok()
    }
}

/// Optional overrides of one arm's geometry (see [`super::ArmModel`] for each field).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmFile {
    /// Shoulder joint centre from the waist joint, torso frame, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shoulder_in_torso_m: Option<[f64; 3]>,
    /// Elbow from the shoulder, upper-arm frame, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub elbow_in_upper_arm_m: Option<[f64; 3]>,
    /// Wrist from the elbow, forearm frame, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wrist_in_forearm_m: Option<[f64; 3]>,
    /// Fingertip from the elbow, forearm frame, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hand_tip_in_forearm_m: Option<[f64; 3]>,
    /// Unit elbow hinge axis, upper-arm frame.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub elbow_axis_in_upper_arm: Option<[f64; 3]>,
}

/// Optional sensor mounts `segment_from_sensor`, one per segment (identity when absent).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MountsFile {
    /// Pelvis sensor mount.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pelvis: Option<QuatWxyz>,
    /// Torso sensor mount.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub torso: Option<QuatWxyz>,
    /// Right upper-arm sensor mount.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub upper_arm_r: Option<QuatWxyz>,
    /// Right forearm sensor mount.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub forearm_r: Option<QuatWxyz>,
    /// Left upper-arm sensor mount.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub upper_arm_l: Option<QuatWxyz>,
    /// Left forearm sensor mount.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub forearm_l: Option<QuatWxyz>,
}

impl MountsFile {
    fn get(&self, s: Segment) -> Option<QuatWxyz> {
        match s {
            Segment::Pelvis => self.pelvis,
            Segment::Torso => self.torso,
            Segment::UpperArmR => self.upper_arm_r,
            Segment::ForearmR => self.forearm_r,
            Segment::UpperArmL => self.upper_arm_l,
            Segment::ForearmL => self.forearm_l,
        }
    }

    /// Every mount of `m`, written out.
    pub fn from_map(m: &SegmentMap<Quat>) -> Self {
        let q = |s: Segment| Some(QuatWxyz::from(m[s]));
        Self {
            pelvis: q(Segment::Pelvis),
            torso: q(Segment::Torso),
            upper_arm_r: q(Segment::UpperArmR),
            forearm_r: q(Segment::ForearmR),
            upper_arm_l: q(Segment::UpperArmL),
            forearm_l: q(Segment::ForearmL),
        }
    }
}

/// The body-model file.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyModelFile {
    /// Body height, m: every length not overridden is scaled from it.
    pub height_m: f64,
    /// Waist joint centre from the pelvis origin, pelvis frame, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub waist_in_pelvis_m: Option<[f64; 3]>,
    /// Right-arm overrides.
    #[serde(default)]
    pub right_arm: ArmFile,
    /// Left-arm overrides.
    #[serde(default)]
    pub left_arm: ArmFile,
    /// Sensor mounts.
    #[serde(default)]
    pub mounts: MountsFile,
}

impl BodyModelFile {
    /// A file that reproduces `model` exactly (every field written out).
    pub fn from_model(height_m: f64, model: &BodyModel) -> Self {
        let v = |v: Vec3| Some([v.x, v.y, v.z]);
        let arm = |side: Side| {
            let a = &model.arms[side];
            ArmFile {
                shoulder_in_torso_m: v(a.shoulder_in_torso_m),
                elbow_in_upper_arm_m: v(a.elbow_in_upper_arm_m),
                wrist_in_forearm_m: v(a.wrist_in_forearm_m),
                hand_tip_in_forearm_m: v(a.hand_tip_in_forearm_m),
                elbow_axis_in_upper_arm: v(a.elbow_axis_in_upper_arm),
            }
        };
        Self {
            height_m,
            waist_in_pelvis_m: v(model.waist_in_pelvis_m),
            right_arm: arm(Side::Right),
            left_arm: arm(Side::Left),
            mounts: MountsFile::from_map(&model.segment_from_sensor),
        }
    }

    /// The model: [`BodyModel::from_height`] with the overrides applied, then validated.
    pub fn to_model(&self) -> Result<BodyModel, ModelError> {
        let mut m = BodyModel::from_height(self.height_m)?;
        let set = |dst: &mut Vec3, src: Option<[f64; 3]>| {
            if let Some([x, y, z]) = src {
                *dst = Vec3::new(x, y, z);
            }
        };
        set(&mut m.waist_in_pelvis_m, self.waist_in_pelvis_m);
        for (side, f) in [(Side::Right, &self.right_arm), (Side::Left, &self.left_arm)] {
            let a = &mut m.arms[side];
            set(&mut a.shoulder_in_torso_m, f.shoulder_in_torso_m);
            set(&mut a.elbow_in_upper_arm_m, f.elbow_in_upper_arm_m);
            set(&mut a.wrist_in_forearm_m, f.wrist_in_forearm_m);
            set(&mut a.hand_tip_in_forearm_m, f.hand_tip_in_forearm_m);
            set(&mut a.elbow_axis_in_upper_arm, f.elbow_axis_in_upper_arm);
        }
        for segment in Segment::ALL {
            if let Some(q) = self.mounts.get(segment) {
                m.segment_from_sensor[segment] =
                    q.to_quat().ok_or(ModelError::BadMount { segment })?;
            }
        }
        m.validate()?;
        Ok(m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const EXAMPLE: &str = include_str!("../../body-model.example.toml");

    #[test]
    fn the_documented_example_parses() {
        let file: BodyModelFile = toml::from_str(EXAMPLE).unwrap();
        let m = file.to_model().unwrap();
        assert!((m.arms.right.elbow_in_upper_arm_m.z + 0.33).abs() < 1e-12);
        let mount = m.segment_from_sensor[Segment::UpperArmR];
        assert!((mount.angle() - core::f64::consts::FRAC_PI_2).abs() < 1e-9);
    }

    #[test]
    fn height_only_is_the_default_model() {
        let file: BodyModelFile = toml::from_str("height_m = 1.7").unwrap();
        assert_eq!(
            file.to_model().unwrap(),
            BodyModel::from_height(1.7).unwrap()
        );
    }

    #[test]
    fn round_trip_through_toml() {
        let mut m = BodyModel::from_height(1.62).unwrap();
        m.segment_from_sensor[Segment::ForearmL] = crate::so3::exp_quat(&Vec3::new(0.3, -0.2, 1.1));
        let text = toml::to_string(&BodyModelFile::from_model(1.62, &m)).unwrap();
        let back: BodyModelFile = toml::from_str(&text).unwrap();
        let back = back.to_model().unwrap();
        assert!((back.waist_in_pelvis_m - m.waist_in_pelvis_m).norm() < 1e-15);
        let a = back.segment_from_sensor[Segment::ForearmL];
        assert!(a.angle_to(&m.segment_from_sensor[Segment::ForearmL]) < 1e-12);
    }

    #[test]
    fn bad_files_are_errors() {
        assert!(toml::from_str::<BodyModelFile>("height_m = 1.7\ntypo = 1").is_err());
        let f: BodyModelFile = toml::from_str(
            "height_m = 1.7\n[mounts]\ntorso = { w = 2.0, x = 0.0, y = 0.0, z = 0.0 }",
        )
        .unwrap();
        assert_eq!(
            f.to_model(),
            Err(ModelError::BadMount {
                segment: Segment::Torso
            })
        );
        let f: BodyModelFile = toml::from_str("height_m = 9.0").unwrap();
        assert_eq!(f.to_model(), Err(ModelError::HeightOutOfRange));
    }
}
