//! The paper's upper body (§II.A, Fig. 1): six segments, eleven joint variables, one sensor
//! per segment.
//!
//! ```text
//!                 torso ── shoulder R (spherical) ── upper arm R ── elbow R (hinge) ── forearm R
//!                   │   └─ shoulder L (spherical) ── upper arm L ── elbow L (hinge) ── forearm L
//!            waist (spherical)
//!                   │
//!      pelvis (grounded at the world origin, orientation measured)
//! ```
//!
//! # Frames and joint centres (our choices; the paper leaves them open)
//!
//! Every segment frame is x anterior, y left, z superior **in the neutral pose** (standing,
//! arms hanging, palms facing the thighs), for both sides alike (no mirrored frames); each
//! segment's frame then moves with it, and every joint rotation is the identity in the
//! neutral pose. Origins:
//!
//! - pelvis: the midpoint of the two hip joint centres, at the world origin;
//! - torso: the waist joint centre ([`BodyModel::waist_in_pelvis_m`]);
//! - upper arm: the shoulder (glenohumeral) joint centre ([`ArmModel::shoulder_in_torso_m`]);
//! - forearm (with the hand, one rigid body): the elbow joint centre
//!   ([`ArmModel::elbow_in_upper_arm_m`]); the wrist is at [`ArmModel::wrist_in_forearm_m`].
//!
//! The elbow hinge axis in the upper-arm frame is −y ([`ArmModel::elbow_axis_in_upper_arm`]):
//! a positive elbow angle swings the hanging forearm forward, i.e. it is elbow flexion, on
//! both sides. The carrying angle is neglected (the axis is a field: tilt it if you measure
//! one).
//!
//! # Anthropometry
//!
//! [`BodyModel::from_height`] scales segment lengths with the ratios of Drillis & Contini
//! (1966), as reproduced in D. A. Winter, *Biomechanics and Motor Control of Human Movement*,
//! 4th ed., Wiley 2009, Fig. 4.1 (segment lengths as fractions of body height H):
//! shoulder height 0.818 H, shoulder (biacromial) width 0.259 H, upper arm 0.186 H,
//! forearm (elbow to wrist) 0.146 H, hand 0.108 H, hip width 0.191 H, hip (greater
//! trochanter) height 0.530 H. The waist joint is placed 0.100 H above the hip centres
//! (≈ the iliac crests, ~L4/L5); that figure is our assumption, not Winter's. The head top
//! is at 1.000 H.
//!
//! # Sensors
//!
//! Each segment carries one sensor. Its mount is `segment_from_sensor`, a constant rotation:
//! `world_from_segment = world_from_sensor · sensor_from_segment`
//! (with `sensor_from_segment = segment_from_sensorᵀ`). The default mounts are the identity
//! (a sensor aligned with its segment); [`crate::calib`] estimates them from a static pose.

use crate::so3;
use crate::types::{Quat, Vec3};
use core::fmt;
use core::ops::{Index, IndexMut};

/// One of the six rigid segments of the model, each carrying one sensor.
///
/// The discriminant is the index into a [`SegmentMap`] and is stable (it may appear in files
/// and on the wire): never reorder.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum Segment {
    /// The pelvis: the grounded root.
    Pelvis = 0,
    /// The torso (trunk above the waist joint).
    Torso = 1,
    /// The right upper arm.
    UpperArmR = 2,
    /// The right forearm, hand included.
    ForearmR = 3,
    /// The left upper arm.
    UpperArmL = 4,
    /// The left forearm, hand included.
    ForearmL = 5,
}

impl Segment {
    /// Number of segments (and of sensors).
    pub const COUNT: usize = 6;
    /// Every segment, in index order.
    pub const ALL: [Segment; Segment::COUNT] = [
        Segment::Pelvis,
        Segment::Torso,
        Segment::UpperArmR,
        Segment::ForearmR,
        Segment::UpperArmL,
        Segment::ForearmL,
    ];

    /// The index of this segment in a [`SegmentMap`].
    #[inline]
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The segment with this index, if any.
    pub const fn from_index(index: usize) -> Option<Segment> {
        if index < Self::COUNT {
            Some(Self::ALL[index])
        } else {
            None
        }
    }

    /// The parent segment in the kinematic tree (`None` for the pelvis).
    pub const fn parent(self) -> Option<Segment> {
        match self {
            Segment::Pelvis => None,
            Segment::Torso => Some(Segment::Pelvis),
            Segment::UpperArmR | Segment::UpperArmL => Some(Segment::Torso),
            Segment::ForearmR => Some(Segment::UpperArmR),
            Segment::ForearmL => Some(Segment::UpperArmL),
        }
    }

