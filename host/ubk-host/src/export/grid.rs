//! The uniform time grid every export is written on.
//!
//! The solved frames are nominally on a fixed grid already (see [`crate::ingest`]), but not
//! always: during a total outage the pipeline stops solving and later skips ahead, which
//! leaves a hole in time (and after the skip the ticks may sit at another phase). An
//! export that wrote the frames as they come would hide the hole (CSV, `.mot`) or bend
//! time (BVH has one frame time for the whole take). [`on_grid`] puts the frames on
//! `t_k = t_0 + k·dt` from the first frame to the last instead:
//!
//! - `dt` is the stream's period, inferred from the frames: the median of the intervals
//!   between consecutive frames longer than a nanosecond (robust to holes, duplicates and
//!   the odd late frame), snapped to `1/n` s for the nearest integer rate `n` Hz when it is
//!   within 0.1 % of it (the pipeline's and the boards' rates are whole Hz; snapping
//!   removes float noise and the microsecond rounding of text time stamps). With no such
//!   interval (a single frame) it is [`FALLBACK_PERIOD_SECS`].
//! - A slot takes the solved frame nearest to it, within `dt/2`. Each frame goes to the slot
//!   its own time rounds to, so a frame off the grid never shifts the later ones; when two
//!   frames round to the same slot (only if frames come closer than `dt`), the nearer one is
//!   kept.
//! - A slot no frame fell into (a hole) holds the last frame before it, with every segment
//!   marked invalid.

use super::ExportError;
use crate::pipeline::BodyFrame;
use ubk_core::model::SegmentMap;

/// The grid step used when the frames give no interval to infer it from (a single frame):
/// the pipeline's default rate, 200 Hz.
pub const FALLBACK_PERIOD_SECS: f64 = 1.0 / 200.0;

/// The most [`on_grid`] fills in holes over a take, seconds. More is refused
/// ([`ExportError::TooManyHoles`]): the export would be an hour or more of copies of held
/// frames, or, for a corrupt time stamp, more slots than memory holds.
pub const MAX_FILL_SECS: f64 = 3600.0;

/// The most slots [`on_grid`] fills in holes (an hour at 1 kHz), whatever the step: the
/// memory bound behind [`MAX_FILL_SECS`] for a very short step.
const MAX_FILL_SLOTS: f64 = 3.6e6;

/// Intervals at most this long are duplicates, not the stream's period, seconds.
const MIN_STEP_SECS: f64 = 1e-9;

/// How close (relative) the median interval must be to `1/n` s to be snapped to it.
const SNAP_RELATIVE: f64 = 1e-3;

/// One slot of the grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridFrame<'a> {
    /// The slot's time, `t_0 + k·dt`, seconds.
    pub t_secs: f64,
    /// The solved frame in this slot, or, when [`GridFrame::filled`], the last one before it
    /// (held).
    pub frame: &'a BodyFrame,
    /// No solved frame fell into this slot: `frame` is held over a hole.
    pub filled: bool,
    /// Per segment: its values here are genuine (the slot has a solved frame and that frame
    /// had no gap for the segment).
    pub valid: SegmentMap<bool>,
    /// Per segment: how long it has been invalid up to this slot, seconds (the time since the
    /// last slot where it was valid; 0 where valid; infinite when it has not been valid since
    /// the first slot, so there is no genuine value to hold).
    pub held_secs: SegmentMap<f64>,
}

impl GridFrame<'_> {
    /// True when every segment is valid.
    pub fn all_valid(&self) -> bool {
        self.valid.0.iter().all(|v| *v)
    }
}

/// The frames of a take on one uniform time grid. See the module docs.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid<'a> {
    /// The grid step, seconds.
    pub dt_secs: f64,
    /// One entry per slot, `slots[k].t_secs = t_0 + k·dt_secs`.
    pub slots: Vec<GridFrame<'a>>,
}

