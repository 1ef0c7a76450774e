//! The calibration wizard: choose the poses (N-pose, or N-pose then T-pose) and whether the
//! functional elbow step follows, start the session's calibration plan, follow it live
//! (countdown, hold, which sensor is drifting), then show the result (which the session
//! keeps using) or why it failed.
//!
//! The session runs the plan's clock (countdowns included), so that a simulated subject can
//! follow it; the wizard only shows it.

use crate::session::{CalibrationPlan, CalibrationReport, CalibrationState, CalibrationStep};
use ubk_core::model::Side;
pub use ubk_host::calibration::sensor_name;
use ubk_host::calibration::{MAX_STILL_DRIFT_RAD, describe_elbow};
use ubk_host::live::{CalibrationPoses, DEFAULT_FUNCTIONAL_SECS, Drift};

/// The static poses offered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WizardPose {
    /// Standing, arms hanging, palms facing the thighs.
    #[default]
    NPose,
    /// The N-pose, then arms straight out to the sides: also each arm sensor's heading
    /// offset.
    NThenT,
}

impl WizardPose {
    /// Instructions for the subject.
    pub fn instructions(self) -> &'static str {
        match self {
            WizardPose::NPose => {
                "Stand upright, arms hanging, palms facing the thighs, look ahead."
            }
            WizardPose::NThenT => {
                "Stand upright, arms hanging, palms facing the thighs; then, when asked, arms straight out to the sides, palms down."
            }
        }
    }

    /// The session's poses.
    pub fn session_poses(self) -> CalibrationPoses {
        match self {
            WizardPose::NPose => CalibrationPoses::NPose,
            WizardPose::NThenT => CalibrationPoses::NThenT,
        }
    }
}

/// Where the wizard is.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum WizardStep {
    /// Not running.
    #[default]
    Idle,
    /// Asked to start this plan; the app starts it at its next tick.
    Starting(CalibrationPlan),
    /// The session runs the plan.
    Running {
        /// The session has reported this calibration's progress since it started.
        seen: bool,
        /// The session's state as last reported.
        state: Box<CalibrationState>,
    },
    /// Done: the report, and the session uses the new mounts.
    Done(Box<CalibrationReport>),
    /// Failed, with the reason; the previous mounts stay in use.
    Failed(String),
}

/// What the wizard asks the app to do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WizardAction {
    /// Call `LiveSession::calibrate_plan` with this plan.
    StartCalibration(CalibrationPlan),
}

/// The wizard.
#[derive(Debug, Clone)]
pub struct CalibWizard {
    /// The poses chosen.
    pub pose: WizardPose,
    /// The functional elbow step follows the poses.
    pub functional: bool,
    /// The current step.
    pub step: WizardStep,
    /// The last successful calibration of this session.
    pub last_report: Option<CalibrationReport>,
    /// How long a board's sensor calibration turns the board, seconds.
    pub board_motion_secs: f64,
}

impl Default for CalibWizard {
    fn default() -> Self {
        Self {
            pose: WizardPose::default(),
            functional: false,
            step: WizardStep::Idle,
            last_report: None,
            board_motion_secs: ubk_host::board_calibration::tumble_run::DEFAULT_MOTION_SECS,
        }
    }
}

impl CalibWizard {
    /// The plan the current choices make, with these times (seconds).
    pub fn plan(&self, countdown_secs: f64, hold_secs: f64) -> CalibrationPlan {
        CalibrationPlan {
            poses: self.pose.session_poses(),
            functional: self.functional,
            countdown_secs,
            hold_secs,
            functional_secs: DEFAULT_FUNCTIONAL_SECS,
        }
    }

    /// Starts `plan` (at the app's next tick).
    pub fn begin(&mut self, plan: CalibrationPlan) {
        self.step = WizardStep::Starting(plan);
    }

    /// True while starting or running (the UI then repaints on a timer).
    pub fn is_running(&self) -> bool {
        matches!(
            self.step,
            WizardStep::Starting(_) | WizardStep::Running { .. }
        )
    }

    /// Advances with the session's calibration state.
    pub fn tick(&mut self, session: &CalibrationState) -> Option<WizardAction> {
        match &mut self.step {
            WizardStep::Starting(plan) => {
                let plan = *plan;
                self.step = WizardStep::Running {
                    seen: false,
                    state: Box::new(CalibrationState::Idle),
                };
                Some(WizardAction::StartCalibration(plan))
            }
            WizardStep::Running { seen, state } => {
                match session {
                    CalibrationState::Countdown { .. } | CalibrationState::Collecting { .. } => {
                        *seen = true;
                        **state = session.clone();
                    }
                    CalibrationState::Done(report) if *seen => {
                        self.last_report = Some((**report).clone());
                        self.step = WizardStep::Done(report.clone());
                    }
                    CalibrationState::Failed(msg) if *seen => {
                        self.step = WizardStep::Failed(msg.clone());
                    }
                    _ => {}
                }
                None
            }
            _ => None,
        }
    }
}

