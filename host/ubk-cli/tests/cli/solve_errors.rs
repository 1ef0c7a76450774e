//! `ubk solve` on bad input: it exits 1, prints one line `ubk: ...` naming the file at
//! fault, and writes no output file. Recordings come from the simulator (no hardware).

use crate::support;
use std::path::Path;
use std::process::Output;
use std::sync::OnceLock;
use support::{solve_output as solve, workdir};
use ubk_core::model::Segment;
use ubk_host::capture::Capture;
use ubk_sim::motion::MotionScript;
use ubk_sim::rig::{OfflineRun, RigConfig};

/// Seconds simulated: the scripts stand still for 3 s, then move.
const TAKE_SECS: f64 = 7.0;

/// One simulated capture shared by the tests (simulating is the slow part).
fn simulated() -> &'static Capture {
    static CAPTURE: OnceLock<Capture> = OnceLock::new();
    CAPTURE.get_or_init(|| {
        let config = RigConfig::realistic(MotionScript::ForearmRaise, 11);
        let run = OfflineRun::generate(&config, Some(TAKE_SECS)).expect("simulated run");
        Capture::from_simulation(&run)
    })
}

fn write_capture(capture: &Capture, path: &Path) {
    capture.write(path).expect("write recording");
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// Asserts that `ubk` refused: exit 1, one stderr line `ubk: ...` naming `file` and
/// containing `words`, no `out` written. Returns the line.
fn assert_refused(result: &Output, file: &Path, out: &Path, words: &str) -> String {
    let stderr = text(&result.stderr);
    assert_eq!(result.status.code(), Some(1), "stderr: {stderr}");
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "stderr is not one line: {stderr}");
    let line = lines[0];
    assert!(line.starts_with("ubk: "), "{line}");
    assert!(
        line.contains(&file.display().to_string()),
        "does not name {}: {line}",
        file.display()
    );
    assert!(line.contains(words), "does not say {words:?}: {line}");
    assert!(!out.exists(), "{} was written", out.display());
    line.to_string()
}

/// An `.sto` with the default columns, `endheader` on line 2, the column line on line 3
/// and `rows` from line 4 on.
fn sto(rows: &[String]) -> String {
    let columns: Vec<&str> = Segment::ALL
        .iter()
        .map(|s| ubk_host::sto::default_sto_column(*s))
        .collect();
    let mut text = format!(
        "DataType=Quaternion\nendheader\ntime\t{}\n",
        columns.join("\t")
    );
    for r in rows {
        text.push_str(r);
        text.push('\n');
    }
    text
}

/// A row at `t` with `pelvis` in the pelvis column and the identity elsewhere.
fn row(t: &str, pelvis: &str) -> String {
    format!("{t}\t{pelvis}{}", "\t1,0,0,0".repeat(Segment::COUNT - 1))
}

/// A still `.sto` of 2 s at 100 Hz.
fn good_rows() -> Vec<String> {
    (0..200)
        .map(|i| row(&format!("{:.2}", i as f64 * 0.01), "1,0,0,0"))
        .collect()
}

#[test]
fn a_good_sto_solves_and_writes_its_output() {
    let dir = workdir("good_sto");
    let (input, out) = (dir.join("take.sto"), dir.join("out.csv"));
    std::fs::write(&input, sto(&good_rows())).expect("write sto");
    let result = solve(&input, &out, &["--calibrate", "0.2,1.0"]);
    assert!(result.status.success(), "{}", text(&result.stderr));
    assert!(out.exists());
    assert!(text(&result.stdout).contains("200 frames (0 with gaps)"));
}

