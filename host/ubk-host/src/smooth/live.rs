//! The live pipeline's optional smoother (off by default): the offline smoother's model
//! ([`ubk_core::smooth`]: the same measurement covariance, prior and σ estimate) run per block
//! as a fixed-lag smoother ([`ubk_core::smooth::fixed_lag`]).
//!
//! [`LiveSmoother::push`] takes each solved frame and returns the frame `lag` frames back,
//! smoothed with everything up to now: the added latency is exactly `lag` frames
//! ([`LiveSmoother::added_latency_secs`]). `lag = 0` is the causal Kalman filter: no frame
//! added; on a ramp its steady lag is nil (the constant-velocity prior follows a ramp
//! exactly), and after a step it is within 10 % after 6 frames (30 ms at 200 Hz, 2° noise;
//! docs/SMOOTHER.md).
//!
//! * σ is measured as offline, from the whitened second differences, over the last
//!   [`SIGMA_WINDOW_SECS`] (a running median, refreshed every [`SIGMA_EVERY_FRAMES`]); until
//!   there are [`MIN_SIGMA_VALUES`] values a block is passed through as solved.
//! * A block is a measurement only where the offline smoother takes it (no gap on its
//!   sensors, finite, not a refused solve); gaps are bridged up to
//!   [`SmootherConfig::max_gap_secs`], longer ones, time going backwards (a replay's seek)
//!   and a new body model (a calibration) start afresh, as the per-frame path's solver does.
//! * The pelvis orientation is kept as measured (forward kinematics of the smoothed joints
//!   from it), and the frame's quality is recomputed with the smoother's covariance.

use super::SmootherConfig;
use crate::confidence::{self, SmoothedRatios};
use crate::pipeline::BodyFrame;
use nalgebra::{SMatrix, SVector, Vector4};
use std::collections::VecDeque;
use ubk_core::kinematics::forward;
use ubk_core::model::{BodyModel, Segment, Side, Sides};
use ubk_core::smooth::fixed_lag::{FixedLag, MAX_LAG_FRAMES};
use ubk_core::smooth::{self as core_smooth, Measurement, Sample, Smoothed};
use ubk_core::types::Vec3;

/// σ is measured over this much of the recent past, s.
pub const SIGMA_WINDOW_SECS: f64 = 2.0;
/// σ is re-measured this often, frames.
pub const SIGMA_EVERY_FRAMES: usize = 50;
/// Whitened values needed before a block is smoothed.
pub const MIN_SIGMA_VALUES: usize = 60;

/// The longest lag [`LiveSmoother`] accepts, frames.
pub const MAX_LAG: usize = MAX_LAG_FRAMES;

/// One block's running state.
#[derive(Debug, Clone)]
struct BlockState<const N: usize> {
    filter: FixedLag<N>,
    /// The last measured value on the unwrapped branch, and its time.
    last: Option<(f64, SVector<f64, N>)>,
    /// The two measured values before, for second differences.
    prev: Option<(f64, SVector<f64, N>)>,
    whitened: VecDeque<f64>,
    scratch: Vec<f64>,
    sigma_rad: Option<f64>,
    since_sigma: usize,
}

impl<const N: usize> BlockState<N> {
    fn new(lag: usize, config: &SmootherConfig) -> Self {
        Self {
            filter: FixedLag::new(lag, config),
            last: None,
            prev: None,
            whitened: VecDeque::new(),
            scratch: Vec::new(),
            sigma_rad: None,
            since_sigma: 0,
        }
    }

    fn restart(&mut self) {
        self.filter.break_segment();
        self.last = None;
        self.prev = None;
    }

