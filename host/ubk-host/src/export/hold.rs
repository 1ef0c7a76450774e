//! How long a held value may still be presented as data, and which segments each exported
//! value depends on.

use super::grid::GridFrame;
use super::text::Rows;
use ubk_core::model::{Segment, Side};

/// The longest a segment may be invalid (held) while the values that depend on it are still
/// written as data, seconds. Past it, CSV leaves those cells empty and `.mot` writes `NaN`
/// (see the [module docs](super)).
pub const MAX_HOLD_SECS: f64 = 0.5;

/// Slack on [`MAX_HOLD_SECS`] so that a hold of exactly the limit, computed as a count of
/// grid steps, is not refused by rounding.
const HOLD_SLACK_SECS: f64 = 1e-9;

/// Values of the pelvis alone: its orientation, the waist position, the model's pelvis
/// coordinates.
const PELVIS: &[Segment] = &[Segment::Pelvis];
/// The trunk's values: the waist joint, trunk angles.
const TRUNK: &[Segment] = &[Segment::Pelvis, Segment::Torso];
/// One arm's angles: the shoulder from the torso to the upper arm, and the IK fits shoulder
/// and elbow together (the one-axis elbow ties the upper arm's twist to the forearm).
const ARM_R: &[Segment] = &[Segment::Torso, Segment::UpperArmR, Segment::ForearmR];
const ARM_L: &[Segment] = &[Segment::Torso, Segment::UpperArmL, Segment::ForearmL];
/// Elbow and wrist positions: the whole chain from the pelvis (the origin) to the forearm.
const CHAIN_R: &[Segment] = &[
    Segment::Pelvis,
    Segment::Torso,
    Segment::UpperArmR,
    Segment::ForearmR,
];
const CHAIN_L: &[Segment] = &[
    Segment::Pelvis,
    Segment::Torso,
    Segment::UpperArmL,
    Segment::ForearmL,
];

/// The segments each of the eleven joint variables depends on, in
/// [`ubk_core::kinematics::JointVariables::to_array`] order; the same layout (trunk 3, right
/// shoulder 3, right elbow, left shoulder 3, left elbow) as
/// [`super::CLINICAL_FULL_NAMES`].
pub(super) const ANGLE_DEPENDS_ON: [&[Segment]; 11] = [
    TRUNK, TRUNK, TRUNK, ARM_R, ARM_R, ARM_R, ARM_R, ARM_L, ARM_L, ARM_L, ARM_L,
];

/// The segments each Rajagopal coordinate depends on, in
/// [`super::opensim::RAJAGOPAL_COORDINATES`] order: the pelvis coordinates on the pelvis,
/// the lumbar ones on the trunk, each arm's on that arm (as its joint variables).
pub(super) const RAJAGOPAL_DEPENDS_ON: [&[Segment]; 16] = [
    PELVIS, PELVIS, PELVIS, TRUNK, TRUNK, TRUNK, ARM_R, ARM_R, ARM_R, ARM_R, ARM_R, ARM_L, ARM_L,
    ARM_L, ARM_L, ARM_L,
];

/// The segments a solved segment orientation depends on: the chain of measured segments
/// from the pelvis up to it, and for an arm segment the other segment of that arm too (the
/// IK fits shoulder and elbow together).
pub(super) fn orientation_depends_on(segment: Segment) -> &'static [Segment] {
    match segment {
        Segment::Pelvis => PELVIS,
        Segment::Torso => TRUNK,
        Segment::UpperArmR | Segment::ForearmR => CHAIN_R,
        Segment::UpperArmL | Segment::ForearmL => CHAIN_L,
    }
}

/// A point whose position is exported.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Point {
    /// The waist joint's centre (one, on the midline).
    Waist,
    /// The shoulder joint's centre.
    Shoulder,
    /// The elbow joint's centre.
    Elbow,
    /// The wrist.
    Wrist,
}

impl Point {
    /// Every point with a side, in export order (the waist, on the midline, comes first).
    pub(super) const SIDED: [Point; 3] = [Point::Shoulder, Point::Elbow, Point::Wrist];

    /// The name used in column headers.
    pub(super) fn name(self) -> &'static str {
        match self {
            Point::Waist => "waist",
            Point::Shoulder => "shoulder",
            Point::Elbow => "elbow",
            Point::Wrist => "wrist",
        }
    }

    /// The segments this point's position on `side` depends on.
    pub(super) fn depends_on(self, side: Side) -> &'static [Segment] {
        match (self, side) {
            (Point::Waist, _) => PELVIS,
            (Point::Shoulder, _) => TRUNK,
            (_, Side::Right) => CHAIN_R,
            (_, Side::Left) => CHAIN_L,
        }
    }
}

/// True when no segment in `depends_on` has been held longer than [`MAX_HOLD_SECS`] at
/// `slot`: its values may be presented as data.
pub(super) fn presentable(slot: &GridFrame<'_>, depends_on: &[Segment]) -> bool {
    Presentable::of(slot).all(depends_on)
}

