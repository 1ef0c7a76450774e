//! Per-board clock mapping: board timestamps to host time, with offset and drift estimated
//! online.
//!
//! A sample stamped `b` (board seconds) arrives at host time `a = offset + (1 + drift)·b + d`,
//! where the delivery delay `d ≥ d_min` is positive and jittery (Bluetooth buffers and
//! bursts). The smallest residuals `a − b` sit on the line `offset + d_min + drift·b`, so the
//! estimator keeps the minimum residual of each block of [`ClockSyncConfig::block_secs`] and
//! fits a straight line through the last [`ClockSyncConfig::blocks`] block minima: the line's
//! slope is the drift, and its value is the mapping. Until two blocks exist, it uses the
//! running minimum (no drift). The constant `d_min` is common to all boards on the same kind
//! of link, so it does not misalign them; it is the mapping's fixed lag behind real time.

use std::collections::VecDeque;

/// Tuning of [`ClockSync`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClockSyncConfig {
    /// Length of a block whose minimum residual is kept, seconds.
    pub block_secs: f64,
    /// How many block minima the line is fitted through.
    pub blocks: usize,
}

impl Default for ClockSyncConfig {
    fn default() -> Self {
        Self {
            block_secs: 1.0,
            blocks: 30,
        }
    }
}

/// Unwraps a 32-bit microsecond counter (71.6 min period) into a monotonic 64-bit count.
#[derive(Debug, Clone, Copy, Default)]
pub struct MicrosUnwrapper {
    last: Option<u32>,
    high: u64,
}

impl MicrosUnwrapper {
    /// The unwrapped value of `t_micros`. A backwards step of more than half the period is a
    /// wrap; smaller backward steps (reordering, a reset) are returned as they are.
    pub fn unwrap(&mut self, t_micros: u32) -> u64 {
        if let Some(last) = self.last
            && t_micros < last
            && last - t_micros > u32::MAX / 2
        {
            self.high += 1 << 32;
        }
        self.last = Some(t_micros);
        self.high + u64::from(t_micros)
    }

    /// Forgets the history (the board rebooted or its clock was set).
    pub fn reset(&mut self) {
        *self = Self::default();
    }
}

#[derive(Debug, Clone, Copy)]
struct BlockMin {
    board_secs: f64,
    residual_secs: f64,
}

/// The online estimator of one board's clock mapping.
#[derive(Debug, Clone)]
pub struct ClockSync {
    config: ClockSyncConfig,
    blocks: VecDeque<BlockMin>,
    current: Option<(f64, BlockMin)>,
    running_min: Option<f64>,
    line: Option<(f64, f64, f64)>,
}

impl ClockSync {
    /// An estimator with no observations.
    pub fn new(config: ClockSyncConfig) -> Self {
        Self {
            config,
            blocks: VecDeque::new(),
            current: None,
            running_min: None,
            line: None,
        }
    }

    /// Adds one observation: a sample stamped `board_secs` arrived at `arrival_secs` (host).
    pub fn observe(&mut self, board_secs: f64, arrival_secs: f64) {
        if !board_secs.is_finite() || !arrival_secs.is_finite() {
            return;
        }
        let residual_secs = arrival_secs - board_secs;
        self.running_min = Some(
            self.running_min
                .map_or(residual_secs, |m| m.min(residual_secs)),
        );
        let point = BlockMin {
            board_secs,
            residual_secs,
        };
        match &mut self.current {
            Some((start, min))
                if board_secs - *start < self.config.block_secs && board_secs >= *start =>
            {
                if residual_secs < min.residual_secs {
                    *min = point;
                }
            }
            _ => {
                if let Some((_, done)) = self.current.take() {
                    self.blocks.push_back(done);
                    while self.blocks.len() > self.config.blocks.max(2) {
                        self.blocks.pop_front();
                    }
                    self.refit();
                }
                self.current = Some((board_secs, point));
            }
        }
    }

