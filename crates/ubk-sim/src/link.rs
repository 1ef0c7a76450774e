//! Faults of the Bluetooth serial link: lost frames, corrupted bytes, delivery delay and
//! disconnects.
//!
//! The model works on whole encoded frames (what the firmware writes in one go) and on their
//! bytes, so the host's decoder sees the same damage a radio link produces: missing frames,
//! CRC failures, and silence while the link is down.

use crate::rng::SimRng;

/// How bad the link is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkFaultConfig {
    /// Probability that a frame is lost whole.
    pub frame_loss_prob: f64,
    /// Probability that any one byte is corrupted (one bit flipped).
    pub byte_corrupt_prob: f64,
    /// Mean delivery delay, seconds (Bluetooth SPP buffers a few milliseconds).
    pub delay_mean_secs: f64,
    /// Extra random delay, uniform in `[0, delay_jitter_secs)`.
    pub delay_jitter_secs: f64,
    /// Mean time between disconnects, seconds; `f64::INFINITY` for none.
    pub disconnect_every_secs: f64,
    /// How long a disconnect lasts, seconds.
    pub disconnect_secs: f64,
}

impl LinkFaultConfig {
    /// A perfect link: no loss, no corruption, no delay.
    pub const PERFECT: Self = Self {
        frame_loss_prob: 0.0,
        byte_corrupt_prob: 0.0,
        delay_mean_secs: 0.0,
        delay_jitter_secs: 0.0,
        disconnect_every_secs: f64::INFINITY,
        disconnect_secs: 0.0,
    };

    /// A working Bluetooth link: 0.2 % frames lost, 10⁻⁵ bytes corrupted, 4–10 ms delay,
    /// no disconnects.
    pub const BLUETOOTH: Self = Self {
        frame_loss_prob: 0.002,
        byte_corrupt_prob: 1e-5,
        delay_mean_secs: 0.004,
        delay_jitter_secs: 0.006,
        disconnect_every_secs: f64::INFINITY,
        disconnect_secs: 0.0,
    };
}

impl Default for LinkFaultConfig {
    fn default() -> Self {
        Self::PERFECT
    }
}

/// What the link does to one frame.
#[derive(Debug, Clone, PartialEq)]
pub enum Delivery {
    /// The bytes arrive (possibly corrupted) at this simulation time.
    Arrives {
        /// Arrival time, seconds of simulation time.
        at_secs: f64,
    },
    /// The frame is lost.
    Lost,
    /// The link is down (the port has vanished).
    Down,
}

/// The fault state of one link.
#[derive(Debug, Clone)]
pub struct LinkFaults {
    config: LinkFaultConfig,
    rng: SimRng,
    last_arrival_secs: f64,
    next_disconnect_secs: f64,
    down_until_secs: f64,
}

impl LinkFaults {
    /// A link with its own random stream.
    pub fn new(config: LinkFaultConfig, mut rng: SimRng) -> Self {
        let next_disconnect_secs = Self::draw_gap(&config, &mut rng, 0.0);
        Self {
            config,
            rng,
            last_arrival_secs: f64::NEG_INFINITY,
            next_disconnect_secs,
            down_until_secs: f64::NEG_INFINITY,
        }
    }

    fn draw_gap(config: &LinkFaultConfig, rng: &mut SimRng, now: f64) -> f64 {
        if config.disconnect_every_secs.is_finite() {
            now + config.disconnect_every_secs * rng.range(0.5, 1.5)
        } else {
            f64::INFINITY
        }
    }

    /// Whether the link is down at `now_secs`.
    pub fn is_down(&mut self, now_secs: f64) -> bool {
        if now_secs >= self.next_disconnect_secs {
            self.down_until_secs = self.next_disconnect_secs + self.config.disconnect_secs;
            self.next_disconnect_secs =
                Self::draw_gap(&self.config, &mut self.rng, self.down_until_secs);
        }
        now_secs < self.down_until_secs
    }

    /// Forces a disconnect from `now_secs` for `secs` (for tests: "the port vanishes").
    pub fn force_disconnect(&mut self, now_secs: f64, secs: f64) {
        self.down_until_secs = now_secs + secs;
    }

    /// Decides the fate of a frame sent at `sent_secs`, corrupting `bytes` in place. Arrivals
    /// are in order (a serial link is a FIFO).
    pub fn transmit(&mut self, sent_secs: f64, bytes: &mut [u8]) -> Delivery {
        if self.is_down(sent_secs) {
            return Delivery::Down;
        }
        if self.rng.chance(self.config.frame_loss_prob) {
            return Delivery::Lost;
        }
        if self.config.byte_corrupt_prob > 0.0 {
            for byte in bytes.iter_mut() {
                if self.rng.chance(self.config.byte_corrupt_prob) {
                    *byte ^= 1 << (self.rng.next_u64() % 8);
                }
            }
        }
        let delay = self.config.delay_mean_secs
            + self.rng.range(0.0, self.config.delay_jitter_secs.max(0.0));
        let at_secs = (sent_secs + delay).max(self.last_arrival_secs);
        self.last_arrival_secs = at_secs;
        Delivery::Arrives { at_secs }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perfect_link_delivers_unchanged_and_in_order() {
        let mut link = LinkFaults::new(LinkFaultConfig::PERFECT, SimRng::new(1));
        let mut bytes = [1u8, 2, 3];
        assert_eq!(
            link.transmit(0.5, &mut bytes),
            Delivery::Arrives { at_secs: 0.5 }
        );
        assert_eq!(bytes, [1, 2, 3]);
    }

    #[test]
    fn lossy_link_loses_about_the_configured_fraction() {
        let config = LinkFaultConfig {
            frame_loss_prob: 0.1,
            ..LinkFaultConfig::PERFECT
        };
        let mut link = LinkFaults::new(config, SimRng::new(2));
        let lost = (0..10_000)
            .filter(|i| link.transmit(*i as f64 * 0.005, &mut [0u8; 4]) == Delivery::Lost)
            .count();
        assert!((800..1200).contains(&lost), "lost {lost}");
    }

    #[test]
    fn arrivals_never_go_backwards() {
        let mut link = LinkFaults::new(LinkFaultConfig::BLUETOOTH, SimRng::new(3));
        let mut last = f64::NEG_INFINITY;
        for i in 0..1000 {
            if let Delivery::Arrives { at_secs } = link.transmit(i as f64 * 0.005, &mut [0u8; 8]) {
                assert!(at_secs >= last);
                last = at_secs;
            }
        }
    }

    #[test]
    fn forced_disconnect_silences_the_link() {
        let mut link = LinkFaults::new(LinkFaultConfig::PERFECT, SimRng::new(4));
        link.force_disconnect(1.0, 0.5);
        assert_eq!(link.transmit(1.2, &mut [0u8; 2]), Delivery::Down);
        assert!(matches!(
            link.transmit(1.6, &mut [0u8; 2]),
            Delivery::Arrives { .. }
        ));
    }
}