#[test]
fn each_bad_sto_is_refused_with_its_line() {
    let dir = workdir("bad_sto");
    let mut backwards = good_rows();
    backwards[5] = row("0.01", "1,0,0,0");
    let mut bad_number = good_rows();
    bad_number[2] = row("0.02", "0.5,abc,0.5,0.5,0.5");
    let mut fields = good_rows();
    fields[3].push_str("\t1,0,0,0");
    let mut nan = good_rows();
    nan[4] = row("0.04", "1,NaN,0,0");
    let mut inf_time = good_rows();
    inf_time[4] = row("inf", "1,0,0,0");
    let mut zero = good_rows();
    zero[6] = row("0.06", "0,0,0,0");
    let cases = [
        ("bad_number", bad_number, "line 6: pelvis_imu cell"),
        ("backwards", backwards, "line 9: time 0.01 s is not after"),
        ("no_rows", vec![], "line 3: no data rows"),
        ("fields", fields, "line 7: 8 tab-separated fields"),
        ("nan", nan, "line 8: pelvis_imu cell \"1,NaN,0,0\""),
        ("inf_time", inf_time, "line 8: time \"inf\""),
        (
            "zero",
            zero,
            "line 10: pelvis_imu quaternion \"0,0,0,0\" has (near) zero norm",
        ),
    ];
    for (name, rows, words) in cases {
        let input = dir.join(format!("{name}.sto"));
        let out = dir.join(format!("{name}.csv"));
        std::fs::write(&input, sto(&rows)).expect("write sto");
        assert_refused(&solve(&input, &out, &[]), &input, &out, words);
    }
}

#[test]
fn a_calibration_window_outside_an_sto_is_refused_with_its_span() {
    let dir = workdir("sto_window");
    let (input, out) = (dir.join("take.sto"), dir.join("out.csv"));
    std::fs::write(&input, sto(&good_rows())).expect("write sto");
    let result = solve(&input, &out, &["--calibrate", "30,32"]);
    assert_refused(
        &result,
        &input,
        &out,
        "calibration window 30.0–32.0 s lies outside the take (0.00–1.99 s)",
    );
}

#[test]
fn a_good_recording_solves_and_writes_its_output() {
    let dir = workdir("good_recording");
    let (input, out) = (dir.join("take.ubkrec"), dir.join("out.csv"));
    write_capture(simulated(), &input);
    let result = solve(&input, &out, &["--calibrate", "0.5,2.5"]);
    let stderr = text(&result.stderr);
    assert!(result.status.success(), "{stderr}");
    assert!(out.exists());
    assert!(stderr.contains("calibration: ok"), "{stderr}");
    assert!(text(&result.stdout).contains(" frames ("));
}

#[test]
fn a_calibration_window_outside_a_recording_is_refused_with_its_span() {
    let dir = workdir("recording_window");
    let (input, out) = (dir.join("take.ubkrec"), dir.join("out.csv"));
    write_capture(simulated(), &input);
    let result = solve(&input, &out, &["--calibrate", "30,32"]);
    assert_refused(
        &result,
        &input,
        &out,
        "calibration window 30.0–32.0 s lies outside the take (0.",
    );
}

#[test]
fn a_calibration_over_motion_is_refused_not_solved_uncalibrated() {
    let dir = workdir("rejected_calibration");
    let (input, out) = (dir.join("take.ubkrec"), dir.join("out.csv"));
    write_capture(simulated(), &input);
    let result = solve(&input, &out, &["--calibrate", "3.5,6.5"]);
    let line = assert_refused(
        &result,
        &input,
        &out,
        "calibration window 3.5–6.5 s rejected: the subject moved (",
    );
    // It names the sensor that moved most and how much.
    assert!(
        line.contains("turned ") && line.contains("° within the window"),
        "{line}"
    );
    assert!(line.contains("--allow-motion"), "{line}");
    assert!(line.contains("or solve without --calibrate"), "{line}");
}

#[test]
fn a_recording_that_solves_to_no_frames_is_refused() {
    let dir = workdir("no_frames");
    let (input, out) = (dir.join("take.ubkrec"), dir.join("out.csv"));
    // Only each board's first frame, its hello: nothing to solve a body frame from.
    let mut capture = simulated().clone();
    let mut seen = [false; Segment::COUNT];
    capture
        .chunks
        .retain(|c| !std::mem::replace(&mut seen[c.port], true));
    assert_eq!(capture.chunks.len(), Segment::COUNT);
    write_capture(&capture, &input);
    assert_refused(&solve(&input, &out, &[]), &input, &out, "no frames");
}

