//! Accuracy floor of the orientation filter on the real BROAD trials.
//!
//! Reads `<repo>/../shared/data/broad` (never copied into the repository; `UBK_SHARED_DIR`
//! points to the shared folder elsewhere) and checks that the default filter, with the magnetometer lag and the
//! gyro scale measured from the trials' IMU readings as `ubk eval fusion` does, keeps the
//! mean errors below the targets, which leave margin to the figures that command
//! prints (9D total 1.97°, 6D inclination 0.66° when written): 2.30° for the total and
//! 0.70° for the 6D inclination (VQF: 2.58° and 0.77°).
//!
//! A clone without the shared folder still passes `cargo test --workspace`: the floor test
//! then prints one line saying it was skipped and why. `UBK_REQUIRE_SHARED=1` (set by
//! `scripts/test-all.sh`, so CI always scores the trials) turns that skip into a failure.

use std::ffi::OsStr;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

use ubk_core::fusion::FusionConfig;
use ubk_eval::broad;

/// Mean 9D total error must stay below this (degrees).
const FLOOR_TOTAL_DEG_9D: f64 = 2.30;
/// Mean 6D inclination error must stay below this (degrees).
const FLOOR_INCLINATION_DEG_6D: f64 = 0.70;

/// Set to `1` to make a missing shared folder fail the test instead of skipping it.
const REQUIRE_SHARED_ENV: &str = "UBK_REQUIRE_SHARED";

/// The floor test's name, for its skip line and for running it alone in a child process.
const FLOOR_TEST: &str = "default_filter_beats_floor_on_broad";

fn shared_dir() -> PathBuf {
    let repo_root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    ubk_eval::shared_dir(&repo_root)
}

/// What to do when `shared` is not a folder, given `UBK_REQUIRE_SHARED`: `Ok(None)` when it
/// is there, `Ok(Some(line))` to print and skip, `Err(line)` to fail with.
fn shared_gate(shared: &Path, require: Option<&OsStr>) -> Result<Option<String>, String> {
    if shared.is_dir() {
        return Ok(None);
    }
    let why = format!(
        "broad_floor::{FLOOR_TEST}: no shared folder at {} (the BROAD trials are read from its \
         data/broad: put the workplace's shared/ beside the clone, or set UBK_SHARED_DIR)",
        shared.display()
    );
    match require.map(OsStr::to_string_lossy).as_deref() {
        None | Some("" | "0") => Ok(Some(format!(
            "{why}; skipped ({REQUIRE_SHARED_ENV}=1 makes this a failure)"
        ))),
        Some("1") => Err(format!("{why}; {REQUIRE_SHARED_ENV}=1 requires it")),
        Some(other) => Err(format!(
            "{REQUIRE_SHARED_ENV} must be 1 or 0, not {other:?}; {why}"
        )),
    }
}

#[test]
fn default_filter_beats_floor_on_broad() {
    let shared = shared_dir();
    match shared_gate(&shared, std::env::var_os(REQUIRE_SHARED_ENV).as_deref()) {
        Ok(None) => {}
        Ok(Some(line)) => {
            // Straight to stderr, not through `eprintln!`: the test harness captures the
            // macros' output of a passing test, and a skip must be seen. One write, so that
            // the harness's own lines do not cut it.
            let _ = std::io::stderr().write_all(format!("{line}\n").as_bytes());
            return;
        }
        Err(line) => panic!("{line}"),
    }
    let dir = shared.join("data/broad");
    let paths = match broad::trial_paths(&dir) {
        Ok(p) if !p.is_empty() => p,
        Ok(_) => panic!("no BROAD trials (*.csv.gz) in {}", dir.display()),
        Err(e) => panic!(
            "BROAD data missing: {e}. The test reads the shared trials from {} \
             (the repository's sibling `shared/data/broad`; set UBK_SHARED_DIR to the \
             shared folder to read them elsewhere).",
            dir.display()
        ),
    };
    let trials: Vec<broad::BroadTrial> = paths
        .iter()
        .map(|p| match broad::read_trial(p) {
            Ok(t) => t,
            Err(e) => panic!("{e}"),
        })
        .collect();
    let lags = match broad::estimate_lags_pooled(&trials) {
        Ok((pooled, _)) => pooled,
        Err(e) => panic!("{e}"),
    };
    let mag_lag_secs = match lags.mag_lag_secs {
        Some(l) => l,
        None => panic!("no magnetometer lag estimate"),
    };
    // The magnetometer of BROAD's hardware lags its gyro by about three samples.
    assert!(
        (0.008..0.013).contains(&mag_lag_secs),
        "magnetometer lag {mag_lag_secs} s"
    );
    let config = FusionConfig {
        mag_lag_secs: mag_lag_secs as f32,
        ..FusionConfig::default()
    };
    // One gyro recorded every trial: its scale errors, from the IMU readings alone, are
    // small (tenths of a percent, a MEMS gyro's tolerance) and then corrected.
    let scale = match broad::estimate_gyro_scale(&trials, config) {
        Ok((Some(scale), _)) => scale,
        Ok((None, _)) => panic!("no gyro scale estimate"),
        Err(e) => panic!("{e}"),
    };
    assert!(
        scale.correction.iter().all(|k| k.abs() < 0.01),
        "gyro scale correction {:?}",
        scale.correction
    );
    // The estimate measures the readings, not the trials: a gyro made to read 0.3 % high on
    // every axis is found to need 0.3 % less correction.
    let injected = 0.003;
    let high: Vec<broad::BroadTrial> = trials
        .iter()
        .map(|t| broad::with_gyro_scale(t, &[injected; 3]))
        .collect();
    let shifted = match broad::estimate_gyro_scale(&high, config) {
        Ok((Some(s), _)) => s,
        Ok((None, _)) => panic!("no gyro scale estimate with the injected scale"),
        Err(e) => panic!("{e}"),
    };
    for (k, k_high) in scale.correction.iter().zip(shifted.correction) {
        assert!(
            (k_high - (k - injected)).abs() < 3e-4,
            "injected {injected}: {:?} became {:?}",
            scale.correction,
            shifted.correction
        );
    }
    let trials: Vec<broad::BroadTrial> = trials
        .iter()
        .map(|t| broad::with_gyro_scale(t, &scale.correction))
        .collect();
    // Two workers: the trials are independent.
    let (a, b) = trials.split_at(trials.len() / 2);
    let score_all = |part: &[broad::BroadTrial]| -> Vec<broad::TrialScore> {
        part.iter()
            .map(|trial| match broad::score_trial(trial, config) {
                Ok(s) => s,
                Err(e) => panic!("{e}"),
            })
            .collect()
    };
    let scores = std::thread::scope(|s| {
        let h = s.spawn(|| score_all(b));
        let mut first = score_all(a);
        match h.join() {
            Ok(second) => first.extend(second),
            Err(_) => panic!("worker panicked"),
        }
        first
    });
    let n = scores.len() as f64;
    let total = scores.iter().map(|s| s.errors_9d.total_deg).sum::<f64>() / n;
    let incl_6d = scores
        .iter()
        .map(|s| s.errors_6d.inclination_deg)
        .sum::<f64>()
        / n;
    assert!(scores.iter().all(|s| s.errors_9d.total_deg.is_finite()));
    assert!(
        total < FLOOR_TOTAL_DEG_9D,
        "mean 9D total error {total:.3}° over {} trials (floor {FLOOR_TOTAL_DEG_9D}°)",
        scores.len()
    );
    assert!(
        incl_6d < FLOOR_INCLINATION_DEG_6D,
        "mean 6D inclination error {incl_6d:.3}° (floor {FLOOR_INCLINATION_DEG_6D}°)"
    );
}

