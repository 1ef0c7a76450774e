//! Command ids, handed out in one place.
//!
//! A board echoes a command's id in its ack or nack, so two commands in flight on one port
//! must not share one. The serial threads' opening commands use fixed ids (a thread has no
//! allocator of its own, and its commands are answered before the session sends any); every
//! other command takes the next id from a [`CommandIds`], which never hands out those. The
//! live session's commands and a board-calibration run ([`crate::board_calibration`]),
//! which may talk to the same port at the same time, draw from two ranges that do not
//! overlap: a late answer to one can never be taken for the other's.

/// The id of the `GetInfo` a serial thread sends when its port opens.
pub const OPENING_GET_INFO: u8 = 1;
/// The id of the `StartStreaming` a serial thread sends when its port opens.
pub const OPENING_START_STREAMING: u8 = 2;
/// The first id a [`CommandIds`] hands out (ids below are reserved for the openings).
pub const FIRST_ALLOCATED: u8 = 16;
/// The first id of a board-calibration run's range ([`CommandIds::board_calibration`]); the
/// session's range ends just below it.
pub const FIRST_BOARD_CALIBRATION: u8 = 128;

// The opening ids lie below the allocated ranges, which do not overlap.
const _: () = assert!(
    OPENING_GET_INFO < FIRST_ALLOCATED
        && OPENING_START_STREAMING < FIRST_ALLOCATED
        && FIRST_ALLOCATED < FIRST_BOARD_CALIBRATION
);

/// Hands out command ids from one range, wrapping back to its start.
#[derive(Debug, Clone)]
pub struct CommandIds {
    next: u8,
    first: u8,
    last: u8,
}

impl Default for CommandIds {
    /// The live session's range: [`FIRST_ALLOCATED`] to just below
    /// [`FIRST_BOARD_CALIBRATION`].
    fn default() -> Self {
        Self {
            next: FIRST_ALLOCATED,
            first: FIRST_ALLOCATED,
            last: FIRST_BOARD_CALIBRATION - 1,
        }
    }
}

impl CommandIds {
    /// A board-calibration run's range: [`FIRST_BOARD_CALIBRATION`] to 255.
    pub fn board_calibration() -> Self {
        Self {
            next: FIRST_BOARD_CALIBRATION,
            first: FIRST_BOARD_CALIBRATION,
            last: u8::MAX,
        }
    }

    /// The next id.
    pub fn take(&mut self) -> u8 {
        let id = self.next;
        self.next = if id >= self.last { self.first } else { id + 1 };
        id
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_wrap_without_touching_the_opening_ids() {
        let mut ids = CommandIds::default();
        let all: Vec<u8> = (0..600).map(|_| ids.take()).collect();
        assert!(all.iter().all(|id| *id >= FIRST_ALLOCATED));
        assert_eq!(all[0], FIRST_ALLOCATED);
        assert_eq!(
            all[usize::from(FIRST_BOARD_CALIBRATION - FIRST_ALLOCATED)],
            FIRST_ALLOCATED
        );
    }

    #[test]
    fn the_session_and_a_board_calibration_never_share_an_id() {
        let mut session = CommandIds::default();
        let mut run = CommandIds::board_calibration();
        let a: std::collections::HashSet<u8> = (0..1000).map(|_| session.take()).collect();
        let b: std::collections::HashSet<u8> = (0..1000).map(|_| run.take()).collect();
        assert!(a.is_disjoint(&b));
        assert_eq!(
            a.len() + b.len(),
            usize::from(u8::MAX - FIRST_ALLOCATED) + 1
        );
        assert!(b.iter().all(|id| *id >= FIRST_BOARD_CALIBRATION));
    }
}