    /// The arm this segment belongs to (`None` for pelvis and torso).
    pub const fn side(self) -> Option<Side> {
        match self {
            Segment::UpperArmR | Segment::ForearmR => Some(Side::Right),
            Segment::UpperArmL | Segment::ForearmL => Some(Side::Left),
            Segment::Pelvis | Segment::Torso => None,
        }
    }

    /// A snake_case name (`"upper_arm_r"`), as used in files.
    pub const fn name(self) -> &'static str {
        match self {
            Segment::Pelvis => "pelvis",
            Segment::Torso => "torso",
            Segment::UpperArmR => "upper_arm_r",
            Segment::ForearmR => "forearm_r",
            Segment::UpperArmL => "upper_arm_l",
            Segment::ForearmL => "forearm_l",
        }
    }
}

impl fmt::Display for Segment {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A body side: which arm.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum Side {
    /// The subject's right.
    Right = 0,
    /// The subject's left.
    Left = 1,
}

impl Side {
    /// Both sides, right first.
    pub const ALL: [Side; 2] = [Side::Right, Side::Left];

    /// The upper-arm segment of this side.
    pub const fn upper_arm(self) -> Segment {
        match self {
            Side::Right => Segment::UpperArmR,
            Side::Left => Segment::UpperArmL,
        }
    }

    /// The forearm segment of this side.
    pub const fn forearm(self) -> Segment {
        match self {
            Side::Right => Segment::ForearmR,
            Side::Left => Segment::ForearmL,
        }
    }

    /// +1 for left, −1 for right: the sign of this side's lateral direction along y.
    pub const fn lateral_sign(self) -> f64 {
        match self {
            Side::Right => -1.0,
            Side::Left => 1.0,
        }
    }
}

/// One value per segment: a fixed array indexed by [`Segment`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct SegmentMap<T>(pub [T; Segment::COUNT]);

impl<T> SegmentMap<T> {
    /// Builds a map by calling `f` for each segment in index order.
    pub fn from_fn(mut f: impl FnMut(Segment) -> T) -> Self {
        Self(core::array::from_fn(|i| f(Segment::ALL[i])))
    }

    /// Applies `f` to every value.
    pub fn map<U>(self, mut f: impl FnMut(Segment, T) -> U) -> SegmentMap<U> {
        let mut i = 0;
        SegmentMap(self.0.map(|v| {
            let s = Segment::ALL[i];
            i += 1;
            f(s, v)
        }))
    }

    /// `(segment, &value)` pairs in index order.
    pub fn iter(&self) -> impl Iterator<Item = (Segment, &T)> {
        Segment::ALL.into_iter().zip(self.0.iter())
    }
}

impl<T: Copy> SegmentMap<T> {
    /// The same value for every segment.
    pub const fn splat(value: T) -> Self {
        Self([value; Segment::COUNT])
    }
}

impl<T> Index<Segment> for SegmentMap<T> {
    type Output = T;
    #[inline]
    fn index(&self, s: Segment) -> &T {
        &self.0[s.index()]
    }
}

impl<T> IndexMut<Segment> for SegmentMap<T> {
    #[inline]
    fn index_mut(&mut self, s: Segment) -> &mut T {
        &mut self.0[s.index()]
    }
}

/// One value per arm, indexed by [`Side`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Sides<T> {
    /// The right arm's value.
    pub right: T,
    /// The left arm's value.
    pub left: T,
}

impl<T> Sides<T> {
    /// Builds both values with `f`.
    pub fn from_fn(mut f: impl FnMut(Side) -> T) -> Self {
        let right = f(Side::Right);
        let left = f(Side::Left);
        Self { right, left }
    }

    /// Applies `f` to both values.
    pub fn map<U>(self, mut f: impl FnMut(Side, T) -> U) -> Sides<U> {
        Sides {
            right: f(Side::Right, self.right),
            left: f(Side::Left, self.left),
        }
    }
}

impl<T> Index<Side> for Sides<T> {
    type Output = T;
    #[inline]
    fn index(&self, s: Side) -> &T {
        match s {
            Side::Right => &self.right,
            Side::Left => &self.left,
        }
    }
}

