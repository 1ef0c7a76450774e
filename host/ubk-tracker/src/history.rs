//! The plots' data: a rolling history of clinical angles and wrist positions.

use crate::session::BodyFrame;
use std::collections::VecDeque;
use ubk_core::model::Side;
use ubk_host::export::clinical_angles;

/// Readable names of `ubk_host::export::clinical_angles`, in its order.
pub const CLINICAL_LABELS: [&str; 7] = [
    "Trunk flexion",
    "Trunk lateral bending",
    "Trunk axial rotation",
    "Shoulder elevation R",
    "Elbow flexion R",
    "Shoulder elevation L",
    "Elbow flexion L",
];

/// One plotted instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Frame time, seconds.
    pub t_secs: f64,
    /// Clinical angles, degrees, in [`CLINICAL_LABELS`] order.
    pub angles_deg: [f64; 7],
    /// Wrist positions, world frame, centimetres: `[side][x, y, z]`, right first.
    pub wrist_cm: [[f64; 3]; 2],
}

impl Sample {
    /// The plotted values of a solved frame.
    pub fn of(frame: &BodyFrame) -> Self {
        let w = |side: Side| {
            let p = frame.pose.wrist_in_world_m[side];
            [p.x * 100.0, p.y * 100.0, p.z * 100.0]
        };
        Self {
            t_secs: frame.t_secs,
            angles_deg: clinical_angles(frame),
            wrist_cm: [w(Side::Right), w(Side::Left)],
        }
    }
}

/// Keeps the last `capacity_secs` of samples; frozen while paused.
#[derive(Debug, Clone)]
pub struct History {
    samples: VecDeque<Sample>,
    capacity_secs: f64,
    /// While paused, new samples are dropped so the plots hold still for hovering.
    pub paused: bool,
}

impl Default for History {
    fn default() -> Self {
        Self::new(120.0)
    }
}

impl History {
    /// An empty history keeping `capacity_secs`.
    pub fn new(capacity_secs: f64) -> Self {
        Self {
            samples: VecDeque::new(),
            capacity_secs,
            paused: false,
        }
    }

    /// Adds a sample (dropped while paused, or if not finite). A jump back in time (a replay
    /// seek, a new source) clears the history first.
    pub fn push(&mut self, s: Sample) {
        if self.paused || !s.t_secs.is_finite() {
            return;
        }
        if self
            .samples
            .back()
            .is_some_and(|last| s.t_secs < last.t_secs)
        {
            self.samples.clear();
        }
        self.samples.push_back(s);
        while self
            .samples
            .front()
            .is_some_and(|f| s.t_secs - f.t_secs > self.capacity_secs)
        {
            self.samples.pop_front();
        }
    }

    /// Forgets everything.
    pub fn clear(&mut self) {
        self.samples.clear();
    }

    /// The newest sample.
    pub fn latest(&self) -> Option<&Sample> {
        self.samples.back()
    }

    /// Number of samples held.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// `(t, value)` points of the last `window_secs`, at most `max_points` of them.
    ///
    /// A long window is decimated on the time axis: one sample per bucket of
    /// `window_secs / (max_points - 2)` seconds, buckets counted from t = 0, plus the newest
    /// sample. Buckets fixed in time pick the same samples frame after frame, so a scrolling
    /// line keeps its shape instead of shimmering as the window slides.
    pub fn series(
        &self,
        window_secs: f64,
        max_points: usize,
        value: impl Fn(&Sample) -> f64,
    ) -> Vec<[f64; 2]> {
        let Some(last) = self.samples.back() else {
            return Vec::new();
        };
        let start = self
            .samples
            .partition_point(|s| last.t_secs - s.t_secs > window_secs);
        let n = self.samples.len() - start;
        let point = |s: &Sample| [s.t_secs, value(s)];
        if n <= max_points {
            return self.samples.range(start..).map(point).collect();
        }
        if max_points < 3 || window_secs <= 0.0 {
            return vec![point(last)];
        }
        let bucket_secs = window_secs / (max_points - 2) as f64;
        let mut out = Vec::with_capacity(max_points);
        let mut last_bucket = None;
        for s in self.samples.range(start..) {
            let bucket = (s.t_secs / bucket_secs).floor();
            if last_bucket != Some(bucket) {
                last_bucket = Some(bucket);
                out.push(point(s));
            }
        }
        if out.last().is_some_and(|p| p[0] != last.t_secs) {
            out.push(point(last));
        }
        out.truncate(max_points);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(t: f64, v: f64) -> Sample {
        Sample {
            t_secs: t,
            angles_deg: [v; 7],
            wrist_cm: [[v; 3]; 2],
        }
    }

    #[test]
    fn keeps_only_the_capacity_and_decimates() {
        let mut h = History::new(5.0);
        for i in 0..1000 {
            h.push(s(i as f64 * 0.01, i as f64));
        }
        assert!(h.len() <= 502);
        let pts = h.series(2.0, 50, |s| s.angles_deg[0]);
        assert!(pts.len() <= 50 && pts.len() >= 40, "{}", pts.len());
        assert!(pts.iter().all(|p| p[0] >= 9.99 - 2.0 - 1e-9));
    }

    #[test]
    fn decimation_picks_the_same_samples_as_the_window_slides() {
        let mut h = History::new(60.0);
        for i in 0..3000 {
            h.push(s(i as f64 * 0.005, i as f64));
        }
        let before = h.series(10.0, 100, |s| s.angles_deg[0]);
        h.push(s(3000.0 * 0.005, 3000.0));
        let after = h.series(10.0, 100, |s| s.angles_deg[0]);
        assert!(before.len() <= 100 && after.len() <= 100);
        // Apart from the ends, the points are the same samples.
        let inner = |v: &[[f64; 2]]| v[2..v.len() - 1].to_vec();
        let (b, a) = (inner(&before), inner(&after));
        assert!(a.iter().filter(|p| b.contains(p)).count() >= a.len() - 1);
        assert_eq!(
            after.last().unwrap()[1],
            3000.0,
            "the newest sample is drawn"
        );
    }

    #[test]
    fn pause_freezes_and_a_jump_back_clears() {
        let mut h = History::new(5.0);
        h.push(s(1.0, 1.0));
        h.paused = true;
        h.push(s(2.0, 2.0));
        assert_eq!(h.len(), 1);
        h.paused = false;
        h.push(s(0.5, 3.0));
        assert_eq!(h.len(), 1);
        assert_eq!(h.latest().unwrap().t_secs, 0.5);
        h.push(s(f64::NAN, 0.0));
        assert_eq!(h.len(), 1);
    }
}
