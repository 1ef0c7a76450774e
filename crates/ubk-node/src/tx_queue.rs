//! A fixed-size byte ring for outgoing frames: frames go in whole or not at all.

/// A ring of `N` bytes (`N` ≤ 65535).
#[derive(Debug, Clone)]
pub struct TxQueue<const N: usize> {
    buf: [u8; N],
    head: usize,
    len: usize,
}

impl<const N: usize> Default for TxQueue<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> TxQueue<N> {
    /// An empty queue.
    pub const fn new() -> Self {
        Self {
            buf: [0; N],
            head: 0,
            len: 0,
        }
    }

    /// Bytes waiting.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True if nothing waits.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Free space.
    pub fn free(&self) -> usize {
        N - self.len
    }

    /// Queues all of `bytes`, or nothing if they do not fit (returns false).
    pub fn push(&mut self, bytes: &[u8]) -> bool {
        if bytes.len() > self.free() {
            return false;
        }
        for &b in bytes {
            let tail = (self.head + self.len) % N;
            self.buf[tail] = b;
            self.len += 1;
        }
        true
    }

    /// The next byte to send, if any.
    pub fn peek(&self) -> Option<u8> {
        (self.len > 0).then(|| self.buf[self.head])
    }

    /// Drops the byte [`peek`](Self::peek) returned.
    pub fn pop(&mut self) {
        if self.len > 0 {
            self.head = (self.head + 1) % N;
            self.len -= 1;
        }
    }

    /// Offers bytes to `send` until it refuses one (returns false) or the queue is empty.
    pub fn drain(&mut self, mut send: impl FnMut(u8) -> bool) {
        while let Some(b) = self.peek() {
            if !send(b) {
                break;
            }
            self.pop();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::vec::Vec;

    #[test]
    fn frames_go_in_whole_and_come_out_in_order() {
        let mut q = TxQueue::<5>::new();
        assert!(q.push(&[1, 2, 3]));
        assert!(!q.push(&[4, 5, 6]));
        assert!(q.push(&[4, 5]));
        let mut out = Vec::new();
        q.drain(|b| {
            if out.len() == 2 {
                return false;
            }
            out.push(b);
            true
        });
        assert_eq!(out, [1, 2]);
        assert!(q.push(&[6]));
        let mut rest = Vec::new();
        q.drain(|b| {
            rest.push(b);
            true
        });
        assert_eq!(rest, [3, 4, 5, 6]);
        assert!(q.is_empty());
    }
}
