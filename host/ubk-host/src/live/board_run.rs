//! Boards' sensor-calibration runs ([`TumbleRun`]) over the session's own ports: the worker
//! feeds each run its port's decoded messages and writes the frames it returns through the
//! port's serial thread, so the session keeps owning the ports.

use super::BoardRunStatus;
use crate::board_calibration::tumble_run::TumbleRun;
use ubk_proto::Message;

/// Per port, the last run (in progress or finished).
pub(super) struct BoardRuns {
    runs: Vec<Option<TumbleRun>>,
}

impl BoardRuns {
    pub(super) fn new(ports: usize) -> Self {
        Self {
            runs: (0..ports).map(|_| None).collect(),
        }
    }

    /// Starts a run on `port` with a motion of `motion_secs`; a run in progress there is
    /// left alone (returns false).
    pub(super) fn start(&mut self, port: usize, motion_secs: f64) -> bool {
        let Some(slot) = self.runs.get_mut(port) else {
            return false;
        };
        if slot.as_ref().is_some_and(|r| !r.is_finished()) {
            return false;
        }
        *slot = Some(TumbleRun::new(motion_secs));
        true
    }

    /// A run is in progress on `port` (the session then sends that board nothing else).
    pub(super) fn active(&self, port: usize) -> bool {
        self.runs
            .get(port)
            .and_then(Option::as_ref)
            .is_some_and(|r| !r.is_finished())
    }

    pub(super) fn on_message(&mut self, port: usize, message: &Message, now_secs: f64) {
        if let Some(Some(run)) = self.runs.get_mut(port)
            && !run.is_finished()
        {
            run.on_message(message, now_secs);
        }
    }

    /// The port closed: its run fails (the board keeps the calibration it had).
    pub(super) fn port_closed(&mut self, port: usize) {
        if let Some(Some(run)) = self.runs.get_mut(port) {
            run.abort("the port closed during the run; the board's calibration is unchanged");
        }
    }

    /// Every run's frames to write now, by port.
    pub(super) fn poll(&mut self, now_secs: f64) -> Vec<(usize, Vec<Vec<u8>>)> {
        self.runs
            .iter_mut()
            .enumerate()
            .filter_map(|(port, run)| {
                let run = run.as_mut()?;
                // A finished run may still hand out its last StopStreaming.
                let frames = run.poll(now_secs);
                (!frames.is_empty()).then_some((port, frames))
            })
            .collect()
    }

    pub(super) fn status(&self, port: usize, now_secs: f64) -> Option<BoardRunStatus> {
        let run = self.runs.get(port)?.as_ref()?;
        Some(BoardRunStatus {
            phase: run.phase().clone(),
            motion_progress: run.motion_progress(now_secs),
            samples: run.samples_collected(),
        })
    }
}