impl<T> IndexMut<Side> for Sides<T> {
    #[inline]
    fn index_mut(&mut self, s: Side) -> &mut T {
        match s {
            Side::Right => &mut self.right,
            Side::Left => &mut self.left,
        }
    }
}

/// Why a body model is unusable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum ModelError {
    /// The body height is not finite or outside 0.5–2.8 m.
    HeightOutOfRange,
    /// A length or offset is NaN or infinite.
    NotFinite,
    /// An elbow hinge axis is not a unit vector (within 1e-6).
    AxisNotUnit {
        /// The arm whose axis is wrong.
        side: Side,
    },
    /// A mount is not a finite unit quaternion (within 1e-6).
    BadMount {
        /// The segment whose mount is wrong.
        segment: Segment,
    },
}

impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::HeightOutOfRange => f.write_str("body height must be finite and in 0.5..=2.8 m"),
            Self::NotFinite => f.write_str("a body-model length or offset is not finite"),
            Self::AxisNotUnit { side } => write!(f, "the {side:?} elbow axis is not a unit vector"),
            Self::BadMount { segment } => {
                write!(f, "the {segment} mount is not a finite unit quaternion")
            }
        }
    }
}

impl core::error::Error for ModelError {}

/// Drillis & Contini ratios (fractions of body height), after Winter (2009), Fig. 4.1.
pub mod ratios {
    /// Shoulder (acromion) height.
    pub const SHOULDER_HEIGHT: f64 = 0.818;
    /// Biacromial (shoulder) width.
    pub const SHOULDER_WIDTH: f64 = 0.259;
    /// Upper arm, shoulder to elbow.
    pub const UPPER_ARM: f64 = 0.186;
    /// Forearm, elbow to wrist.
    pub const FOREARM: f64 = 0.146;
    /// Hand, wrist to fingertip.
    pub const HAND: f64 = 0.108;
    /// Hip width (between the hip joint centres).
    pub const HIP_WIDTH: f64 = 0.191;
    /// Hip (greater trochanter) height.
    pub const HIP_HEIGHT: f64 = 0.530;
    /// Waist joint above the hip centres: our assumption (≈ iliac crest), not Winter's.
    pub const WAIST_ABOVE_HIP: f64 = 0.100;
}

/// One arm's geometry. Every vector is in the parent segment's frame, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[non_exhaustive]
pub struct ArmModel {
    /// Shoulder joint centre, from the torso origin (the waist joint), in the torso frame:
    /// the paper's `T_ts`.
    pub shoulder_in_torso_m: Vec3,
    /// Elbow joint centre, from the shoulder, in the upper-arm frame: the paper's `T_ue`.
    pub elbow_in_upper_arm_m: Vec3,
    /// Wrist, from the elbow, in the forearm frame: the end effector of §III.B.
    pub wrist_in_forearm_m: Vec3,
    /// Fingertip (the far end of the rigid hand), from the elbow, in the forearm frame. For
    /// drawing only.
    pub hand_tip_in_forearm_m: Vec3,
    /// Unit hinge axis of the elbow, in the upper-arm frame: `upper_arm_from_forearm =
    /// exp(q_e · axis)`.
    pub elbow_axis_in_upper_arm: Vec3,
}

/// The body model: segment geometry and sensor mounts.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct BodyModel {
    /// Waist joint centre from the pelvis origin, in the pelvis frame: the paper's `T_wp`
    /// (inverted).
    pub waist_in_pelvis_m: Vec3,
    /// Hip joint centres from the pelvis origin, in the pelvis frame (drawing only).
    pub hip_in_pelvis_m: Sides<Vec3>,
    /// Neck (suprasternal notch, the midpoint of the shoulder line) from the waist joint, in
    /// the torso frame (drawing only).
    pub neck_in_torso_m: Vec3,
    /// Top of the head from the waist joint, in the torso frame (drawing only; the head is
    /// rigid with the torso in this model).
    pub head_top_in_torso_m: Vec3,
    /// The two arms.
    pub arms: Sides<ArmModel>,
    /// Each sensor's mount, `segment_from_sensor`.
    pub segment_from_sensor: SegmentMap<Quat>,
}

impl Default for BodyModel {
    /// The model of a [`BodyModel::DEFAULT_HEIGHT_M`] subject (infallible).
    fn default() -> Self {
        Self::scaled(Self::DEFAULT_HEIGHT_M)
    }
}

impl BodyModel {
    /// Body height of [`BodyModel::default`], m.
    pub const DEFAULT_HEIGHT_M: f64 = 1.75;