    /// Least-squares line through the block minima, as (mean board time, residual at the
    /// mean, slope): centred for numerical stability.
    fn refit(&mut self) {
        let n = self.blocks.len();
        if n < 2 {
            return;
        }
        let nf = n as f64;
        let mean_b = self.blocks.iter().map(|p| p.board_secs).sum::<f64>() / nf;
        let mean_r = self.blocks.iter().map(|p| p.residual_secs).sum::<f64>() / nf;
        let (mut sbb, mut sbr) = (0.0, 0.0);
        for p in &self.blocks {
            sbb += (p.board_secs - mean_b).powi(2);
            sbr += (p.board_secs - mean_b) * (p.residual_secs - mean_r);
        }
        let slope = if sbb > 1e-9 { sbr / sbb } else { 0.0 };
        // The line should pass under the points (they are minima of a positive delay).
        let lowest = self
            .blocks
            .iter()
            .map(|p| p.residual_secs - (mean_r + slope * (p.board_secs - mean_b)))
            .fold(0.0_f64, f64::min);
        self.line = Some((mean_b, mean_r + lowest, slope));
    }

    /// Host time of a board time, once at least one observation exists.
    pub fn host_secs(&self, board_secs: f64) -> Option<f64> {
        if let Some((mean_b, r, slope)) = self.line {
            let mapped = board_secs + r + slope * (board_secs - mean_b);
            // The current block may already hold a smaller residual (e.g. after a jump).
            let floor = self
                .current
                .as_ref()
                .map(|(_, m)| board_secs + m.residual_secs);
            return Some(match floor {
                Some(f) if f < mapped - 0.05 => f,
                _ => mapped,
            });
        }
        self.running_min.map(|m| board_secs + m)
    }

    /// The estimated drift of the board's clock relative to the host's, parts per million
    /// (positive: the board runs slow, so host time grows faster than board time).
    pub fn drift_ppm(&self) -> f64 {
        self.line.map_or(0.0, |(_, _, slope)| slope * 1e6)
    }

    /// The current offset `host − board` at board time `board_secs`, seconds.
    pub fn offset_secs(&self, board_secs: f64) -> Option<f64> {
        self.host_secs(board_secs).map(|h| h - board_secs)
    }

    /// Forgets everything (the board rebooted: its clock restarted).
    pub fn reset(&mut self) {
        *self = Self::new(self.config);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(state: &mut u64) -> f64 {
        *state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*state >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn recovers_offset_and_drift_under_jitter() {
        let mut sync = ClockSync::new(ClockSyncConfig::default());
        let (offset, drift) = (123.456, 40e-6);
        let mut rng = 9;
        let mut true_t = 0.0;
        while true_t < 60.0 {
            let board = (true_t - offset) / (1.0 + drift);
            let delay = 0.004 + 0.02 * lcg(&mut rng);
            sync.observe(board, true_t + delay);
            true_t += 0.005;
        }
        let board = (true_t - offset) / (1.0 + drift);
        let mapped = sync.host_secs(board).unwrap();
        // Within a millisecond of "true time + minimum delay".
        assert!(
            (mapped - (true_t + 0.004)).abs() < 0.001,
            "err {}",
            mapped - true_t - 0.004
        );
        assert!(
            (sync.drift_ppm() - 40.0).abs() < 10.0,
            "drift {}",
            sync.drift_ppm()
        );
    }

    #[test]
    fn first_observation_gives_a_mapping() {
        let mut sync = ClockSync::new(ClockSyncConfig::default());
        assert!(sync.host_secs(1.0).is_none());
        sync.observe(1.0, 11.0);
        assert_eq!(sync.host_secs(2.0), Some(12.0));
    }

    #[test]
    fn unwrapper_handles_wrap() {
        let mut u = MicrosUnwrapper::default();
        assert_eq!(u.unwrap(u32::MAX - 10), u64::from(u32::MAX - 10));
        assert_eq!(u.unwrap(5), (1u64 << 32) + 5);
    }
}