    /// One frame's value: unwraps it, measures σ, filters; returns the estimate `lag` back
    /// (wrapped back by the caller) and the σ it used.
    #[allow(clippy::too_many_arguments)]
    fn push(
        &mut self,
        t_secs: f64,
        q: SVector<f64, N>,
        measured: bool,
        config: &SmootherConfig,
        rate_hz: f64,
        unwrap: impl Fn(SVector<f64, N>, SVector<f64, N>) -> SVector<f64, N>,
        whiten: impl Fn(&SVector<f64, N>, &SVector<f64, N>) -> Option<SVector<f64, N>>,
        cov: impl Fn(&SVector<f64, N>, f64) -> SMatrix<f64, N, N>,
    ) -> Option<Smoothed<N>> {
        if self
            .last
            .is_some_and(|(t, _)| !(t_secs >= t && t_secs - t <= config.max_gap_secs))
        {
            self.last = None;
            self.prev = None;
        }
        let mut measurement = None;
        if measured {
            let q = match self.last {
                Some((_, r)) => unwrap(q, r),
                None => q,
            };
            if let (Some((t0, a)), Some((t1, b))) = (self.prev, self.last)
                && t1 > t0
                && t_secs > t1
                && let Some(w) = whiten(&b, &(q - b * 2.0 + a))
            {
                self.whitened.extend(w.iter());
                let keep = (SIGMA_WINDOW_SECS * rate_hz.max(1.0)) as usize * N;
                while self.whitened.len() > keep {
                    self.whitened.pop_front();
                }
            }
            self.prev = self.last;
            self.last = Some((t_secs, q));
            self.since_sigma += 1;
            if self.since_sigma >= SIGMA_EVERY_FRAMES || self.sigma_rad.is_none() {
                self.since_sigma = 0;
                if self.whitened.len() >= MIN_SIGMA_VALUES {
                    self.scratch.clear();
                    self.scratch.extend(self.whitened.iter());
                    self.sigma_rad = core_smooth::sigma_from_whitened(&mut self.scratch);
                }
            }
            measurement = self.sigma_rad.map(|s| Measurement { q, cov: cov(&q, s) });
        }
        self.filter.push(&Sample {
            t_secs,
            measurement,
        })
    }
}

/// The live fixed-lag smoother over solved frames (module docs).
#[derive(Debug, Clone)]
pub struct LiveSmoother {
    lag: usize,
    rate_hz: f64,
    config: SmootherConfig,
    model: BodyModel,
    waist: BlockState<3>,
    arms: Sides<BlockState<4>>,
    /// The frames not yet given out, oldest first (`lag + 1` at most).
    pending: VecDeque<BodyFrame>,
}

impl LiveSmoother {
    /// A smoother of `lag` frames (at most [`MAX_LAG`]) for frames at `rate_hz` solved with
    /// `model`.
    pub fn new(lag: usize, rate_hz: f64, model: BodyModel) -> Self {
        let lag = lag.min(MAX_LAG);
        let config = SmootherConfig::default();
        Self {
            lag,
            rate_hz,
            config,
            model,
            waist: BlockState::new(lag, &config),
            arms: Sides::from_fn(|_| BlockState::new(lag, &config)),
            pending: VecDeque::with_capacity(lag + 1),
        }
    }

    /// The lag, frames.
    pub fn lag(&self) -> usize {
        self.lag
    }

    /// The latency it adds, s: `lag / rate`.
    pub fn added_latency_secs(&self) -> f64 {
        self.lag as f64 / self.rate_hz.max(1.0)
    }

    /// The σ measured per block (waist, right arm, left arm), rad; `None` until measured.
    pub fn sigma_rad(&self) -> [Option<f64>; 3] {
        [
            self.waist.sigma_rad,
            self.arms.right.sigma_rad,
            self.arms.left.sigma_rad,
        ]
    }

    /// The frames are now solved with `model`: if it differs, every block starts afresh (the
    /// joints jump with a new calibration).
    pub fn set_model(&mut self, model: &BodyModel) {
        if *model != self.model {
            self.model = *model;
            self.waist.restart();
            for side in Side::ALL {
                self.arms[side].restart();
            }
        }
    }

