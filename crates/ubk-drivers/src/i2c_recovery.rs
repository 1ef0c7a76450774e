//! I²C bus recovery: clocking a slave that holds SDA low free.
//!
//! A slave reset (or a master reset) in the middle of a read can leave it driving SDA low,
//! waiting for clocks that never come; every later transfer then fails with arbitration
//! loss or a busy bus. The remedy (I²C specification UM10204, §3.1.16 "Bus clear") is to
//! drive SCL as a GPIO for up to nine clock pulses until SDA reads high, then make a STOP.
//! The board switches the pins to open-drain GPIO, calls [`clear_bus`], then gives them back to
//! the I²C peripheral and re-initialises the sensors.

use embedded_hal::delay::DelayNs;
use embedded_hal::digital::{InputPin, OutputPin};

/// Half a clock period at 100 kHz, the slowest standard rate: every slave follows it.
const HALF_PERIOD_US: u32 = 5;
/// Clock pulses the specification asks for at most.
const MAX_PULSES: u8 = 9;

/// What a bus clear found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum BusClear {
    /// SDA was already high; a STOP was still sent.
    WasIdle,
    /// SDA went high after this many pulses.
    Freed {
        /// Pulses it took.
        pulses: u8,
    },
    /// SDA still low after nine pulses: a hardware fault (short, dead slave).
    StillStuck,
}

/// Pulses SCL until SDA is released (at most nine pulses), then generates a STOP.
/// `scl` and `sda` must be open-drain outputs that can read their own level (`sda` as
/// `InputPin + OutputPin`). Pin errors are returned as they are.
pub fn clear_bus<SCL, SDA, E>(
    scl: &mut SCL,
    sda: &mut SDA,
    delay: &mut impl DelayNs,
) -> Result<BusClear, E>
where
    SCL: OutputPin<Error = E>,
    SDA: OutputPin<Error = E> + InputPin<Error = E>,
{
    sda.set_high()?;
    scl.set_high()?;
    delay.delay_us(HALF_PERIOD_US);
    let mut result = BusClear::WasIdle;
    if sda.is_low()? {
        result = BusClear::StillStuck;
        for pulse in 1..=MAX_PULSES {
            scl.set_low()?;
            delay.delay_us(HALF_PERIOD_US);
            scl.set_high()?;
            delay.delay_us(HALF_PERIOD_US);
            if sda.is_high()? {
                result = BusClear::Freed { pulses: pulse };
                break;
            }
        }
    }
    // STOP: SDA low → high while SCL is high.
    scl.set_low()?;
    delay.delay_us(HALF_PERIOD_US);
    sda.set_low()?;
    delay.delay_us(HALF_PERIOD_US);
    scl.set_high()?;
    delay.delay_us(HALF_PERIOD_US);
    sda.set_high()?;
    delay.delay_us(HALF_PERIOD_US);
    Ok(result)
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_hal_mock::eh1::delay::NoopDelay;
    use embedded_hal_mock::eh1::digital::{Mock, State, Transaction as T};
    use std::vec::Vec;

    fn stop() -> (Vec<T>, Vec<T>) {
        (
            vec![T::set(State::Low), T::set(State::High)],
            vec![T::set(State::Low), T::set(State::High)],
        )
    }

    #[test]
    fn idle_bus_gets_only_a_stop() {
        let (scl_stop, sda_stop) = stop();
        let mut scl_t = vec![T::set(State::High)];
        scl_t.extend(scl_stop);
        let mut sda_t = vec![T::set(State::High), T::get(State::High)];
        sda_t.extend(sda_stop);
        let mut scl = Mock::new(&scl_t);
        let mut sda = Mock::new(&sda_t);
        assert_eq!(
            clear_bus(&mut scl, &mut sda, &mut NoopDelay),
            Ok(BusClear::WasIdle)
        );
        scl.done();
        sda.done();
    }

    #[test]
    fn stuck_slave_is_clocked_free() {
        let (scl_stop, sda_stop) = stop();
        let mut scl_t = vec![T::set(State::High)];
        let mut sda_t = vec![T::set(State::High), T::get(State::Low)];
        for pulse in 1..=3 {
            scl_t.extend([T::set(State::Low), T::set(State::High)]);
            sda_t.push(T::get(if pulse == 3 { State::High } else { State::Low }));
        }
        scl_t.extend(scl_stop);
        sda_t.extend(sda_stop);
        let mut scl = Mock::new(&scl_t);
        let mut sda = Mock::new(&sda_t);
        assert_eq!(
            clear_bus(&mut scl, &mut sda, &mut NoopDelay),
            Ok(BusClear::Freed { pulses: 3 })
        );
        scl.done();
        sda.done();
    }

    #[test]
    fn nine_pulses_at_most() {
        let (scl_stop, sda_stop) = stop();
        let mut scl_t = vec![T::set(State::High)];
        let mut sda_t = vec![T::set(State::High), T::get(State::Low)];
        for _ in 0..9 {
            scl_t.extend([T::set(State::Low), T::set(State::High)]);
            sda_t.push(T::get(State::Low));
        }
        scl_t.extend(scl_stop);
        sda_t.extend(sda_stop);
        let mut scl = Mock::new(&scl_t);
        let mut sda = Mock::new(&sda_t);
        assert_eq!(
            clear_bus(&mut scl, &mut sda, &mut NoopDelay),
            Ok(BusClear::StillStuck)
        );
        scl.done();
        sda.done();
    }
}
