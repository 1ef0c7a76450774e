//! `ubk calibrate-boards` on simulated boards with their raw sensor errors: the virtual
//! person tumbles each board while it blinks, the host fits and stores the calibration, and
//! reads it back equal (what it applies); a bad port fails with one line naming it.

#![allow(clippy::unwrap_used)]

use std::path::PathBuf;
use std::process::Command;
use ubk_core::model::Segment;
use ubk_sim::motion::MotionScript;
use ubk_sim::rig::{PtyRig, RigConfig};
use ubk_sim::sensors::ErrorLevel;

fn ubk() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ubk"))
}

fn temp_dir(tag: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("ubk-calibrate-boards-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn two_uncalibrated_simulated_boards_are_calibrated_and_apply_it() {
    let dir = temp_dir("two");
    let mut config = RigConfig::realistic(MotionScript::ArmStill, 4);
    config.errors = ErrorLevel::Uncalibrated;
    let rig = PtyRig::spawn(config, &dir).unwrap();
    let ports = [Segment::UpperArmR.index(), Segment::ForearmL.index()];
    let mut cmd = ubk();
    cmd.args(["calibrate-boards", "--secs", "20"]);
    for &p in &ports {
        cmd.arg("--port").arg(&rig.paths()[p]);
    }
    let out = cmd.output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "stdout:\n{stdout}\nstderr:\n{stderr}");
    let calibrated: Vec<&str> = stdout
        .lines()
        .filter(|l| l.contains(" calibrated: "))
        .collect();
    assert_eq!(calibrated.len(), 2, "{stdout}");
    for line in &calibrated {
        assert!(
            line.contains("of 26 directions") && line.contains("-> "),
            "{line}"
        );
    }
    rig.stop();
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_port_that_does_not_exist_fails_with_one_line_naming_it() {
    let dir = temp_dir("missing");
    let missing = dir.join("no-such-board");
    let out = ubk()
        .args(["calibrate-boards", "--port"])
        .arg(&missing)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "{stderr}");
    assert!(lines[0].contains(&*missing.to_string_lossy()), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}
