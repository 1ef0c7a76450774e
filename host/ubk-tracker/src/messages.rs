//! The window's message log: identical lines merge into one with a count, information
//! expires on its own, errors stay until dismissed, and only the newest few are shown (the
//! message area has a fixed height, so nothing moves under the cursor when a line arrives).

use crate::session::Message;

/// How long an informational line stays on screen, seconds.
pub const INFO_SECS: f64 = 12.0;

/// Lines the message area shows at most (its height is fixed to this many).
pub const SHOWN_LINES: usize = 3;

/// Lines kept at most (older ones are dropped).
const KEPT_LINES: usize = 50;

/// One line of the log.
#[derive(Debug, Clone, PartialEq)]
pub struct LogLine {
    /// The message.
    pub message: Message,
    /// UI time the message last arrived, seconds.
    pub at_secs: f64,
    /// How many times it arrived (identical messages merge).
    pub count: u32,
}

impl LogLine {
    /// The text shown: the message, and how often it came when more than once.
    pub fn display_text(&self) -> String {
        if self.count > 1 {
            format!("{} (×{})", self.message.text, self.count)
        } else {
            self.message.text.clone()
        }
    }
}

/// The message log, oldest first.
#[derive(Debug, Clone, Default)]
pub struct MessageLog {
    lines: Vec<LogLine>,
}

impl MessageLog {
    /// Adds `message` at `now_secs`. A message identical to one already in the log moves that
    /// line to the end with its count raised, instead of stacking a copy.
    pub fn push(&mut self, message: Message, now_secs: f64) {
        let count = match self.lines.iter().position(|l| l.message == message) {
            Some(i) => self.lines.remove(i).count.saturating_add(1),
            None => 1,
        };
        self.lines.push(LogLine {
            message,
            at_secs: now_secs,
            count,
        });
        if self.lines.len() > KEPT_LINES {
            self.lines.remove(0);
        }
    }

    /// Drops informational lines older than [`INFO_SECS`]; errors stay until dismissed.
    pub fn expire(&mut self, now_secs: f64) {
        self.lines
            .retain(|l| l.message.is_error || now_secs - l.at_secs < INFO_SECS);
    }

    /// Removes the line at `index` (as in [`MessageLog::lines`]).
    pub fn dismiss(&mut self, index: usize) {
        if index < self.lines.len() {
            self.lines.remove(index);
        }
    }

    /// Forgets every line.
    pub fn clear(&mut self) {
        self.lines.clear();
    }

    /// Every line, oldest first.
    pub fn lines(&self) -> &[LogLine] {
        &self.lines
    }

    /// True when there is nothing to show.
    pub fn is_empty(&self) -> bool {
        self.lines.is_empty()
    }

    /// True if any line is an error.
    pub fn has_error(&self) -> bool {
        self.lines.iter().any(|l| l.message.is_error)
    }

    /// The next moment a line expires, if any informational line is shown: the window
    /// repaints then (and not before) so the line disappears without input.
    pub fn next_expiry_secs(&self) -> Option<f64> {
        self.lines
            .iter()
            .filter(|l| !l.message.is_error)
            .map(|l| l.at_secs + INFO_SECS)
            .min_by(f64::total_cmp)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identical_lines_merge_with_a_count_and_info_expires() {
        let mut log = MessageLog::default();
        log.push(Message::error("port lost"), 0.0);
        log.push(Message::info("Source: simulator"), 1.0);
        log.push(Message::error("port lost"), 2.0);
        log.push(Message::error("port lost"), 3.0);
        assert_eq!(log.lines().len(), 2);
        let last = &log.lines()[1];
        assert_eq!((last.count, last.at_secs), (3, 3.0));
        assert_eq!(last.display_text(), "port lost (×3)");
        assert_eq!(log.next_expiry_secs(), Some(1.0 + INFO_SECS));
        log.expire(1.0 + INFO_SECS);
        assert_eq!(log.lines().len(), 1, "the info line expired");
        log.expire(1e6);
        assert!(log.has_error(), "errors stay until dismissed");
        log.dismiss(0);
        assert!(log.is_empty());
    }
}
