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
use std::borrow::Borrow;
use std::convert::Infallible;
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

impl Grid<'_> {
    /// The grid's plan: its first slot's time, its step and its length.
    pub fn plan(&self) -> GridPlan {
        GridPlan {
            t0_secs: self.slots.first().map_or(0.0, |s| s.t_secs),
            dt_secs: self.dt_secs,
            slots: self.slots.len(),
        }
    }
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

/// Where a take's slots are: the grid's start, step and length, planned from the times of its
/// frames (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridPlan {
    /// The first slot's time, the first frame's, seconds.
    pub t0_secs: f64,
    /// The grid step, seconds.
    pub dt_secs: f64,
    /// How many slots, from the first frame to the last.
    pub slots: usize,
}

impl GridPlan {
    /// The grid of frames at `sorted_secs` (ascending and finite).
    ///
    /// Errors: [`ExportError::NoFrames`] for no time; [`ExportError::TooManyHoles`] when the
    /// holes add up to more than [`MAX_FILL_SECS`].
    pub fn of_sorted_times(sorted_secs: &[f64]) -> Result<Self, ExportError> {
        let (Some(&t0), Some(&t_end)) = (sorted_secs.first(), sorted_secs.last()) else {
            return Err(ExportError::NoFrames);
        };
        let dt = infer_period_secs(sorted_secs);
        // Checked in floating point before anything is allocated: at least this many slots
        // get no frame.
        let span_slots = ((t_end - t0) / dt).round();
        let fill_slots = span_slots + 1.0 - sorted_secs.len() as f64;
        if fill_slots * dt > MAX_FILL_SECS || fill_slots > MAX_FILL_SLOTS {
            let (at_secs, longest_secs) = sorted_secs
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
        Ok(Self {
            t0_secs: t0,
            dt_secs: dt,
            slots: span_slots as usize + 1,
        })
    }

    /// The slot a frame at `t_secs` goes to: the one its time rounds to (the last one at
    /// most).
    fn slot_of(&self, t_secs: f64) -> usize {
        (((t_secs - self.t0_secs) / self.dt_secs).round() as usize).min(self.slots - 1)
    }

    /// Slot `k`'s time, seconds.
    fn slot_secs(&self, k: usize) -> f64 {
        self.t0_secs + k as f64 * self.dt_secs
    }
}

/// A slot as [`Slotter`] emits it: a [`GridFrame`] but for its frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlotInfo {
    /// The slot's time, seconds.
    pub t_secs: f64,
    /// No frame fell into this slot: its frame is the last one before it, held.
    pub filled: bool,
    /// Per segment: its values here are genuine ([`GridFrame::valid`]).
    pub valid: SegmentMap<bool>,
    /// Per segment: how long it has been invalid up to this slot ([`GridFrame::held_secs`]).
    pub held_secs: SegmentMap<f64>,
}

impl SlotInfo {
    /// The slot with its frame.
    pub fn with_frame(self, frame: &BodyFrame) -> GridFrame<'_> {
        GridFrame {
            t_secs: self.t_secs,
            frame,
            filled: self.filled,
            valid: self.valid,
            held_secs: self.held_secs,
        }
    }
}

/// Puts frames on a [`GridPlan`]'s slots one at a time, in time order, emitting each slot as
/// soon as no later frame can take it: [`on_grid`]'s rule (see the module docs) for a take
/// that is solved frame by frame and never held whole. `F` is how a frame is held: a
/// reference into a slice, or the frame itself.
///
/// At most two frames are kept: the one waiting in its slot (a later frame may fall nearer
/// to it) and the one of the last slot emitted (held over a hole).
#[derive(Debug, Clone)]
pub struct Slotter<F> {
    plan: GridPlan,
    /// The slot emitted next.
    next: usize,
    /// The frame waiting in its slot: the slot, the frame, its distance to the slot's time.
    pending: Option<(usize, F, f64)>,
    /// The frame of the last slot emitted.
    held: Option<F>,
    /// Per segment, the last slot where it was valid.
    last_valid: SegmentMap<Option<usize>>,
}

impl<F: Borrow<BodyFrame>> Slotter<F> {
    /// No frame yet, on `plan`.
    pub fn new(plan: GridPlan) -> Self {
        Self {
            plan,
            next: 0,
            pending: None,
            held: None,
            last_valid: SegmentMap::splat(None),
        }
    }

