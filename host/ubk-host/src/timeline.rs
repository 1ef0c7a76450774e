//! The common timeline: every sensor's orientation interpolated to the same host instant.
//!
//! Boards sample at their own instants; the IK wants all six orientations at one. Each
//! channel keeps a short history of `(host time, world_from_sensor)`; [`Timeline::sample_at`]
//! slerps between the two samples around the requested instant and reports a gap when they
//! are too far apart (lost frames) or when the instant is outside what the channel has.

use std::collections::VecDeque;
use ubk_core::types::Quat;

/// Spherical linear interpolation from `a` (at `t = 0`) to `b` (at `t = 1`) along the
/// shorter arc. Never NaN: nearly equal rotations fall back to a normalised lerp.
pub fn slerp(a: &Quat, b: &Quat, t: f64) -> Quat {
    let (qa, mut qb) = (a.quaternion(), *b.quaternion());
    let mut dot = qa.coords.dot(&qb.coords);
    if dot < 0.0 {
        qb = -qb;
        dot = -dot;
    }
    // The half-angle θ between the two on the unit sphere of R⁴, from atan2 of the part of
    // `qb` orthogonal to `qa` (its norm is sin θ): accurate for small angles, where acos of
    // the dot product loses half the digits.
    let sin_theta = (qb.coords - qa.coords * dot).norm();
    let theta = sin_theta.atan2(dot);
    let coords = if theta < 1e-6 {
        // Linear interpolation differs from the arc by O(θ³) here: below rounding.
        qa.coords * (1.0 - t) + qb.coords * t
    } else {
        let wa = ((1.0 - t) * theta).sin() / sin_theta;
        let wb = (t * theta).sin() / sin_theta;
        qa.coords * wa + qb.coords * wb
    };
    let norm = coords.norm();
    if norm.is_finite() && norm > 1e-12 {
        Quat::new_unchecked(nalgebra::Quaternion::from(coords / norm))
    } else {
        *a
    }
}

/// One stored sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimedOrientation {
    /// Host time, seconds.
    pub t_secs: f64,
    /// `world_from_sensor` at that instant.
    pub world_from_sensor: Quat,
}

/// What a channel has at an instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interpolated {
    /// The interpolated (or held) orientation.
    pub world_from_sensor: Quat,
    /// True when the value is not a genuine interpolation between close samples: samples
    /// were missing around the instant, or it lies past the newest one.
    pub gap: bool,
}

/// Tuning of the timeline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimelineConfig {
    /// Two neighbouring samples farther apart than this are a gap, seconds.
    pub max_gap_secs: f64,
    /// History kept per channel, seconds.
    pub history_secs: f64,
}

impl Default for TimelineConfig {
    fn default() -> Self {
        Self {
            // Two and a half periods at 200 Hz: one lost frame is bridged but flagged.
            max_gap_secs: 0.0125,
            history_secs: 2.0,
        }
    }
}

/// The per-channel histories.
#[derive(Debug, Clone)]
pub struct Timeline {
    config: TimelineConfig,
    channels: Vec<VecDeque<TimedOrientation>>,
}

impl Timeline {
    /// A timeline with `channels` empty channels.
    pub fn new(channels: usize, config: TimelineConfig) -> Self {
        Self {
            config,
            channels: vec![VecDeque::new(); channels],
        }
    }

    /// The configuration.
    pub fn config(&self) -> &TimelineConfig {
        &self.config
    }

    /// Number of channels.
    pub fn channels(&self) -> usize {
        self.channels.len()
    }

    /// Adds a sample to `channel`. Out-of-order samples (older than the newest) are dropped.
    pub fn push(&mut self, channel: usize, sample: TimedOrientation) {
        let Some(history) = self.channels.get_mut(channel) else {
            return;
        };
        if history
            .back()
            .is_some_and(|last| sample.t_secs <= last.t_secs)
        {
            return;
        }
        history.push_back(sample);
        let horizon = sample.t_secs - self.config.history_secs;
        while history.front().is_some_and(|s| s.t_secs < horizon) && history.len() > 2 {
            history.pop_front();
        }
    }

    /// Empties one channel (its board reconnected with a new clock).
    pub fn clear(&mut self, channel: usize) {
        if let Some(history) = self.channels.get_mut(channel) {
            history.clear();
        }
    }

    /// Host time of the newest sample of `channel`.
    pub fn newest_secs(&self, channel: usize) -> Option<f64> {
        self.channels.get(channel)?.back().map(|s| s.t_secs)
    }