    /// Takes the next solved frame; returns the frame `lag` frames back, smoothed (`None`
    /// while the first `lag` frames fill the window).
    pub fn push(&mut self, frame: BodyFrame) -> Option<BodyFrame> {
        // The solver's own flag ([`BodyFrame::refused`]): a still subject measured without
        // noise repeats its joints too, and is measured.
        let refused = frame.refused;
        let (config, rate, t) = (self.config, self.rate_hz, frame.t_secs);
        let waist_measured = !refused
            && !frame.gaps[Segment::Pelvis]
            && !frame.gaps[Segment::Torso]
            && frame.joints.waist.iter().all(|v| v.is_finite());
        let waist = self.waist.push(
            t,
            frame.joints.waist,
            waist_measured,
            &config,
            rate,
            |q, r| core_smooth::unwrap_rotvec(&q, &r),
            |mid, d| Some(core_smooth::waist_whitened(mid, d)),
            core_smooth::waist_covariance,
        );
        let arms = Sides::from_fn(|side| {
            let axis = self.model.arms[side].elbow_axis_in_upper_arm;
            let s = frame.joints.shoulder[side];
            let q = Vector4::new(s.x, s.y, s.z, frame.joints.elbow_rad[side]);
            let measured = !refused
                && !frame.gaps[Segment::Torso]
                && !frame.gaps[side.upper_arm()]
                && !frame.gaps[side.forearm()]
                && q.iter().all(|v| v.is_finite());
            self.arms[side].push(
                t,
                q,
                measured,
                &config,
                rate,
                |q, r| {
                    let s = core_smooth::unwrap_rotvec(
                        &Vec3::new(q[0], q[1], q[2]),
                        &Vec3::new(r[0], r[1], r[2]),
                    );
                    Vector4::new(s.x, s.y, s.z, core_smooth::unwrap_angle(q[3], r[3]))
                },
                |mid, d| core_smooth::arm_whitened(&axis, &Vec3::new(mid[0], mid[1], mid[2]), d),
                |q, s| core_smooth::arm_covariance(&axis, &Vec3::new(q[0], q[1], q[2]), s),
            )
        });
        self.pending.push_back(frame);
        if self.pending.len() <= self.lag {
            return None;
        }
        let out = self.pending.pop_front()?;
        Some(self.compose(out, waist, arms))
    }

    /// `frame` with the blocks the smoother estimated replaced, its pose and quality redone.
    fn compose(
        &self,
        frame: BodyFrame,
        waist: Option<Smoothed<3>>,
        arms: Sides<Option<Smoothed<4>>>,
    ) -> BodyFrame {
        let mut joints = frame.joints;
        let mut ratios = SmoothedRatios::default();
        let mut changed = false;
        if let (Some(w), Some(s)) = (waist.filter(|w| w.estimated), self.waist.sigma_rad) {
            joints.waist = core_smooth::wrap_rotvec(&w.q);
            ratios.waist = confidence::waist_ratio(&w.q, &w.cov, s);
            changed = true;
        }
        for side in Side::ALL {
            if let (Some(a), Some(s)) = (
                arms[side].filter(|a| a.estimated),
                self.arms[side].sigma_rad,
            ) {
                let q_s = Vec3::new(a.q[0], a.q[1], a.q[2]);
                joints.shoulder[side] = core_smooth::wrap_rotvec(&q_s);
                joints.elbow_rad[side] = core_smooth::wrap_angle(a.q[3]);
                let (sh, el) = confidence::arm_ratios(&q_s, &a.cov, s);
                ratios.shoulder[side] = sh;
                ratios.elbow[side] = el;
                changed = true;
            }
        }
        if !changed || !joints.is_finite() {
            return frame;
        }
        let noise = self
            .sigma_rad()
            .iter()
            .flatten()
            .copied()
            .fold(confidence::FUSION_SIGMA_RAD, f64::max);
        BodyFrame {
            joints,
            pose: forward(
                &self.model,
                &frame.pose.world_from_segment[Segment::Pelvis],
                &joints,
            ),
            quality: confidence::quality_of(&frame, noise, Some(&ratios)),
            ..frame
        }
    }
}

#[cfg(test)]
mod tests;
