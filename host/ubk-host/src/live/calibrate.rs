//! A live calibration plan run step by step: a countdown to get into each pose, its still
//! window (failed at once, naming the sensor, when one moves too far), the two-pose
//! combination, and the functional step's elbow motion. Fed with the session clock and, per
//! solved frame, the sensors' own readings ([`super::raw_tap`]); directs the simulated
//! subject when there is one.

use super::{
    CalibrationPlan, CalibrationPoses, CalibrationReport, CalibrationState, CalibrationStep, Drift,
    SIMULATOR_SETTLE_SECS,
};
use crate::calibration::{
    CalibrationCollector, CalibrationOutcome, ElbowHeading, MAX_STILL_DRIFT_RAD,
    functional_calibration, sensor_name, two_pose_outcome, without_gaps,
};
use std::sync::Arc;
use ubk_core::model::{BodyModel, Segment, SegmentMap};
use ubk_core::types::Quat;

/// A sensor without readings for this long during a step fails the calibration, seconds.
const MISSING_FAILS_SECS: f64 = 1.0;
/// The simulated subject holds a pose this much longer than the window needs (the frames
/// come a moment after the readings), seconds.
const DIRECTION_MARGIN_SECS: f64 = 0.6;

/// A subject the calibration tells what to do: the simulator's virtual one
/// ([`super::simulator`]). A person reads the step's instructions instead, so a session of
/// real boards has none.
pub(super) trait DirectedSubject: Send + Sync {
    /// Do `step` (get into its pose, or start its motion) now, and keep at it for `secs`.
    fn perform(&self, step: CalibrationStep, secs: f64);
    /// Stop following the calibration: go back to what the subject did before it.
    fn follow_script(&self);
}

/// What a finished calibration puts in use.
pub(super) struct Applied {
    pub(super) model: BodyModel,
    pub(super) alignment: SegmentMap<Quat>,
    pub(super) report: CalibrationReport,
}

/// What a step change asks of the worker.
pub(super) enum Event {
    /// The first still window starts (the boards measure their gyro bias over it).
    FirstHold(f64),
    /// The calibration ended.
    Finished(Result<Box<Applied>, String>),
}

enum Phase {
    Countdown {
        until_secs: f64,
    },
    Hold(Box<CalibrationCollector>),
    /// The elbow motion: its first and latest frame times, and the readings.
    Motion {
        span_secs: Option<(f64, f64)>,
        frames: Vec<SegmentMap<Quat>>,
    },
}

pub(super) struct CalibrationRun {
    plan: CalibrationPlan,
    steps: Vec<CalibrationStep>,
    index: usize,
    phase: Phase,
    model: BodyModel,
    director: Option<Arc<dyn DirectedSubject>>,
    windows: Vec<CalibrationOutcome>,
    /// Frame time since when a sensor has had no readings.
    missing_since: Option<(f64, Segment)>,
}

impl CalibrationRun {
    /// Starts `plan` at session time `now_secs` with the model in use; `director` is the
    /// simulated subject's, if the source is the simulator.
    pub(super) fn new(
        plan: CalibrationPlan,
        model: BodyModel,
        now_secs: f64,
        director: Option<Arc<dyn DirectedSubject>>,
    ) -> Self {
        let mut run = Self {
            steps: plan.steps(),
            plan,
            index: 0,
            phase: Phase::Countdown {
                until_secs: now_secs,
            },
            model,
            director,
            windows: Vec::new(),
            missing_since: None,
        };
        run.start_countdown(now_secs);
        run
    }

    fn countdown_secs(&self) -> f64 {
        let c = self.plan.countdown_secs.max(0.0);
        if self.director.is_some() {
            c.max(SIMULATOR_SETTLE_SECS)
        } else {
            c
        }
    }

    fn start_countdown(&mut self, now_secs: f64) {
        let countdown = self.countdown_secs();
        self.phase = Phase::Countdown {
            until_secs: now_secs + countdown,
        };
        self.missing_since = None;
        let (Some(director), Some(step)) = (&self.director, self.steps.get(self.index)) else {
            return;
        };
        let step_secs = match step {
            CalibrationStep::Pose(_) => self.plan.hold_secs,
            CalibrationStep::Functional => self.plan.functional_secs,
        };
        director.perform(*step, countdown + step_secs + DIRECTION_MARGIN_SECS);
    }

    /// Moves on with the session clock; returns what the worker must do.
    pub(super) fn tick(&mut self, now_secs: f64) -> Option<Event> {
        let Phase::Countdown { until_secs } = self.phase else {
            return None;
        };
        if now_secs < until_secs {
            return None;
        }
        match self.steps.get(self.index).copied() {
            Some(CalibrationStep::Pose(p)) => {
                self.phase = Phase::Hold(Box::new(CalibrationCollector::new(
                    self.plan.hold_secs,
                    p.static_pose(),
                )));
                (self.index == 0).then_some(Event::FirstHold(self.plan.hold_secs))
            }
            Some(CalibrationStep::Functional) => {
                self.phase = Phase::Motion {
                    span_secs: None,
                    frames: Vec::new(),
                };
                None
            }
            None => Some(self.finish()),
        }
    }