    /// Takes the next frame, whose time is `t_secs` (not earlier than the frame before; a
    /// frame with a time that is not finite or that goes back is left out, as [`on_grid`]
    /// leaves out a time it cannot place), and emits every slot before its own.
    pub fn push<E>(
        &mut self,
        t_secs: f64,
        frame: F,
        emit: &mut impl FnMut(SlotInfo, &F) -> Result<(), E>,
    ) -> Result<(), E> {
        if !t_secs.is_finite() {
            return Ok(());
        }
        let k = self.plan.slot_of(t_secs);
        let d = (t_secs - self.plan.slot_secs(k)).abs();
        match &self.pending {
            // Two frames in one slot (they came closer than a step): the nearer stays, the
            // first of two as near.
            Some((pending_k, _, best)) if *pending_k == k => {
                if d < *best {
                    self.pending = Some((k, frame, d));
                }
                return Ok(());
            }
            Some((pending_k, _, _)) if *pending_k > k => return Ok(()),
            _ if k < self.next => return Ok(()),
            _ => {}
        }
        if let Some((pending_k, pending, _)) = self.pending.take() {
            self.emit_through(pending_k, pending, emit)?;
        }
        self.pending = Some((k, frame, d));
        Ok(())
    }

    /// Emits the last frame's slot and any slot after it.
    pub fn finish<E>(
        mut self,
        emit: &mut impl FnMut(SlotInfo, &F) -> Result<(), E>,
    ) -> Result<(), E> {
        if let Some((k, frame, _)) = self.pending.take() {
            self.emit_through(k, frame, emit)?;
        }
        if let Some(held) = self.held.take() {
            while self.next < self.plan.slots {
                self.emit_one(&held, true, emit)?;
            }
        }
        Ok(())
    }

    /// Emits the holes before slot `k` (the held frame in each), then `frame` in slot `k`.
    fn emit_through<E>(
        &mut self,
        k: usize,
        frame: F,
        emit: &mut impl FnMut(SlotInfo, &F) -> Result<(), E>,
    ) -> Result<(), E> {
        // Before the first frame (in slot 0 when the plan is of these frames' times) the
        // frame itself is held, as `on_grid` holds the first frame.
        let held = self.held.take();
        while self.next < k {
            self.emit_one(held.as_ref().unwrap_or(&frame), true, emit)?;
        }
        self.emit_one(&frame, false, emit)?;
        self.held = Some(frame);
        Ok(())
    }

    /// Emits slot `next` with `frame` (held over a hole when `filled`).
    fn emit_one<E>(
        &mut self,
        frame: &F,
        filled: bool,
        emit: &mut impl FnMut(SlotInfo, &F) -> Result<(), E>,
    ) -> Result<(), E> {
        let k = self.next;
        let f = frame.borrow();
        // A refused solve holds the previous pose: nothing in it was measured.
        let valid = f.gaps.map(|_, gap| !filled && !gap && !f.refused);
        let last_valid = &mut self.last_valid;
        let dt = self.plan.dt_secs;
        let held_secs = SegmentMap::from_fn(|s| {
            if valid[s] {
                last_valid[s] = Some(k);
                0.0
            } else {
                last_valid[s].map_or(f64::INFINITY, |j| (k - j) as f64 * dt)
            }
        });
        self.next = k + 1;
        emit(
            SlotInfo {
                t_secs: self.plan.slot_secs(k),
                filled,
                valid,
                held_secs,
            },
            frame,
        )
    }
}

/// Puts `frames` on a uniform time grid (see the module docs). Frames with a non-finite time
/// are left out (they cannot be placed; their slot, if inside the take, is a hole).
///
/// Errors: [`ExportError::NoFrames`] when no frame has a finite time;
/// [`ExportError::TooManyHoles`] when the holes add up to more than [`MAX_FILL_SECS`].
pub fn on_grid<'a>(frames: &'a [BodyFrame]) -> Result<Grid<'a>, ExportError> {
    let mut timed: Vec<(f64, usize)> = frames
        .iter()
        .enumerate()
        .filter(|(_, f)| f.t_secs.is_finite())
        .map(|(i, f)| (f.t_secs, i))
        .collect();
    // Stable, and already in order for the pipeline's frames.
    timed.sort_by(|a, b| a.0.total_cmp(&b.0));
    let times: Vec<f64> = timed.iter().map(|(t, _)| *t).collect();
    let plan = GridPlan::of_sorted_times(&times)?;
    let mut slots = Vec::with_capacity(plan.slots);
    let mut collect = |info: SlotInfo, frame: &&'a BodyFrame| {
        slots.push(info.with_frame(frame));
        Ok::<(), Infallible>(())
    };
    let mut slotter = Slotter::new(plan);
    for &(t, i) in &timed {
        let Ok(()) = slotter.push(t, &frames[i], &mut collect);
    }
    let Ok(()) = slotter.finish(&mut collect);
    Ok(Grid {
        dt_secs: plan.dt_secs,
        slots,
    })
}