/// The stream's period inferred from frame times sorted ascending (see the module docs).
fn infer_period_secs(sorted_secs: &[f64]) -> f64 {
    let mut steps: Vec<f64> = sorted_secs
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| *d > MIN_STEP_SECS)
        .collect();
    if steps.is_empty() {
        return FALLBACK_PERIOD_SECS;
    }
    let middle = steps.len() / 2;
    let (_, median, _) = steps.select_nth_unstable_by(middle, f64::total_cmp);
    let median = *median;
    let rate_hz = (1.0 / median).round();
    let snapped = 1.0 / rate_hz;
    if rate_hz >= 1.0 && (snapped - median).abs() <= SNAP_RELATIVE * median {
        snapped
    } else {
        median
    }
}

/// Puts `frames` on a uniform time grid (see the module docs). Frames with a non-finite time
/// are left out (they cannot be placed; their slot, if inside the take, is a hole).
///
/// Errors: [`ExportError::NoFrames`] when no frame has a finite time;
/// [`ExportError::TooManyHoles`] when the holes add up to more than [`MAX_FILL_SECS`].
pub fn on_grid(frames: &[BodyFrame]) -> Result<Grid<'_>, ExportError> {
    let mut timed: Vec<(f64, usize)> = frames
        .iter()
        .enumerate()
        .filter(|(_, f)| f.t_secs.is_finite())
        .map(|(i, f)| (f.t_secs, i))
        .collect();
    // Stable, and already in order for the pipeline's frames.
    timed.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (Some(&(t0, first)), Some(&(t_end, _))) = (timed.first(), timed.last()) else {
        return Err(ExportError::NoFrames);
    };
    let times: Vec<f64> = timed.iter().map(|(t, _)| *t).collect();
    let dt = infer_period_secs(&times);
    // Checked in floating point before anything is allocated: at least this many slots
    // get no frame.
    let span_slots = ((t_end - t0) / dt).round();
    let fill_slots = span_slots + 1.0 - timed.len() as f64;
    if fill_slots * dt > MAX_FILL_SECS || fill_slots > MAX_FILL_SLOTS {
        let (at_secs, longest_secs) = times
            .windows(2)
            .map(|w| (w[0], w[1] - w[0]))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((t0, 0.0));
        return Err(ExportError::TooManyHoles {
            filled_secs: fill_slots * dt,
            longest_secs,
            at_secs,
        });
    }
    let slot_of = |t: f64| ((t - t0) / dt).round() as usize;
    let n = span_slots as usize + 1;
    // Per slot: the nearest frame and its distance to the slot.
    let mut nearest: Vec<Option<(usize, f64)>> = vec![None; n];
    for &(t, i) in &timed {
        let k = slot_of(t).min(n - 1);
        let d = (t - (t0 + k as f64 * dt)).abs();
        if nearest[k].is_none_or(|(_, best)| d < best) {
            nearest[k] = Some((i, d));
        }
    }
    let mut last_valid: SegmentMap<Option<usize>> = SegmentMap::splat(None);
    let mut held = &frames[first];
    let slots = nearest
        .iter()
        .enumerate()
        .map(|(k, slot)| {
            let (frame, filled) = match slot {
                Some((i, _)) => (&frames[*i], false),
                None => (held, true),
            };
            held = frame;
            // A refused solve holds the previous pose: nothing in it was measured.
            let valid = frame.gaps.map(|_, gap| !filled && !gap && !frame.refused);
            let held_secs = SegmentMap::from_fn(|s| {
                if valid[s] {
                    last_valid[s] = Some(k);
                    0.0
                } else {
                    last_valid[s].map_or(f64::INFINITY, |j| (k - j) as f64 * dt)
                }
            });
            GridFrame {
                t_secs: t0 + k as f64 * dt,
                frame,
                filled,
                valid,
                held_secs,
            }
        })
        .collect();
    Ok(Grid { dt_secs: dt, slots })
}