#[test]
fn a_segment_without_data_is_refused_unless_allowed() {
    let dir = workdir("missing_segment");
    let (input, out) = (dir.join("take.ubkrec"), dir.join("out.csv"));
    // The upper_arm_l board never streams, not even its hello (the simulator's board `i`
    // is on `Segment::ALL[i]`).
    let port = Segment::UpperArmL.index();
    let mut capture = simulated().clone();
    capture.chunks.retain(|c| c.port != port);
    write_capture(&capture, &input);
    let line = assert_refused(
        &solve(&input, &out, &[]),
        &input,
        &out,
        "no data for upper_arm_l (its board never streamed or never identified itself); \
         pass --allow-missing to solve the rest",
    );
    for s in Segment::ALL.iter().filter(|s| **s != Segment::UpperArmL) {
        assert!(!line.contains(s.name()), "{line}");
    }

    let result = solve(&input, &out, &["--allow-missing"]);
    let stderr = text(&result.stderr);
    assert!(result.status.success(), "{stderr}");
    assert!(out.exists());
    let warnings: Vec<&str> = stderr
        .lines()
        .filter(|l| l.contains("no data for"))
        .collect();
    assert_eq!(warnings.len(), 1, "{stderr}");
    assert!(warnings[0].starts_with("warning: "), "{stderr}");
    assert!(warnings[0].contains("upper_arm_l"), "{stderr}");
    let stdout = text(&result.stdout);
    assert!(stdout.contains("gaps per segment: "), "{stdout}");
    assert!(stdout.contains("upper_arm_l "), "{stdout}");
}

#[test]
fn a_missing_recording_is_refused_naming_it() {
    let dir = workdir("missing_recording");
    let (input, out) = (dir.join("nowhere.ubkrec"), dir.join("out.csv"));
    assert_refused(&solve(&input, &out, &[]), &input, &out, "");
}

#[test]
fn a_bad_model_file_is_refused_naming_it_and_its_line() {
    let dir = workdir("bad_model");
    let (input, out, model) = (
        dir.join("take.sto"),
        dir.join("out.csv"),
        dir.join("model.toml"),
    );
    std::fs::write(&input, sto(&good_rows())).expect("write sto");
    std::fs::write(&model, "height_m = 1.7\nupper_arm = [1, 2\n").expect("write model");
    let model_arg = model.display().to_string();
    let result = solve(&input, &out, &["--model", &model_arg]);
    assert_refused(&result, &model, &out, ": line 2: ");
}

#[test]
fn an_unwritable_output_is_refused_naming_it() {
    let dir = workdir("unwritable_output");
    let (input, out) = (
        dir.join("take.sto"),
        dir.join("no_such_dir").join("out.csv"),
    );
    std::fs::write(&input, sto(&good_rows())).expect("write sto");
    assert_refused(&solve(&input, &out, &[]), &out, &out, "");
}

#[test]
fn a_segment_with_data_in_under_half_the_frames_is_warned_about() {
    let dir = workdir("sparse_segment");
    let (input, out) = (dir.join("take.ubkrec"), dir.join("out.csv"));
    // The torso board goes silent after 2 s of the 7 s take.
    let port = Segment::Torso.index();
    let mut capture = simulated().clone();
    capture
        .chunks
        .retain(|c| c.port != port || c.arrival_secs < 2.0);
    write_capture(&capture, &input);
    let result = solve(&input, &out, &[]);
    let stderr = text(&result.stderr);
    assert!(result.status.success(), "{stderr}");
    assert!(out.exists());
    let warnings: Vec<&str> = stderr
        .lines()
        .filter(|l| l.starts_with("warning: "))
        .collect();
    assert_eq!(warnings.len(), 1, "{stderr}");
    assert!(warnings[0].contains("torso has data in only "), "{stderr}");
    assert!(text(&result.stdout).contains("torso "));
}