    /// Host time of the oldest sample of `channel`.
    pub fn oldest_secs(&self, channel: usize) -> Option<f64> {
        self.channels.get(channel)?.front().map(|s| s.t_secs)
    }

    /// The orientation of `channel` at `t_secs`: slerped between its neighbours, or held
    /// from the nearest sample (flagged as a gap) outside the history. `None` if the channel
    /// has no sample.
    pub fn sample_at(&self, channel: usize, t_secs: f64) -> Option<Interpolated> {
        let history = self.channels.get(channel)?;
        let (first, last) = (history.front()?, history.back()?);
        if t_secs >= last.t_secs {
            return Some(Interpolated {
                world_from_sensor: last.world_from_sensor,
                gap: t_secs - last.t_secs > 1e-9,
            });
        }
        if t_secs <= first.t_secs {
            return Some(Interpolated {
                world_from_sensor: first.world_from_sensor,
                gap: first.t_secs - t_secs > 1e-9,
            });
        }
        // First sample after t: binary search over the (sorted) deque.
        let after = history.partition_point(|s| s.t_secs <= t_secs);
        let (a, b) = (&history[after - 1], &history[after]);
        let span = b.t_secs - a.t_secs;
        let frac = if span > 0.0 {
            (t_secs - a.t_secs) / span
        } else {
            0.0
        };
        Some(Interpolated {
            world_from_sensor: slerp(&a.world_from_sensor, &b.world_from_sensor, frac),
            gap: span > self.config.max_gap_secs,
        })
    }

    /// Drops samples older than `t_secs` except the last one before it (still needed to
    /// interpolate at `t_secs`).
    pub fn trim_before(&mut self, t_secs: f64) {
        for history in &mut self.channels {
            while history.len() > 1 && history[1].t_secs <= t_secs {
                history.pop_front();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use proptest::prelude::*;

    fn rot(axis: Vector3<f64>, angle: f64) -> Quat {
        Quat::from_scaled_axis(axis.normalize() * angle)
    }

    #[test]
    fn slerp_halfway_about_one_axis() {
        let a = Quat::identity();
        let b = rot(Vector3::z(), 1.0);
        let mid = slerp(&a, &b, 0.5);
        assert!((mid.angle() - 0.5).abs() < 1e-12);
    }

    #[test]
    fn slerp_takes_the_short_arc_for_negated_quaternions() {
        let a = rot(Vector3::x(), 0.2);
        let b = Quat::new_unchecked(-*rot(Vector3::x(), 0.4).quaternion());
        let mid = slerp(&a, &b, 0.5);
        assert!((mid.angle_to(&rot(Vector3::x(), 0.3))).abs() < 1e-12);
    }

    proptest! {
        #[test]
        fn slerp_hits_its_ends_and_stays_unit(
            ax in -1.0f64..1.0, ay in -1.0f64..1.0, az in 0.1f64..1.0,
            angle in 0.0f64..3.0, t in 0.0f64..1.0,
        ) {
            let a = rot(Vector3::new(0.3, -0.2, 0.9), 0.7);
            let b = a * rot(Vector3::new(ax, ay, az), angle);
            prop_assert!(slerp(&a, &b, 0.0).angle_to(&a) < 1e-9);
            prop_assert!(slerp(&a, &b, 1.0).angle_to(&b) < 1e-6);
            let q = slerp(&a, &b, t);
            prop_assert!((q.quaternion().norm() - 1.0).abs() < 1e-12);
            // Constant angular speed along the arc.
            prop_assert!((q.angle_to(&a) - t * a.angle_to(&b)).abs() < 1e-6);
        }
    }

    #[test]
    fn timeline_interpolates_and_flags_gaps() {
        let mut tl = Timeline::new(1, TimelineConfig::default());
        for (i, t) in [0.0, 0.005, 0.010, 0.040].iter().enumerate() {
            tl.push(
                0,
                TimedOrientation {
                    t_secs: *t,
                    world_from_sensor: rot(Vector3::z(), i as f64 * 0.1),
                },
            );
        }
        let mid = tl.sample_at(0, 0.0025).unwrap();
        assert!(!mid.gap);
        assert!((mid.world_from_sensor.angle() - 0.05).abs() < 1e-9);
        assert!(tl.sample_at(0, 0.02).unwrap().gap, "30 ms hole");
        assert!(tl.sample_at(0, 0.05).unwrap().gap, "past the newest");
        assert!(!tl.sample_at(0, 0.040).unwrap().gap);
    }
}
