//! The live option: the same model as the offline smoother ([`super`]: measurement
//! covariance, constant-velocity prior, segments), run causally with a fixed lag.
//!
//! Each [`FixedLag::push`] runs the forward Kalman filter one step and then the RTS backward
//! pass over the last `lag` frames only, and returns the estimate of the frame pushed `lag`
//! pushes ago: the smoothed value with everything measured up to now. Its added latency is
//! exactly `lag` frames (`lag / f` at the stream's rate `f`). With `lag = 0` it is the
//! causal Kalman filter: no added frame, and under the constant-velocity prior no steady lag
//! on a ramp (its step response settles within a few tens of ms; docs/SMOOTHER.md).
//!
//! Frame `k`'s estimate equals the offline smoother's over the samples `..= k + lag` (a
//! test checks it to 1e-9): the fixed-lag smoother is the RTS smoother that stops `lag`
//! frames into the future. Fixed memory (`MAX_LAG_FRAMES + 1` states), no allocation, never
//! NaN: a frame it cannot estimate is [`Smoothed::estimated`] false.

use super::{ACCEL_PSD_RAD2_S3, INITIAL_SPEED_RAD_S, Sample, Smoothed};
use super::{M, SmootherConfig, State, V, backward, usable};

/// The longest lag, frames (0.16 s at 200 Hz).
pub const MAX_LAG_FRAMES: usize = 32;

/// One frame of the window.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Entry<const N: usize> {
    t_secs: f64,
    /// The filtered state, `None` outside every segment.
    filtered: Option<State<N>>,
    /// Starts a segment: not predicted from the previous entry.
    restart: bool,
}

impl<const N: usize> Entry<N> {
    const EMPTY: Self = Self {
        t_secs: f64::NAN,
        filtered: None,
        restart: true,
    };
}

/// The fixed-lag smoother of one block of `N` joint variables (module docs).
#[derive(Debug, Clone)]
pub struct FixedLag<const N: usize> {
    lag: usize,
    psd: f64,
    max_gap_secs: f64,
    ring: [Entry<N>; MAX_LAG_FRAMES + 1],
    /// Index of the next entry to write.
    head: usize,
    /// Entries written since the start (saturating at the ring's length).
    len: usize,
    state: Option<State<N>>,
    last_t_secs: f64,
    last_measured_secs: f64,
}

impl<const N: usize> FixedLag<N> {
    /// A smoother with `lag` frames (at most [`MAX_LAG_FRAMES`]) and `config`'s prior and
    /// gap bound.
    pub fn new(lag: usize, config: &SmootherConfig) -> Self {
        let psd = if config.accel_psd_rad2_s3.is_finite() && config.accel_psd_rad2_s3 > 0.0 {
            config.accel_psd_rad2_s3
        } else {
            ACCEL_PSD_RAD2_S3
        };
        Self {
            lag: lag.min(MAX_LAG_FRAMES),
            psd,
            max_gap_secs: if config.max_gap_secs.is_nan() {
                0.0
            } else {
                config.max_gap_secs
            },
            ring: [Entry::EMPTY; MAX_LAG_FRAMES + 1],
            head: 0,
            len: 0,
            state: None,
            last_t_secs: f64::NEG_INFINITY,
            last_measured_secs: f64::NEG_INFINITY,
        }
    }

    /// The lag, frames.
    pub fn lag(&self) -> usize {
        self.lag
    }

    /// Ends the current segment: the next measurement starts afresh (e.g. the model or the
    /// calibration changed, so the joints jump). The frames in the window keep their
    /// estimates from before.
    pub fn break_segment(&mut self) {
        self.state = None;
    }

    /// Filters one more frame and returns the estimate of the frame pushed `lag` pushes ago,
    /// `None` until `lag + 1` frames were pushed.
    pub fn push(&mut self, sample: &Sample<N>) -> Option<Smoothed<N>> {
        let t = sample.t_secs;
        let m = if t.is_finite() {
            usable(&sample.measurement)
        } else {
            None
        };
        if !t.is_finite() || t < self.last_t_secs {
            self.state = None;
        }
        let mut restart = false;
        let start = |m: &super::Measurement<N>| State {
            q: m.q,
            v: V::zeros(),
            qq: m.cov,
            qv: M::zeros(),
            vv: M::identity() * (INITIAL_SPEED_RAD_S * INITIAL_SPEED_RAD_S),
        };
        match self.state {
            Some(s) if t - self.last_measured_secs <= self.max_gap_secs => {
                let predicted = s.predict(t - self.last_t_secs, self.psd);
                let next = m.and_then(|m| predicted.update(m)).unwrap_or(predicted);
                self.state = next.is_finite().then_some(next);
            }
            _ => {
                self.state = m.map(start);
                restart = true;
            }
        }
        if m.is_some() && self.state.is_some() {
            self.last_measured_secs = t;
        }
        self.last_t_secs = if t.is_finite() { t } else { f64::NEG_INFINITY };
        self.ring[self.head] = Entry {
            t_secs: t,
            filtered: self.state,
            restart,
        };
        let newest = self.head;
        self.head = (self.head + 1) % self.ring.len();
        self.len = (self.len + 1).min(self.ring.len());
        if self.len <= self.lag {
            return None;
        }
        // Backward from the newest to the frame `lag` back.
        let at = |back: usize| (newest + self.ring.len() - back) % self.ring.len();
        let mut next = self.ring[newest].filtered;
        for back in 1..=self.lag {
            let (e, after) = (self.ring[at(back)], self.ring[at(back - 1)]);
            next = match (e.filtered, next) {
                (Some(f), Some(n)) if !after.restart => {
                    let dt = after.t_secs - e.t_secs;
                    Some(backward(&f, &f.predict(dt, self.psd), &n, dt).unwrap_or(f))
                }
                (f, _) => f,
            };
        }
        Some(match next {
            Some(s) if s.is_finite() => Smoothed {
                q: s.q,
                cov: s.qq,
                estimated: true,
            },
            _ => Smoothed::default(),
        })
    }
}

#[cfg(test)]
mod tests;
