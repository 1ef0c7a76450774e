//! The simulator as a session's source (the `simulator` feature): six virtual boards on
//! ptys, read through the same serial path as real boards, and their virtual subject,
//! which takes the poses a calibration asks for ([`DirectedSubject`]).

use super::calibrate::DirectedSubject;
use super::source::{Opened, names, spawn_serial};
use super::{CalibrationStep, LiveError, SIMULATOR_SETTLE_SECS};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use ubk_core::model::{BodyModel, Segment};
use ubk_proto::Streams;
use ubk_sim::motion::{DIRECTION_BLEND_SECS, Direction, MotionScript};
use ubk_sim::rig::{PtyRig, RigConfig, RigDirector};

/// The virtual boards' baud rate (ptys ignore it; it only has to be valid).
const SIMULATOR_BAUD: u32 = 115_200;

// The countdown a directed subject gets must cover its blend into the pose, or its first
// still window would catch it still moving.
const _: () = assert!(SIMULATOR_SETTLE_SECS > DIRECTION_BLEND_SECS);

/// Numbers each session's folder of pty links (several sessions may run in one process).
static SESSION_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Starts the virtual boards (`script` and `seed` as in [`super::SourceConfig::Simulator`])
/// and a reader thread per board, into `threads`.
pub(super) fn open(
    script: MotionScript,
    seed: u64,
    model: BodyModel,
    streams: Streams,
    stop: &Arc<AtomicBool>,
    threads: &mut Vec<JoinHandle<()>>,
) -> Result<Opened, LiveError> {
    // The virtual subject wears its boards in the simulator's nominal placement (the
    // pelvis board on the sacrum facing backward, the arm boards on the lateral side).
    // Start from that placement, as a user who strapped real boards by the instructions
    // starts from theirs; the static-pose calibration then measures the mounting errors.
    let nominal = ubk_sim::subject::nominal_placements(&model);
    let model = model.with_mounts(nominal.map(|_, p| p.segment_from_sensor));
    let dir = std::env::temp_dir().join(format!(
        "ubk-sim-{}-{}",
        std::process::id(),
        SESSION_COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let rig = match PtyRig::spawn(RigConfig::realistic(script, seed), &dir) {
        Ok(r) => r,
        Err(e) => {
            let _ = std::fs::remove_dir_all(&dir);
            return Err(e.into());
        }
    };
    let sim_paths = rig.paths().to_vec();
    let ports: Vec<_> = sim_paths
        .iter()
        .zip(Segment::ALL)
        .map(|(p, s)| (p.clone(), Some(s)))
        .collect();
    let first_reader = threads.len();
    let mut commands = Vec::new();
    let feed = match spawn_serial(
        &ports,
        SIMULATOR_BAUD,
        streams,
        stop,
        threads,
        &mut commands,
    ) {
        Ok(feed) => feed,
        Err(e) => {
            drop(rig);
            let _ = std::fs::remove_dir_all(&dir);
            return Err(e);
        }
    };
    let readers: Vec<JoinHandle<()>> = threads.drain(first_reader..).collect();
    threads.push(remove_dir_after(readers, dir)?);
    let director: Arc<dyn DirectedSubject> = Arc::new(Subject(rig.director()));
    Ok(Opened {
        feed,
        ports: names(&ports),
        commands,
        model,
        initial_model: model,
        rig: Some(Box::new(rig)),
        director: Some(director),
        sim_paths,
    })
}

/// A thread that waits for the simulator's readers (they end when the session stops) and
/// then removes the rig's temporary folder of links, which would otherwise stay behind.
fn remove_dir_after(
    readers: Vec<JoinHandle<()>>,
    dir: PathBuf,
) -> Result<JoinHandle<()>, LiveError> {
    Ok(std::thread::Builder::new()
        .name("ubk-sim-cleanup".into())
        .spawn(move || {
            for r in readers {
                let _ = r.join();
            }
            let _ = std::fs::remove_dir_all(&dir);
        })?)
}

/// The virtual subject of a [`PtyRig`], directed from the pipeline thread.
struct Subject(RigDirector);

impl DirectedSubject for Subject {
    fn perform(&self, step: CalibrationStep, secs: f64) {
        self.0.direct(direction(step, secs));
    }

    fn follow_script(&self) {
        self.0.direct(Direction::Script);
    }
}

/// What the virtual subject is told to do for `step`, for `secs` from now.
fn direction(step: CalibrationStep, secs: f64) -> Direction {
    match step {
        CalibrationStep::Pose(p) => Direction::HoldPose {
            pose: p.static_pose(),
            secs,
        },
        CalibrationStep::Functional => Direction::ElbowMotion { secs },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::live::CalibrationPose;
    use ubk_core::calib::StaticPose;

    #[test]
    fn each_calibration_step_directs_the_subject_to_do_it() {
        assert_eq!(
            direction(CalibrationStep::Pose(CalibrationPose::TPose), 4.5),
            Direction::HoldPose {
                pose: StaticPose::TPose,
                secs: 4.5
            }
        );
        assert_eq!(
            direction(CalibrationStep::Pose(CalibrationPose::Neutral), 2.0),
            Direction::HoldPose {
                pose: StaticPose::NPose,
                secs: 2.0
            }
        );
        assert_eq!(
            direction(CalibrationStep::Functional, 11.0),
            Direction::ElbowMotion { secs: 11.0 }
        );
    }
}
