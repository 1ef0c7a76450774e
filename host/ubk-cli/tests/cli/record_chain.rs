//! The command-line chain a new user runs: `ubk simulate` in one terminal, `ubk record` with a
//! live calibration against its ports, then `ubk solve` on the recording.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};

const UBK: &str = env!("CARGO_BIN_EXE_ubk");

/// Kills the simulator even when an assertion fails.
struct Simulator(Child);

impl Drop for Simulator {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// `ubk simulate` on ptys under `dir`, and the six board ports it prints.
fn start_simulator(dir: &std::path::Path) -> (Simulator, Vec<String>) {
    let mut sim = Simulator(
        Command::new(UBK)
            .args(["simulate", "--script", "a", "--perfect-link", "--dir"])
            .arg(dir.join("ports"))
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("ubk simulate starts"),
    );
    // One line per board: `PATH<TAB>segment`.
    let stdout = sim.0.stdout.take().expect("piped stdout");
    let ports: Vec<String> = BufReader::new(stdout)
        .lines()
        .take(6)
        .map_while(Result::ok)
        .filter_map(|l| l.split('\t').next().map(str::to_string))
        .collect();
    assert_eq!(ports.len(), 6);
    (sim, ports)
}

/// `ubk record` on `ports` with `args`, into `out`.
fn record(ports: &[String], args: &[&str], out: &std::path::Path) -> std::process::Output {
    let mut record = Command::new(UBK);
    record.arg("record");
    for p in ports {
        record.args(["--port", p]);
    }
    record
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .expect("ubk record runs")
}

#[test]
fn simulate_record_with_calibration_then_solve() {
    let dir = std::env::temp_dir().join(format!("ubk-record-chain-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let (sim, ports) = start_simulator(&dir);

    let out = dir.join("take.ubkrec");
    let record = record(&ports, &["--calibrate", "1", "--secs", "2"], &out);
    let log = String::from_utf8_lossy(&record.stderr);
    assert!(record.status.success(), "ubk record failed:\n{log}");
    // The subject stands still for the script's first 3 s: the pose calibration succeeds
    // and every board measures its gyro bias.
    assert!(log.contains("calibrated:"), "{log}");
    assert_eq!(log.matches("gyro bias").count(), 6, "{log}");
    assert_eq!(log.matches(": acked").count(), 6, "{log}");
    drop(sim);

    let csv = dir.join("take.csv");
    let solve = Command::new(UBK)
        .arg("solve")
        .arg(&out)
        .arg("--out")
        .arg(&csv)
        .output()
        .unwrap();
    assert!(
        solve.status.success(),
        "ubk solve failed:\n{}",
        String::from_utf8_lossy(&solve.stderr)
    );
    let rows = std::fs::read_to_string(&csv).unwrap().lines().count();
    // 2 s at 200 Hz, less the start-up of the timeline.
    assert!(rows > 300, "{rows} rows");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `ubk record --raw` keeps the boards' raw stream, and `ubk solve --refuse` fuses the
/// orientations again from it.
#[test]
fn simulate_record_raw_then_solve_refused() {
    let dir = std::env::temp_dir().join(format!("ubk-record-raw-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let (sim, ports) = start_simulator(&dir);

    let out = dir.join("raw.ubkrec");
    let record = record(&ports, &["--raw", "--secs", "3"], &out);
    assert!(
        record.status.success(),
        "ubk record failed:\n{}",
        String::from_utf8_lossy(&record.stderr)
    );
    drop(sim);

    for scale in ["none", "estimate"] {
        let csv = dir.join(format!("refused-{scale}.csv"));
        let solve = Command::new(UBK)
            .arg("solve")
            .arg(&out)
            .args(["--refuse", "--gyro-scale", scale, "--out"])
            .arg(&csv)
            .output()
            .unwrap();
        let log = String::from_utf8_lossy(&solve.stderr);
        assert!(solve.status.success(), "ubk solve --refuse failed:\n{log}");
        // Every board's raw stream is re-fused, at the rate it was recorded, with the
        // scales of the hello asked for when the recording started.
        assert_eq!(log.matches("raw samples at 200 Hz").count(), 6, "{log}");
        assert!(!log.contains("no hello recorded"), "{log}");
        let rows = std::fs::read_to_string(&csv).unwrap().lines().count();
        assert!(rows > 300, "{rows} rows");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