#[test]
fn an_output_of_unknown_format_is_refused_before_solving() {
    let dir = workdir("unknown_format");
    let (input, out) = (dir.join("take.sto"), dir.join("out.txt"));
    std::fs::write(&input, sto(&good_rows())).expect("write sto");
    assert_refused(
        &solve(&input, &out, &[]),
        &out,
        &out,
        "use .csv, .mot, _joints.mot, .sto or .bvh",
    );
}

#[test]
fn a_usage_error_is_one_line_and_exit_code_2() {
    for args in [&["solve"][..], &["solve", "x.sto", "--bogus"], &["bogus"]] {
        let result = support::ubk().args(args).output().expect("run ubk");
        let stderr = text(&result.stderr);
        assert_eq!(result.status.code(), Some(2), "{args:?}: {stderr}");
        assert_eq!(stderr.lines().count(), 1, "{args:?}: {stderr}");
        assert!(stderr.starts_with("ubk: "), "{args:?}: {stderr}");
        assert!(stderr.contains("--help"), "{args:?}: {stderr}");
    }
    // Help is still help: on stdout, whole, exit code 0.
    let help = support::ubk()
        .args(["solve", "--help"])
        .output()
        .expect("run ubk");
    assert!(help.status.success());
    assert!(text(&help.stdout).lines().count() > 10);
}

/// `ubk solve INPUT --out OUT EXTRA…` with writes limited to `limit_bytes` a file: a write
/// past it fails (EFBIG), as on a full disk.
fn solve_on_a_full_disk(input: &Path, out: &Path, extra: &[&str], limit_bytes: u64) -> Output {
    use std::os::unix::process::CommandExt;
    let mut cmd = support::ubk();
    cmd.arg("solve")
        .arg(input)
        .arg("--out")
        .arg(out)
        .args(extra);
    // SAFETY: between fork and exec the closure only makes two system calls (setrlimit,
    // sigaction), both async-signal-safe; it allocates nothing.
    unsafe {
        cmd.pre_exec(move || {
            nix::sys::resource::setrlimit(
                nix::sys::resource::Resource::RLIMIT_FSIZE,
                limit_bytes,
                limit_bytes,
            )?;
            // The write fails with EFBIG instead of the process being killed by SIGXFSZ.
            nix::sys::signal::signal(
                nix::sys::signal::Signal::SIGXFSZ,
                nix::sys::signal::SigHandler::SigIgn,
            )?;
            Ok(())
        });
    }
    cmd.output().expect("run ubk")
}

#[test]
fn an_export_that_fails_on_a_full_disk_keeps_the_old_output_and_says_so_once() {
    let dir = workdir("full_disk_sto");
    let input = dir.join("take.sto");
    // 2,000 rows: a CSV of about 1.5 MB, past the 200 kB limit.
    let rows: Vec<String> = (0..2000)
        .map(|i| row(&format!("{:.2}", i as f64 * 0.01), "1,0,0,0"))
        .collect();
    std::fs::write(&input, sto(&rows)).expect("write sto");
    // The smoothed default (the whole take, then the export) and `--per-frame` (each frame
    // exported as it is solved).
    for extra in [&[][..], &["--per-frame"][..]] {
        let out = dir.join("take.csv");
        std::fs::write(&out, "the last good export\n").expect("write the old output");
        let result = solve_on_a_full_disk(&input, &out, extra, 200_000);
        let stderr = text(&result.stderr);
        assert_eq!(result.status.code(), Some(1), "{extra:?}: {stderr}");
        let lines: Vec<&str> = stderr.lines().collect();
        assert_eq!(
            lines.len(),
            1,
            "{extra:?}: stderr is not one line: {stderr}"
        );
        let named = lines[0].matches(&out.display().to_string()).count();
        assert_eq!(
            named, 1,
            "{extra:?}: the file is not named once: {}",
            lines[0]
        );
        assert_eq!(
            std::fs::read_to_string(&out).ok().as_deref(),
            Some("the last good export\n"),
            "{extra:?}: the old output was not kept"
        );
        let left: Vec<String> = std::fs::read_dir(&dir)
            .expect("list")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".tmp"))
            .collect();
        assert!(left.is_empty(), "{extra:?}: temporary files left: {left:?}");
    }
}
