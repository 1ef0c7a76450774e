//! The sensors' own orientations, as the boards sent them, for the live calibration.
//!
//! The pipeline's frames hold the solved pose, which the IK has already bent onto the body
//! model (its elbow is the model's hinge): a calibration must see the readings themselves.
//! This tap decodes every port's bytes a second time (the pipeline keeps its decoder to
//! itself), maps each sample to host time with its own clock sync — the same estimator with
//! the same input as the pipeline's — and keeps a short timeline per segment, so that the
//! readings are interpolated at each frame's instant as the pipeline interpolates them. It
//! also hands every decoded message to whoever asks (a board's sensor-calibration run reads
//! its port's calibration and raw samples, which the pipeline ignores).

use crate::clock_sync::{ClockSync, ClockSyncConfig, MicrosUnwrapper};
use crate::ingest::CLOCK_RESTART_SECS;
use crate::timeline::{TimedOrientation, Timeline, TimelineConfig};
use ubk_core::model::{Segment, SegmentMap};
use ubk_core::types::Quat;
use ubk_proto::{Decoder, Message};

/// How much history the timeline keeps behind the newest frame, seconds.
const KEEP_SECS: f64 = 0.5;

struct TapPort {
    decoder: Decoder,
    unwrap: MicrosUnwrapper,
    clock: ClockSync,
    last_board_secs: Option<f64>,
}

impl TapPort {
    fn new() -> Self {
        Self {
            decoder: Decoder::new(),
            unwrap: MicrosUnwrapper::default(),
            clock: ClockSync::new(ClockSyncConfig::default()),
            last_board_secs: None,
        }
    }
}

/// See the module docs.
pub(super) struct RawTap {
    ports: Vec<TapPort>,
    timeline: Timeline,
}

impl RawTap {
    pub(super) fn new(ports: usize) -> Self {
        Self {
            ports: (0..ports).map(|_| TapPort::new()).collect(),
            timeline: Timeline::new(Segment::COUNT, TimelineConfig::default()),
        }
    }

    /// The port opened or closed: its stream starts over (as the pipeline's does).
    pub(super) fn port_reset(&mut self, port: usize, segment: Option<Segment>) {
        if let Some(p) = self.ports.get_mut(port) {
            *p = TapPort::new();
        }
        if let Some(s) = segment {
            self.timeline.clear(s.index());
        }
    }

    /// Decodes `bytes` from `port` (arrived at session time `arrival_secs`, its samples used
    /// for `segment`); every decoded message also goes to `on_message`.
    pub(super) fn push_bytes(
        &mut self,
        port: usize,
        arrival_secs: f64,
        mut bytes: &[u8],
        segment: Option<Segment>,
        mut on_message: impl FnMut(&Message),
    ) {
        let Some(p) = self.ports.get_mut(port) else {
            return;
        };
        while let Some(result) = p.decoder.feed(&mut bytes) {
            let Ok(message) = result else { continue };
            on_message(&message);
            let Message::Sample(s) = message else {
                continue;
            };
            let mut board_secs = p.unwrap.unwrap(s.t_micros) as f64 * 1e-6;
            if p.last_board_secs
                .is_some_and(|last| board_secs < last - CLOCK_RESTART_SECS)
            {
                // The board rebooted: its clock and its history start over.
                p.unwrap.reset();
                p.clock.reset();
                board_secs = p.unwrap.unwrap(s.t_micros) as f64 * 1e-6;
                if let Some(seg) = segment {
                    self.timeline.clear(seg.index());
                }
            }
            p.last_board_secs = Some(board_secs);
            p.clock.observe(board_secs, arrival_secs);
            let (Some(t_secs), Some(seg)) = (p.clock.host_secs(board_secs), segment) else {
                continue;
            };
            let w = s.world_from_sensor.unpack().to_wxyz();
            let q = nalgebra::Quaternion::new(
                f64::from(w[0]),
                f64::from(w[1]),
                f64::from(w[2]),
                f64::from(w[3]),
            );
            let norm = q.norm();
            if !(norm.is_finite() && norm > 0.5) {
                continue;
            }
            self.timeline.push(
                seg.index(),
                TimedOrientation {
                    t_secs,
                    world_from_sensor: Quat::new_unchecked(q / norm),
                },
            );
        }
    }

    /// Every sensor's reading at `t_secs`, or the first segment with none near it.
    pub(super) fn sample_at(&self, t_secs: f64) -> Result<SegmentMap<Quat>, Segment> {
        let mut out = SegmentMap::splat(Quat::identity());
        for s in Segment::ALL {
            match self.timeline.sample_at(s.index(), t_secs) {
                Some(i) => out[s] = i.world_from_sensor,
                None => return Err(s),
            }
        }
        Ok(out)
    }

    /// Forgets what lies well before `t_secs` (the frames have passed it).
    pub(super) fn trim(&mut self, t_secs: f64) {
        self.timeline.trim_before(t_secs - KEEP_SECS);
    }
}
