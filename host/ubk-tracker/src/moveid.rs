//! "Move this sensor": find which board is being moved, to assign it to a segment.
//!
//! While the user waves one sensor, the detector sums each segment's rotation between
//! consecutive frames. The segment that rotated most (clearly more than the runner-up)
//! names the board that moved: the board currently used for that segment.

use crate::session::BodyFrame;
use ubk_core::model::{Segment, SegmentMap};
use ubk_core::types::Quat;

/// Total rotation the moved sensor must show, degrees.
const MIN_MOTION_DEG: f64 = 30.0;
/// How much more the moved one must rotate than any other.
const DOMINANCE: f64 = 2.0;

/// Accumulates per-segment motion for one identification.
#[derive(Debug, Clone)]
pub struct MoveDetector {
    /// The segment the moved board should be assigned to.
    pub target: Segment,
    /// Accumulated rotation per segment, degrees.
    pub motion_deg: SegmentMap<f64>,
    previous: Option<SegmentMap<Quat>>,
}

impl MoveDetector {
    /// Starts detecting for `target`.
    pub fn new(target: Segment) -> Self {
        Self {
            target,
            motion_deg: SegmentMap::splat(0.0),
            previous: None,
        }
    }

    /// Adds one frame.
    pub fn push(&mut self, frame: &BodyFrame) {
        let now = frame.pose.world_from_segment;
        if let Some(prev) = &self.previous {
            for s in Segment::ALL {
                let d = prev[s].angle_to(&now[s]).to_degrees();
                if d.is_finite() {
                    self.motion_deg[s] += d;
                }
            }
        }
        self.previous = Some(now);
    }

    /// The segment whose board moved, once one clearly did.
    pub fn moved_segment(&self) -> Option<Segment> {
        let mut order = Segment::ALL;
        order.sort_by(|a, b| self.motion_deg[*b].total_cmp(&self.motion_deg[*a]));
        let (best, second) = (self.motion_deg[order[0]], self.motion_deg[order[1]]);
        (best >= MIN_MOTION_DEG && best >= DOMINANCE * second).then_some(order[0])
    }
}

/// The assignments that put the board now on `moved` onto `target`, and the board that was
/// on `target` onto `moved` (a swap): `(board index, segment)` pairs, in order.
pub fn swap_assignments(
    boards: &[Option<Segment>],
    moved: Segment,
    target: Segment,
) -> Vec<(usize, Segment)> {
    if moved == target {
        return Vec::new();
    }
    let mut out = Vec::new();
    let moved_board = boards.iter().position(|s| *s == Some(moved));
    let target_board = boards.iter().position(|s| *s == Some(target));
    if let Some(b) = moved_board {
        out.push((b, target));
    }
    if let Some(b) = target_board {
        out.push((b, moved));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use ubk_core::kinematics::JointVariables;
    use ubk_core::model::BodyModel;

    fn frame(q: &JointVariables) -> BodyFrame {
        let model = BodyModel::from_height(1.75).unwrap();
        BodyFrame::exact(0.0, &model, &Quat::identity(), q)
    }

    #[test]
    fn the_waved_forearm_is_found() {
        let mut d = MoveDetector::new(Segment::ForearmL);
        for i in 0..100 {
            let mut q = JointVariables::ZERO;
            q.elbow_rad.right = (i as f64 * 0.2).sin();
            d.push(&frame(&q));
        }
        assert_eq!(d.moved_segment(), Some(Segment::ForearmR));
    }

    #[test]
    fn nothing_moving_finds_nothing() {
        let mut d = MoveDetector::new(Segment::ForearmL);
        for _ in 0..10 {
            d.push(&frame(&JointVariables::ZERO));
        }
        assert_eq!(d.moved_segment(), None);
    }

    #[test]
    fn swapping_exchanges_two_boards() {
        let boards = [
            Some(Segment::Pelvis),
            Some(Segment::ForearmR),
            Some(Segment::ForearmL),
        ];
        let swaps = swap_assignments(&boards, Segment::ForearmR, Segment::ForearmL);
        assert_eq!(swaps, vec![(1, Segment::ForearmL), (2, Segment::ForearmR)]);
        assert!(swap_assignments(&boards, Segment::Pelvis, Segment::Pelvis).is_empty());
    }
}