    /// A model scaled from body height with the Drillis & Contini ratios (see the module
    /// docs), identity mounts and the elbow axis −y.
    pub fn from_height(height_m: f64) -> Result<Self, ModelError> {
        if !(height_m.is_finite() && (0.5..=2.8).contains(&height_m)) {
            return Err(ModelError::HeightOutOfRange);
        }
        Ok(Self::scaled(height_m))
    }

    /// [`BodyModel::from_height`] for a height known to be valid.
    fn scaled(h: f64) -> Self {
        let waist_z = ratios::WAIST_ABOVE_HIP * h;
        let shoulder_above_waist =
            (ratios::SHOULDER_HEIGHT - ratios::HIP_HEIGHT - ratios::WAIST_ABOVE_HIP) * h;
        let arm = |side: Side| ArmModel {
            shoulder_in_torso_m: Vec3::new(
                0.0,
                side.lateral_sign() * 0.5 * ratios::SHOULDER_WIDTH * h,
                shoulder_above_waist,
            ),
            elbow_in_upper_arm_m: Vec3::new(0.0, 0.0, -ratios::UPPER_ARM * h),
            wrist_in_forearm_m: Vec3::new(0.0, 0.0, -ratios::FOREARM * h),
            hand_tip_in_forearm_m: Vec3::new(0.0, 0.0, -(ratios::FOREARM + ratios::HAND) * h),
            elbow_axis_in_upper_arm: -Vec3::y(),
        };
        Self {
            waist_in_pelvis_m: Vec3::new(0.0, 0.0, waist_z),
            hip_in_pelvis_m: Sides::from_fn(|s| {
                Vec3::new(0.0, s.lateral_sign() * 0.5 * ratios::HIP_WIDTH * h, 0.0)
            }),
            neck_in_torso_m: Vec3::new(0.0, 0.0, shoulder_above_waist),
            head_top_in_torso_m: Vec3::new(
                0.0,
                0.0,
                (1.0 - ratios::HIP_HEIGHT - ratios::WAIST_ABOVE_HIP) * h,
            ),
            arms: Sides::from_fn(arm),
            segment_from_sensor: SegmentMap::splat(Quat::identity()),
        }
    }

    /// This model with other mounts (e.g. from [`crate::calib`]).
    pub fn with_mounts(mut self, segment_from_sensor: SegmentMap<Quat>) -> Self {
        self.segment_from_sensor = segment_from_sensor;
        self
    }

    /// `world_from_segment = world_from_sensor · sensor_from_segment` for one segment.
    #[inline]
    pub fn world_from_segment(&self, segment: Segment, world_from_sensor: &Quat) -> Quat {
        world_from_sensor * self.segment_from_sensor[segment].inverse()
    }

    /// `world_from_sensor = world_from_segment · segment_from_sensor` for one segment (what a
    /// perfect sensor on that segment would read).
    #[inline]
    pub fn world_from_sensor(&self, segment: Segment, world_from_segment: &Quat) -> Quat {
        world_from_segment * self.segment_from_sensor[segment]
    }

    /// Checks that every offset is finite, every hinge axis a unit vector and every mount a
    /// finite unit quaternion.
    pub fn validate(&self) -> Result<(), ModelError> {
        let finite = |v: &Vec3| v.iter().all(|x| x.is_finite());
        let mut ok = finite(&self.waist_in_pelvis_m)
            && finite(&self.neck_in_torso_m)
            && finite(&self.head_top_in_torso_m);
        for side in Side::ALL {
            let arm = &self.arms[side];
            ok &= finite(&self.hip_in_pelvis_m[side])
                && finite(&arm.shoulder_in_torso_m)
                && finite(&arm.elbow_in_upper_arm_m)
                && finite(&arm.wrist_in_forearm_m)
                && finite(&arm.hand_tip_in_forearm_m);
        }
        if !ok {
            return Err(ModelError::NotFinite);
        }
        for side in Side::ALL {
            let axis = &self.arms[side].elbow_axis_in_upper_arm;
            if !(finite(axis) && (axis.norm() - 1.0).abs() <= 1e-6) {
                return Err(ModelError::AxisNotUnit { side });
            }
        }
        for (segment, q) in self.segment_from_sensor.iter() {
            if so3::validate_quat(q.quaternion(), 1e-6).is_err() {
                return Err(ModelError::BadMount { segment });
            }
        }
        Ok(())
    }
}

