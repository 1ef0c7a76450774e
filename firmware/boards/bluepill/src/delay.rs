//! A busy-wait delay on the DWT cycle counter (SysTick is the sample timer).

use cortex_m::peripheral::DWT;
use embedded_hal::delay::DelayNs;

/// Delays by counting core cycles. The cycle counter must be running.
#[derive(Debug, Clone, Copy)]
pub struct CycleDelay {
    cycles_per_us: u32,
}

impl CycleDelay {
    /// A delay for a core clock of `sysclk_hz`.
    pub fn new(sysclk_hz: u32) -> Self {
        Self {
            cycles_per_us: (sysclk_hz / 1_000_000).max(1),
        }
    }
}

impl DelayNs for CycleDelay {
    fn delay_ns(&mut self, ns: u32) {
        // In chunks of ≤ 50 ms so the 32-bit cycle difference never wraps at 72 MHz.
        let mut left_us = ns.div_ceil(1000);
        while left_us > 0 {
            let chunk = left_us.min(50_000);
            let cycles = chunk * self.cycles_per_us;
            let start = DWT::cycle_count();
            while DWT::cycle_count().wrapping_sub(start) < cycles {}
            left_us -= chunk;
        }
    }
}
