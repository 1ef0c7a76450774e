//! The calibration wizard's steps: choose a pose, count down, hold still while the session
//! collects its static window, then show the result (which the session keeps using).

use crate::session::{CalibrationPose, CalibrationReport, CalibrationState};

/// The pose the subject is asked to hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WizardPose {
    /// Standing, arms hanging, palms facing the thighs.
    #[default]
    NPose,
    /// Standing, arms straight out to the sides.
    TPose,
}

impl WizardPose {
    /// Instructions for the subject.
    pub fn instructions(self) -> &'static str {
        match self {
            WizardPose::NPose => {
                "Stand upright, arms hanging, palms facing the thighs, look ahead."
            }
            WizardPose::TPose => "Stand upright, arms straight out to the sides, palms down.",
        }
    }

    /// The session's pose (the pipeline calibrates from either).
    pub fn session_pose(self) -> CalibrationPose {
        match self {
            WizardPose::NPose => CalibrationPose::Neutral,
            WizardPose::TPose => CalibrationPose::TPose,
        }
    }
}

/// Where the wizard is.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum WizardStep {
    /// Not running.
    #[default]
    Idle,
    /// Counting down; the hold starts at `until_secs` (UI clock).
    Countdown {
        /// When the hold starts.
        until_secs: f64,
    },
    /// The session is collecting the static window.
    Holding {
        /// The session has reported collecting since the hold started.
        seen_collecting: bool,
        /// Progress 0–1 as last reported.
        progress: f64,
        /// Still so far, as last reported.
        still: bool,
    },
    /// Done: the report, and the session uses the new mounts.
    Done(CalibrationReport),
    /// Failed, with the reason; the previous mounts stay in use.
    Failed(String),
}

/// What the wizard asks the app to do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WizardAction {
    /// Call `LiveSession::calibrate` with this pose and hold time.
    StartCalibration(CalibrationPose),
}

/// The wizard.
#[derive(Debug, Clone, Default)]
pub struct CalibWizard {
    /// The pose chosen.
    pub pose: WizardPose,
    /// The current step.
    pub step: WizardStep,
    /// The last successful calibration of this session.
    pub last_report: Option<CalibrationReport>,
}

impl CalibWizard {
    /// Starts the countdown at UI time `now_secs`.
    pub fn begin(&mut self, now_secs: f64, countdown_secs: f64) {
        self.step = WizardStep::Countdown {
            until_secs: now_secs + countdown_secs.max(0.0),
        };
    }

    /// Cancels a running wizard.
    pub fn cancel(&mut self) {
        self.step = WizardStep::Idle;
    }

    /// True while counting down or holding (the UI then repaints on a timer).
    pub fn is_running(&self) -> bool {
        matches!(
            self.step,
            WizardStep::Countdown { .. } | WizardStep::Holding { .. }
        )
    }

    /// Seconds left in the countdown.
    pub fn countdown_left(&self, now_secs: f64) -> Option<f64> {
        match self.step {
            WizardStep::Countdown { until_secs } => Some((until_secs - now_secs).max(0.0)),
            _ => None,
        }
    }

    /// Advances with the UI clock and the session's calibration state.
    pub fn tick(&mut self, now_secs: f64, session: &CalibrationState) -> Option<WizardAction> {
        match &mut self.step {
            WizardStep::Countdown { until_secs } if now_secs >= *until_secs => {
                self.step = WizardStep::Holding {
                    seen_collecting: false,
                    progress: 0.0,
                    still: true,
                };
                Some(WizardAction::StartCalibration(self.pose.session_pose()))
            }
            WizardStep::Holding {
                seen_collecting,
                progress,
                still,
            } => {
                match session {
                    CalibrationState::Collecting {
                        progress: p,
                        still: s,
                    } => {
                        *seen_collecting = true;
                        *progress = *p;
                        *still = *s;
                    }
                    CalibrationState::Done(report)
                        if *seen_collecting || self.last_report.as_ref() != Some(report) =>
                    {
                        if report.still {
                            self.last_report = Some(report.clone());
                            self.step = WizardStep::Done(report.clone());
                        } else {
                            self.step = WizardStep::Failed(format!(
                                "the subject moved ({:.0}°/s): hold still and try again",
                                report.max_motion_deg_s
                            ));
                        }
                    }
                    CalibrationState::Failed(msg) if *seen_collecting => {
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

#[cfg(test)]
mod tests {
    use super::*;
    use ubk_core::model::SegmentMap;

    fn report(still: bool) -> CalibrationReport {
        CalibrationReport {
            mount_correction_deg: SegmentMap::splat(1.0),
            heading_deg: 45.0,
            max_motion_deg_s: if still { 1.0 } else { 60.0 },
            still,
        }
    }

    #[test]
    fn countdown_then_hold_then_done() {
        let mut w = CalibWizard::default();
        w.begin(10.0, 3.0);
        assert_eq!(w.tick(11.0, &CalibrationState::Idle), None);
        assert!((w.countdown_left(11.0).unwrap() - 2.0).abs() < 1e-9);
        assert_eq!(
            w.tick(13.0, &CalibrationState::Idle),
            Some(WizardAction::StartCalibration(CalibrationPose::Neutral))
        );
        w.tick(
            13.5,
            &CalibrationState::Collecting {
                progress: 0.5,
                still: true,
            },
        );
        assert!(w.is_running());
        w.tick(15.0, &CalibrationState::Done(report(true)));
        assert_eq!(w.step, WizardStep::Done(report(true)));
        assert_eq!(w.last_report, Some(report(true)));
    }

    #[test]
    fn moving_fails_and_t_pose_asks_for_the_t_pose() {
        let mut w = CalibWizard::default();
        w.begin(0.0, 0.0);
        w.tick(0.0, &CalibrationState::Idle);
        w.tick(
            0.1,
            &CalibrationState::Collecting {
                progress: 0.1,
                still: false,
            },
        );
        w.tick(2.0, &CalibrationState::Done(report(false)));
        assert!(matches!(w.step, WizardStep::Failed(_)));
        assert_eq!(w.last_report, None);
        w.pose = WizardPose::TPose;
        w.begin(0.0, 0.0);
        assert_eq!(
            w.tick(0.0, &CalibrationState::Idle),
            Some(WizardAction::StartCalibration(CalibrationPose::TPose))
        );
    }

    #[test]
    fn an_old_result_is_not_taken_for_the_new_one() {
        let mut w = CalibWizard {
            last_report: Some(report(true)),
            ..Default::default()
        };
        w.begin(0.0, 0.0);
        w.tick(0.0, &CalibrationState::Done(report(true)));
        w.tick(0.1, &CalibrationState::Done(report(true)));
        assert!(w.is_running());
    }
}