/// Which segments of one slot have not been held longer than [`MAX_HOLD_SECS`], as one bit
/// per segment: found once per row, then [`presentable`] for each group of cells is a test
/// of a few bits (a constant mask once inlined with a constant `depends_on`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Presentable(u8);

impl Presentable {
    /// The segments of `slot` whose values may be presented.
    pub(super) fn of(slot: &GridFrame<'_>) -> Self {
        let mut bits = 0u8;
        for (s, held) in slot.held_secs.iter() {
            bits |= u8::from(*held <= MAX_HOLD_SECS + HOLD_SLACK_SECS) << s.index();
        }
        Self(bits)
    }

    /// True when every segment of `depends_on` may be presented: [`presentable`].
    #[inline(always)]
    pub(super) fn all(self, depends_on: &[Segment]) -> bool {
        self.all_of(mask_of(depends_on))
    }

    /// [`Presentable::all`] for the segments of a [`mask_of`].
    #[inline(always)]
    pub(super) fn all_of(self, mask: u8) -> bool {
        self.0 & mask == mask
    }
}

/// The segments of `depends_on` as the bits of [`Presentable`].
pub(super) const fn mask_of(depends_on: &[Segment]) -> u8 {
    let mut mask = 0u8;
    let mut i = 0;
    while i < depends_on.len() {
        mask |= 1 << depends_on[i].index();
        i += 1;
    }
    mask
}

/// [`ANGLE_DEPENDS_ON`] as masks ([`mask_of`]).
pub(super) const ANGLE_MASKS: [u8; 11] = {
    let mut masks = [0u8; 11];
    let mut i = 0;
    while i < 11 {
        masks[i] = mask_of(ANGLE_DEPENDS_ON[i]);
        i += 1;
    }
    masks
};

/// Appends the validity cells of `slot` to `row`, each after `separator`: `valid` (every
/// segment), then one per segment in [`Segment::ALL`] order.
pub(super) fn validity_cells(row: &mut Rows, slot: &GridFrame<'_>, separator: u8) {
    // Gathered first, then appended at once: one check of the buffer's room, not fourteen.
    let mut cells = [separator; 2 * (1 + Segment::COUNT)];
    let flags = std::iter::once(slot.all_valid()).chain(slot.valid.0);
    for (pair, v) in cells.chunks_exact_mut(2).zip(flags) {
        pair[1] = if v { b'1' } else { b'0' };
    }
    row.bytes(&cells);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::BodyFrame;
    use proptest::prelude::*;
    use ubk_core::kinematics::JointVariables;
    use ubk_core::model::{BodyModel, SegmentMap};
    use ubk_core::types::Quat;

    /// [`presentable`] as it was, one segment at a time: the reference for the bits.
    fn presentable_per_segment(slot: &GridFrame<'_>, depends_on: &[Segment]) -> bool {
        depends_on
            .iter()
            .all(|s| slot.held_secs[*s] <= MAX_HOLD_SECS + HOLD_SLACK_SECS)
    }

    fn held() -> impl Strategy<Value = f64> {
        prop_oneof![
            Just(0.0),
            Just(MAX_HOLD_SECS),
            Just(MAX_HOLD_SECS + HOLD_SLACK_SECS),
            Just((MAX_HOLD_SECS + HOLD_SLACK_SECS).next_up()),
            Just(f64::INFINITY),
            Just(f64::NAN),
            0.0..2.0f64,
        ]
    }

    proptest! {
        #[test]
        fn the_bits_say_what_each_segment_says(
            held_secs in proptest::array::uniform6(held()),
            picks in proptest::collection::vec(0usize..6, 0..6),
        ) {
            let model = BodyModel::from_height(1.75).unwrap();
            let joints = JointVariables::ZERO;
            let frame = BodyFrame::exact(0.0, &model, &Quat::identity(), &joints);
            let slot = GridFrame {
                t_secs: 0.0,
                frame: &frame,
                filled: false,
                valid: SegmentMap::splat(true),
                held_secs: SegmentMap(held_secs),
            };
            let depends_on: Vec<Segment> = picks.iter().map(|&i| Segment::ALL[i]).collect();
            prop_assert_eq!(presentable(&slot, &depends_on), presentable_per_segment(&slot, &depends_on));
            for d in ANGLE_DEPENDS_ON.iter().chain(&RAJAGOPAL_DEPENDS_ON) {
                prop_assert_eq!(presentable(&slot, d), presentable_per_segment(&slot, d));
            }
            let ok = Presentable::of(&slot);
            for (mask, d) in ANGLE_MASKS.iter().zip(ANGLE_DEPENDS_ON) {
                prop_assert_eq!(ok.all_of(*mask), presentable_per_segment(&slot, d));
            }
            for s in Segment::ALL {
                let d = orientation_depends_on(s);
                prop_assert_eq!(presentable(&slot, d), presentable_per_segment(&slot, d));
            }
        }
    }
}
