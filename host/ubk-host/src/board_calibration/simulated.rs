//! The board-calibration procedure on virtual boards, in simulated time.
//!
//! The same [`TumbleRun`] that `ubk calibrate-boards` drives over a serial port, driven
//! here over a [`VirtualBoard`]'s link: the virtual person tumbles the board while its node
//! says a calibration motion is in progress. `ubk eval paper` calibrates its boards this way
//! by default, as the README tells users to calibrate theirs.

use super::tumble_run::{DEFAULT_MOTION_SECS, Phase, TumbleReport, TumbleRun};
use ubk_core::model::Segment;
use ubk_proto::Decoder;
use ubk_proto::calibration::SensorCalibration;
use ubk_sim::board::{SENSOR_PERIOD_SECS, VirtualBoard};
use ubk_sim::rig::{Rig, RigConfig};
use ubk_sim::subject::ImuTruth;

/// Longest simulated time a run may take, seconds (the motion, the commands' answers and
/// their retries).
const MAX_RUN_SECS: f64 = DEFAULT_MOTION_SECS + 30.0;

/// Runs the procedure on `board`, which otherwise feels `at_rest` (its segment, still),
/// from simulation time `start_secs`. Returns the report, or the run's reason for failing.
pub fn calibrate_virtual_board(
    board: &mut VirtualBoard,
    at_rest: &ImuTruth,
    start_secs: f64,
) -> Result<TumbleReport, String> {
    let mut run = TumbleRun::new(DEFAULT_MOTION_SECS);
    let mut decoder = Decoder::new();
    let mut arrived = Vec::new();
    let mut tick = 0_u64;
    loop {
        let now_secs = start_secs + tick as f64 * SENSOR_PERIOD_SECS;
        for frame in run.poll(now_secs) {
            board.receive(&frame, now_secs);
        }
        board.tick(at_rest, now_secs);
        board.take_due(now_secs, &mut arrived);
        for chunk in arrived.drain(..) {
            let mut bytes = chunk.bytes.as_slice();
            while !bytes.is_empty() {
                if let Some(Ok(message)) = decoder.feed(&mut bytes) {
                    run.on_message(&message, now_secs);
                }
            }
        }
        match run.phase() {
            Phase::Done(report) => return Ok((**report).clone()),
            Phase::Failed(reason) => return Err(reason.clone()),
            _ => {}
        }
        if now_secs - start_secs > MAX_RUN_SECS {
            return Err(format!(
                "the run did not finish within {MAX_RUN_SECS} s of simulated time"
            ));
        }
        tick += 1;
    }
}

/// Calibrates the six boards `config` builds, each on its own (the subject standing still),
/// and returns what each stores, in [`Segment::ALL`] order, ready for
/// [`RigConfig::board_calibrations`]: the boards of a rig built from `config` with them are
/// the same units (same seeds), calibrated.
pub fn calibrate_rig_boards(config: &RigConfig) -> Result<Vec<Option<SensorCalibration>>, String> {
    let mut config = config.clone();
    config.board_calibrations.clear();
    config.autostart = false;
    let mut rig = Rig::new(&config).ok_or("the rig's body height is out of range")?;
    let truth = rig.subject.truth_at(0.0);
    let mut out = Vec::new();
    for (board, segment) in rig.boards.iter_mut().zip(Segment::ALL) {
        let report = calibrate_virtual_board(board, &truth.imu[segment], 0.0)
            .map_err(|e| format!("{}: {e}", segment.name()))?;
        out.push(Some(report.written));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ubk_proto::CalibrationParts;
    use ubk_sim::motion::MotionScript;
    use ubk_sim::sensors::ErrorLevel;

    fn uncalibrated(seed: u64) -> RigConfig {
        let mut config = RigConfig::realistic(MotionScript::ArmStill, seed);
        config.errors = ErrorLevel::Uncalibrated;
        config
    }

    #[test]
    fn every_virtual_board_is_calibrated_and_keeps_it_across_a_power_cycle() {
        let config = uncalibrated(3);
        let calibrations = calibrate_rig_boards(&config).expect("all six calibrated");
        assert_eq!(calibrations.len(), 6);
        for cal in calibrations.iter().flatten() {
            assert!(
                cal.parts
                    .contains(CalibrationParts::MAG | CalibrationParts::ACCEL)
            );
        }
        // A rig built with them boots the same units applying them.
        let mut with = config.clone();
        with.board_calibrations = calibrations.clone();
        let rig = Rig::new(&with).expect("rig");
        for (board, cal) in rig.boards.iter().zip(&calibrations) {
            assert_eq!(Some(*board.node().calibration()), *cal);
            assert!(
                board
                    .hello()
                    .sensors
                    .calibrated()
                    .contains(CalibrationParts::MAG)
            );
        }
    }

    #[test]
    fn the_fitted_iron_matches_the_boards_true_iron() {
        let config = uncalibrated(5);
        let mut rig = Rig::new(&config).expect("rig");
        let truth = rig.subject.truth_at(0.0);
        let board = &mut rig.boards[2];
        let report = calibrate_virtual_board(board, &truth.imu[Segment::UpperArmR], 0.0)
            .expect("calibrated");
        let q = report.fit.mag.quality;
        assert!(q.residual_pct < 1.0, "{q:?}");
        assert!(
            q.norm_spread_after_pct < 0.5 * q.norm_spread_before_pct,
            "{q:?}"
        );
        // The fitted hard iron is the board's true one (counts).
        let iron = board.mag_iron_errors();
        let residual = board.sensor_errors()[2];
        let centre_gauss = residual.apply(iron.apply(nalgebra::Vector3::zeros()));
        let true_offset_counts = centre_gauss * ubk_sim::sensors::Hmc5843::COUNTS_PER_GAUSS;
        let err = (report.fit.mag.offset_counts - true_offset_counts).norm();
        assert!(err < 3.0, "hard iron off by {err:.2} counts");
    }
}