#[test]
fn the_shared_gate_skips_a_missing_folder_unless_required() {
    let missing = std::env::temp_dir().join(format!("ubk-no-shared-{}", std::process::id()));
    let skip = shared_gate(&missing, None).expect("a skip, not a failure");
    let line = skip.expect("a skip line");
    assert!(line.contains(&missing.display().to_string()), "{line}");
    assert!(
        line.contains("skipped") && line.contains("UBK_SHARED_DIR"),
        "{line}"
    );
    for off in ["", "0"] {
        assert_eq!(
            shared_gate(&missing, Some(OsStr::new(off))),
            Ok(Some(line.clone()))
        );
    }
    let fail = shared_gate(&missing, Some(OsStr::new("1"))).expect_err("required");
    assert!(fail.contains(&missing.display().to_string()) && fail.contains("requires it"));
    // A value that means neither is a mistake to point out, not a silent skip.
    let typo = shared_gate(&missing, Some(OsStr::new("yes"))).expect_err("not 1 or 0");
    assert!(typo.contains("must be 1 or 0"), "{typo}");
    // A folder that is there runs the test, whatever the variable says.
    assert_eq!(
        shared_gate(&std::env::temp_dir(), Some(OsStr::new("1"))),
        Ok(None)
    );
}

/// The floor test itself, in a child process of this test binary, without the shared
/// folder: it passes with one skip line, and fails with `UBK_REQUIRE_SHARED=1`.
#[test]
fn without_the_shared_folder_the_floor_test_skips_or_fails_as_told() {
    let missing = std::env::temp_dir().join(format!("ubk-no-shared-{}", std::process::id()));
    let run = |require: Option<&str>| {
        let exe = std::env::current_exe().expect("this test binary");
        let mut child = Command::new(exe);
        child
            .args(["--exact", FLOOR_TEST, "--test-threads", "1"])
            .env("UBK_SHARED_DIR", &missing)
            .env_remove(REQUIRE_SHARED_ENV);
        if let Some(value) = require {
            child.env(REQUIRE_SHARED_ENV, value);
        }
        let out = child
            .output()
            .expect("run the floor test in a child process");
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        (out.status.success(), text)
    };
    let (passed, text) = run(None);
    assert!(passed, "the skip must pass: {text}");
    let skips: Vec<&str> = text.lines().filter(|l| l.contains("skipped (")).collect();
    assert_eq!(skips.len(), 1, "one skip line: {text}");
    assert!(skips[0].contains(&missing.display().to_string()), "{text}");
    assert!(
        text.contains("1 passed"),
        "the floor test ran (as a skip): {text}"
    );

    let (passed, text) = run(Some("1"));
    assert!(!passed, "UBK_REQUIRE_SHARED=1 must fail: {text}");
    assert!(text.contains("UBK_REQUIRE_SHARED=1 requires it"), "{text}");
}