/// What is happening, live: a headline and the subject's instructions.
pub fn live_text(state: &CalibrationState) -> Option<(String, &'static str)> {
    match state {
        CalibrationState::Countdown {
            step,
            index,
            steps,
            left_secs,
        } => Some((
            format!(
                "Step {} of {steps}: {} in {:.0} s — get ready",
                index + 1,
                step.name(),
                left_secs.ceil()
            ),
            step.instructions(),
        )),
        CalibrationState::Collecting {
            step, index, steps, ..
        } => Some((
            match step {
                CalibrationStep::Functional => format!(
                    "Step {} of {steps}: {} — keep moving",
                    index + 1,
                    step.name()
                ),
                CalibrationStep::Pose(_) => {
                    format!(
                        "Step {} of {steps}: {} — hold still",
                        index + 1,
                        step.name()
                    )
                }
            },
            step.instructions(),
        )),
        _ => None,
    }
}

/// The stillness figure while a pose is held: which sensor drifts most, against the limit.
pub fn drift_text(drift: Option<Drift>) -> String {
    let limit = MAX_STILL_DRIFT_RAD.to_degrees();
    match drift {
        Some(d) => format!(
            "largest drift so far {:.1}° ({} sensor) of {limit:.0}° allowed",
            d.degrees,
            sensor_name(d.segment)
        ),
        None => format!("measuring stillness (at most {limit:.0}° of drift allowed)…"),
    }
}

/// Where the report's heading came from, in a sentence.
pub fn heading_text(report: &CalibrationReport) -> String {
    format!(
        "Heading {:.1}°, {}",
        report.heading_rad.to_degrees(),
        report.heading_source()
    )
}

/// The functional step's lines, one per arm, if it ran.
pub fn functional_lines(report: &CalibrationReport) -> Vec<String> {
    report.functional.as_ref().map_or_else(Vec::new, |f| {
        Side::ALL
            .iter()
            .map(|side| describe_elbow(*side, &f[*side]))
            .collect()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ubk_core::model::{Segment, SegmentMap};

    fn report() -> CalibrationReport {
        CalibrationReport {
            mount_correction_rad: SegmentMap::splat(1f64.to_radians()),
            heading_rad: 45f64.to_radians(),
            heading_from_trunk_sensors: true,
            max_motion_rad_s: 1f64.to_radians(),
            largest_drift_rad: 0.5f64.to_radians(),
            still: true,
            poses: CalibrationPoses::NPose,
            heading_offset_rad: SegmentMap::splat(0.0),
            functional: None,
            functional_heading: None,
        }
    }

    fn collecting() -> CalibrationState {
        CalibrationState::Collecting {
            progress: 0.5,
            still: true,
            step: CalibrationStep::Pose(ubk_host::live::CalibrationPose::Neutral),
            index: 0,
            steps: 1,
            drift: Some(Drift {
                segment: Segment::ForearmL,
                degrees: 1.2,
            }),
        }
    }

    #[test]
    fn start_then_run_then_done() {
        let mut w = CalibWizard::default();
        let plan = w.plan(3.0, 2.0);
        w.begin(plan);
        assert_eq!(
            w.tick(&CalibrationState::Idle),
            Some(WizardAction::StartCalibration(plan))
        );
        w.tick(&collecting());
        assert!(w.is_running());
        w.tick(&CalibrationState::Done(Box::new(report())));
        assert_eq!(w.step, WizardStep::Done(Box::new(report())));
        assert_eq!(w.last_report, Some(report()));
    }

    #[test]
    fn an_old_result_is_not_taken_for_the_new_one() {
        let mut w = CalibWizard {
            last_report: Some(report()),
            ..Default::default()
        };
        w.begin(w.plan(0.0, 1.0));
        w.tick(&CalibrationState::Done(Box::new(report())));
        w.tick(&CalibrationState::Done(Box::new(report())));
        assert!(w.is_running());
        w.tick(&CalibrationState::Failed("old".into()));
        assert!(w.is_running());
    }

    #[test]
    fn the_live_text_names_the_step_and_the_drifting_sensor() {
        let (head, _) = live_text(&collecting()).unwrap();
        assert!(
            head.contains("N-pose") && head.contains("hold still"),
            "{head}"
        );
        let CalibrationState::Collecting { drift, .. } = collecting() else {
            unreachable!()
        };
        assert!(drift_text(drift).contains("left forearm sensor"));
        assert!(heading_text(&report()).contains("pelvis and torso sensors"));
    }

    #[test]
    fn the_plan_follows_the_choices() {
        let w = CalibWizard {
            pose: WizardPose::NThenT,
            functional: true,
            ..Default::default()
        };
        let plan = w.plan(3.0, 2.0);
        assert_eq!(plan.poses, CalibrationPoses::NThenT);
        assert_eq!(plan.steps().len(), 3);
    }
}