    /// Takes one frame's readings at frame time `t_secs` (`Err`: that sensor had none).
    pub(super) fn push(
        &mut self,
        t_secs: f64,
        readings: Result<SegmentMap<Quat>, Segment>,
    ) -> Option<Event> {
        if matches!(self.phase, Phase::Countdown { .. }) {
            return None;
        }
        let readings = match readings {
            Ok(r) => {
                self.missing_since = None;
                r
            }
            Err(s) => {
                let (since, _) = *self.missing_since.get_or_insert((t_secs, s));
                if t_secs - since > MISSING_FAILS_SECS {
                    return Some(self.fail(format!(
                        "no readings from the {} sensor: is its board connected and streaming?",
                        sensor_name(s)
                    )));
                }
                return None;
            }
        };
        let step = self.steps.get(self.index).copied();
        match &mut self.phase {
            Phase::Countdown { .. } => None,
            Phase::Hold(c) => {
                c.push(t_secs, &readings);
                let (drift, segment) = c.drift_so_far();
                if drift > MAX_STILL_DRIFT_RAD {
                    let name = step.map_or("pose", CalibrationStep::name);
                    let who = segment.map_or("a", sensor_name);
                    return Some(self.fail(format!(
                        "the {who} sensor moved {:.1}° during the {name} (at most {:.0}° allowed): hold still and try again",
                        drift.to_degrees(),
                        MAX_STILL_DRIFT_RAD.to_degrees()
                    )));
                }
                if !c.done() {
                    return None;
                }
                let outcome = c.finish(&self.model);
                if !outcome.still {
                    let who = outcome.moving_segment.map_or("a", sensor_name);
                    return Some(self.fail(format!(
                        "the {who} sensor moved {:.1}° during the window (at most {:.0}° allowed): hold still and try again",
                        outcome.motion_rad.to_degrees(),
                        MAX_STILL_DRIFT_RAD.to_degrees()
                    )));
                }
                self.windows.push(outcome);
                self.next_step(t_secs)
            }
            Phase::Motion { span_secs, frames } => {
                let (start, last) = span_secs.get_or_insert((t_secs, t_secs));
                *last = t_secs;
                frames.push(readings);
                if t_secs - *start < self.plan.functional_secs {
                    return None;
                }
                self.next_step(t_secs)
            }
        }
    }

    fn next_step(&mut self, now_secs: f64) -> Option<Event> {
        self.index += 1;
        if self.index >= self.steps.len() {
            return Some(self.finish());
        }
        self.start_countdown(now_secs);
        None
    }

    fn fail(&mut self, why: String) -> Event {
        if let Some(d) = &self.director {
            d.follow_script();
        }
        self.index = self.steps.len();
        self.phase = Phase::Countdown {
            until_secs: f64::INFINITY,
        };
        Event::Finished(Err(why))
    }

    fn finish(&mut self) -> Event {
        let static_outcome = match (self.plan.poses, self.windows.as_slice()) {
            (CalibrationPoses::NThenT, [n, t]) => two_pose_outcome(&self.model, n, t),
            (_, [one]) => one.clone(),
            _ => return self.fail("internal: a pose window is missing".into()),
        };
        let Some(static_model) = static_outcome.model else {
            return self.fail(
                "the poses gave no mounts (a sensor's reading is not a rotation, or the two poses are too alike): check the boards and retry".into(),
            );
        };
        let frames = match &self.phase {
            Phase::Motion { frames, .. } => Some(frames.as_slice()),
            _ => None,
        };
        let (model, functional, functional_heading) = match frames {
            Some(f) => {
                let outcome =
                    functional_calibration(&static_model, &static_outcome, without_gaps(f));
                (outcome.model, Some(outcome.elbows), Some(outcome.heading))
            }
            None => (static_model, None, None),
        };
        let heading_rad = match functional_heading {
            Some(ElbowHeading::FromElbows { heading_rad, .. }) => heading_rad,
            _ => static_outcome.heading_rad,
        };
        let largest_drift_rad = self
            .windows
            .iter()
            .map(|w| w.motion_rad)
            .fold(0.0, f64::max);
        let report = CalibrationReport {
            mount_correction_rad: SegmentMap::from_fn(|s| {
                self.model.segment_from_sensor[s].angle_to(&model.segment_from_sensor[s])
            }),
            heading_rad,
            heading_from_trunk_sensors: static_outcome.heading_from_trunk_sensors,
            max_motion_rad_s: static_outcome.max_rate_rad_s,
            largest_drift_rad,
            still: true,
            poses: self.plan.poses,
            heading_offset_rad: static_outcome
                .alignment
                .map(|_, q| ubk_core::so3::log_quat(&q).z),
            functional,
            functional_heading,
        };
        self.index = self.steps.len();
        self.phase = Phase::Countdown {
            until_secs: f64::INFINITY,
        };
        Event::Finished(Ok(Box::new(Applied {
            model,
            alignment: static_outcome.alignment,
            report,
        })))
    }

    /// The state to publish at session time `now_secs`.
    pub(super) fn state(&self, now_secs: f64) -> CalibrationState {
        let steps = self.steps.len();
        let index = self.index.min(steps.saturating_sub(1));
        let Some(step) = self.steps.get(index).copied() else {
            return CalibrationState::Idle;
        };
        match &self.phase {
            Phase::Countdown { until_secs } => CalibrationState::Countdown {
                step,
                index,
                steps,
                left_secs: (until_secs - now_secs).clamp(0.0, 1e6),
            },
            Phase::Hold(c) => {
                let (d, s) = c.drift_so_far();
                CalibrationState::Collecting {
                    progress: c.progress(),
                    still: d <= MAX_STILL_DRIFT_RAD,
                    step,
                    index,
                    steps,
                    drift: s.map(|segment| Drift {
                        segment,
                        degrees: d.to_degrees(),
                    }),
                }
            }
            Phase::Motion { span_secs, .. } => CalibrationState::Collecting {
                progress: span_secs.map_or(0.0, |(a, b)| {
                    ((b - a) / self.plan.functional_secs.max(1e-3)).clamp(0.0, 1.0)
                }),
                still: true,
                step,
                index,
                steps,
                drift: None,
            },
        }
    }
}
