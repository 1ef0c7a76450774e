//! A board's free-running clock: an offset from the simulation's time (when it powered on)
//! and a crystal drift.

use crate::rng::SimRng;

/// The clock of one board: `board_secs = (true_secs + offset_secs) · (1 + drift_ppm·10⁻⁶)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardClock {
    /// Board time at simulation time zero, seconds (boards power on at different times).
    pub offset_secs: f64,
    /// Rate error of the crystal, parts per million (a ±50 ppm part).
    pub drift_ppm: f64,
}

impl BoardClock {
    /// A perfect clock starting at zero.
    pub const IDEAL: Self = Self {
        offset_secs: 0.0,
        drift_ppm: 0.0,
    };

    /// A clock with an offset of 0…5 s and a drift of ±50 ppm.
    pub fn random(rng: &mut SimRng) -> Self {
        Self {
            offset_secs: rng.range(0.0, 5.0),
            drift_ppm: rng.range(-50.0, 50.0),
        }
    }

    /// Board time for a simulation time, seconds.
    pub fn board_secs(&self, true_secs: f64) -> f64 {
        (true_secs + self.offset_secs) * (1.0 + self.drift_ppm * 1e-6)
    }

    /// Board timestamp in microseconds (what the firmware's timer counts), truncated.
    pub fn board_micros(&self, true_secs: f64) -> u64 {
        let secs = self.board_secs(true_secs).max(0.0);
        (secs * 1e6) as u64
    }

    /// The simulation time at which the board's clock reads `board_secs`.
    pub fn true_secs(&self, board_secs: f64) -> f64 {
        board_secs / (1.0 + self.drift_ppm * 1e-6) - self.offset_secs
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn board_and_true_time_are_inverse() {
        let clock = BoardClock {
            offset_secs: 2.5,
            drift_ppm: 30.0,
        };
        for t in [0.0, 1.0, 100.0, 3600.0] {
            assert!((clock.true_secs(clock.board_secs(t)) - t).abs() < 1e-9);
        }
    }

    #[test]
    fn drift_accumulates() {
        let clock = BoardClock {
            offset_secs: 0.0,
            drift_ppm: 50.0,
        };
        // 50 ppm over 1000 s is 50 ms.
        assert!((clock.board_secs(1000.0) - 1000.05).abs() < 1e-9);
    }
}