#[cfg(feature = "serde")]
pub mod file;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segment_indices_are_stable() {
        for (i, s) in Segment::ALL.iter().enumerate() {
            assert_eq!(s.index(), i);
            assert_eq!(Segment::from_index(i), Some(*s));
        }
        assert_eq!(Segment::from_index(6), None);
        assert_eq!(Segment::ForearmL.parent(), Some(Segment::UpperArmL));
        assert_eq!(Segment::Pelvis.parent(), None);
        for side in Side::ALL {
            assert_eq!(side.forearm().parent(), Some(side.upper_arm()));
            assert_eq!(side.upper_arm().side(), Some(side));
        }
    }

    #[test]
    fn segment_map_indexing() {
        let mut m = SegmentMap::from_fn(|s| s.index() * 10);
        m[Segment::Torso] = 7;
        assert_eq!(m[Segment::Torso], 7);
        assert_eq!(m[Segment::ForearmL], 50);
        let names: Vec<_> = m.iter().map(|(s, _)| s.name()).collect();
        assert_eq!(names[2], "upper_arm_r");
        let doubled = m.map(|_, v| v * 2);
        assert_eq!(doubled[Segment::ForearmL], 100);
    }

    #[test]
    fn default_model_has_the_published_proportions() {
        let h = 1.80;
        let m = BodyModel::from_height(h).unwrap();
        assert!(m.validate().is_ok());
        let r = &m.arms.right;
        assert!((r.elbow_in_upper_arm_m.norm() - 0.186 * h).abs() < 1e-12);
        assert!((r.wrist_in_forearm_m.norm() - 0.146 * h).abs() < 1e-12);
        // Shoulder height above the floor: hips + waist offset + shoulder offset.
        let shoulder_z = 0.530 * h + m.waist_in_pelvis_m.z + r.shoulder_in_torso_m.z;
        assert!((shoulder_z - 0.818 * h).abs() < 1e-12);
        let width = m.arms.left.shoulder_in_torso_m.y - m.arms.right.shoulder_in_torso_m.y;
        assert!((width - 0.259 * h).abs() < 1e-12);
        assert!(m.arms.left.shoulder_in_torso_m.y > 0.0, "left is +y");
    }

    #[test]
    fn default_is_the_default_height() {
        assert_eq!(
            BodyModel::default(),
            BodyModel::from_height(BodyModel::DEFAULT_HEIGHT_M).unwrap()
        );
    }

    #[test]
    fn bad_models_are_errors() {
        assert_eq!(
            BodyModel::from_height(f64::NAN),
            Err(ModelError::HeightOutOfRange)
        );
        assert_eq!(
            BodyModel::from_height(0.1),
            Err(ModelError::HeightOutOfRange)
        );
        let mut m = BodyModel::from_height(1.7).unwrap();
        m.arms.left.elbow_axis_in_upper_arm = Vec3::new(0.0, 2.0, 0.0);
        assert_eq!(
            m.validate(),
            Err(ModelError::AxisNotUnit { side: Side::Left })
        );
        let mut m = BodyModel::from_height(1.7).unwrap();
        m.waist_in_pelvis_m.x = f64::INFINITY;
        assert_eq!(m.validate(), Err(ModelError::NotFinite));
        let mut m = BodyModel::from_height(1.7).unwrap();
        m.segment_from_sensor[Segment::Torso] =
            Quat::new_unchecked(nalgebra::Quaternion::new(f64::NAN, 0.0, 0.0, 0.0));
        assert_eq!(
            m.validate(),
            Err(ModelError::BadMount {
                segment: Segment::Torso
            })
        );
    }

    #[test]
    fn mounts_compose_as_documented() {
        let mount = crate::so3::exp_quat(&Vec3::new(0.1, 0.2, -0.3));
        let mut m = BodyModel::from_height(1.7).unwrap();
        m.segment_from_sensor[Segment::ForearmR] = mount;
        let world_from_segment = crate::so3::exp_quat(&Vec3::new(-0.5, 0.4, 1.0));
        let sensor = m.world_from_sensor(Segment::ForearmR, &world_from_segment);
        let back = m.world_from_segment(Segment::ForearmR, &sensor);
        assert!(back.angle_to(&world_from_segment) < 1e-12);
        // A vector fixed in the sensor maps through the mount into the segment.
        let v_in_sensor = Vec3::new(1.0, 0.0, 0.0);
        let a = world_from_segment * (mount * v_in_sensor);
        let b = sensor * v_in_sensor;
        assert!((a - b).norm() < 1e-12);
    }
}
