use super::*;
use std::path::PathBuf;
use ubk_core::kinematics::JointVariables;
use ubk_core::model::SegmentMap;
use ubk_core::so3;
use ubk_core::types::Quat;

const DT: f64 = 0.005;

fn model() -> BodyModel {
    BodyModel::from_height(1.75).unwrap()
}

/// A frame at `t_secs` whose right elbow angle is `elbow_rad` (to tell frames apart).
fn frame(t_secs: f64, elbow_rad: f64) -> BodyFrame {
    let mut joints = JointVariables::ZERO;
    joints.elbow_rad.right = elbow_rad;
    joints.elbow_rad.left = 0.3;
    joints.waist = Vec3::new(0.1, 0.0, 0.0);
    BodyFrame::exact(t_secs, &model(), &Quat::identity(), &joints)
}

/// `count` frames at 200 Hz from `t0_secs`.
fn run(t0_secs: f64, count: usize) -> Vec<BodyFrame> {
    (0..count)
        .map(|k| frame(t0_secs + k as f64 * DT, 0.001 * k as f64))
        .collect()
}

/// A 200 Hz run of 10 s with a 6 s total outage after 2 s; the ticks after it are off the
/// first phase by a quarter step, as after the pipeline's skip ahead.
fn run_with_a_six_second_hole() -> Vec<BodyFrame> {
    let t0 = 100.0;
    (0..400)
        .chain(1600..2000)
        .map(|k| {
            let phase = if k >= 1600 { 0.26 * DT } else { 0.0 };
            frame(t0 + k as f64 * DT + phase, 0.001 * k as f64)
        })
        .collect()
}

fn csv_text(frames: &[BodyFrame]) -> String {
    let mut out = Vec::new();
    write_csv(&mut out, frames, &mut |_| {}).unwrap();
    String::from_utf8(out).unwrap()
}

fn mot_text(frames: &[BodyFrame]) -> String {
    let mut out = Vec::new();
    write_joints_mot(&mut out, frames, &mut |_| {}).unwrap();
    String::from_utf8(out).unwrap()
}

/// Header and rows of a delimited text (`.mot`: after `endheader`).
fn table(text: &str, delimiter: char) -> (Vec<String>, Vec<Vec<String>>) {
    let body = text.split_once("endheader\n").map_or(text, |(_, b)| b);
    let mut lines = body.lines();
    let header = lines
        .next()
        .unwrap()
        .split(delimiter)
        .map(String::from)
        .collect();
    let rows = lines
        .map(|l| l.split(delimiter).map(String::from).collect())
        .collect();
    (header, rows)
}

fn column(header: &[String], name: &str) -> usize {
    header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name} in {header:?}"))
}

/// A fresh empty directory for one test.
fn test_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ubk-export-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn entries(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[test]
fn zxy_euler_round_trip() {
    let (a, b, c) = (0.3_f64, -0.4_f64, 1.1_f64);
    let r = so3::exp(&Vec3::new(0.0, 0.0, a)).into_inner()
        * so3::exp(&Vec3::new(b, 0.0, 0.0)).into_inner()
        * so3::exp(&Vec3::new(0.0, c, 0.0)).into_inner();
    let e = euler_zxy_deg(&r);
    assert!((e[0] - a.to_degrees()).abs() < 1e-9);
    assert!((e[1] - b.to_degrees()).abs() < 1e-9);
    assert!((e[2] - c.to_degrees()).abs() < 1e-9);
}

#[test]
fn a_six_second_hole_is_filled_with_invalid_held_frames_and_bvh_plays_at_real_speed() {
    let frames = run_with_a_six_second_hole();
    let grid = on_grid(&frames).unwrap();
    assert_eq!(grid.dt_secs, DT);
    assert_eq!(grid.slots.len(), 2000);
    for (k, slot) in grid.slots.iter().enumerate() {
        assert!(
            (slot.t_secs - (100.0 + k as f64 * DT)).abs() < 1e-9,
            "slot {k}"
        );
        let in_hole = (400..1600).contains(&k);
        assert_eq!(slot.filled, in_hole, "slot {k}");
        assert_eq!(slot.all_valid(), !in_hole, "slot {k}");
        if in_hole {
            // The last frame before the hole, held.
            assert_eq!(slot.frame, &frames[399], "slot {k}");
            let held = (k - 399) as f64 * DT;
            assert!((slot.held_secs[Segment::Torso] - held).abs() < 1e-9);
        } else {
            assert!((slot.frame.joints.elbow_rad.right - 0.001 * k as f64).abs() < 1e-12);
        }
    }
    let mut out = Vec::new();
    write_bvh(&mut out, &frames, &model(), &mut |_| {}).unwrap();
    let text = String::from_utf8(out).unwrap();
    assert!(text.contains("\nFrames: 2000\n"), "{text:.2000}");
    assert!(text.contains("\nFrame Time: 0.005000\n"));
    let motion = text.split_once("Frame Time: 0.005000\n").unwrap().1;
    assert_eq!(motion.lines().count(), 2000);
    // The whole frame is invalid for 6 s: past the hold limit, CSV has no value in the row.
    let (header, rows) = table(&csv_text(&frames), ',');
    assert_eq!(rows.len(), 2000);
    let valid = column(&header, "valid");
    let row = &rows[400 + 150];
    assert_eq!(row[valid], "0");
    assert!(row[1..valid].iter().all(String::is_empty), "{row:?}");
    assert!((row[0].parse::<f64>().unwrap() - (100.0 + 550.0 * DT)).abs() < 1e-6);
}

#[test]
fn a_frame_off_the_grid_or_missing_does_not_shift_the_later_ones() {
    let mut frames = run(5.0, 30);
    frames[5].t_secs += 0.4 * DT;
    frames.remove(10);
    // A late duplicate of frame 19 (now at index 18): the nearer one keeps the slot.
    let mut late = frames[18];
    late.t_secs += 0.3 * DT;
    late.joints.elbow_rad.right = -1.0;
    frames.insert(19, late);
    let grid = on_grid(&frames).unwrap();
    assert_eq!(grid.dt_secs, DT);
    assert_eq!(grid.slots.len(), 30);
    for (k, slot) in grid.slots.iter().enumerate() {
        assert!((slot.t_secs - (5.0 + k as f64 * DT)).abs() < 1e-9);
        if k == 10 {
            assert!(slot.filled && !slot.all_valid());
            assert!((slot.frame.joints.elbow_rad.right - 0.009).abs() < 1e-12);
        } else {
            assert!(!slot.filled && slot.all_valid(), "slot {k}");
            assert!((slot.frame.joints.elbow_rad.right - 0.001 * k as f64).abs() < 1e-12);
        }
    }
}

#[test]
fn the_period_is_the_median_interval_snapped_to_a_whole_rate() {
    // 60 Hz with time stamps rounded to the microsecond, as read back from text.
    let frames: Vec<BodyFrame> = (0..600)
        .map(|k| frame((k as f64 / 60.0 * 1e6).round() / 1e6, 0.0))
        .collect();
    let grid = on_grid(&frames).unwrap();
    assert_eq!(grid.dt_secs, 1.0 / 60.0);
    assert_eq!(grid.slots.len(), 600);
    assert!(grid.slots.iter().all(|s| !s.filled));
    // Not near a whole rate: the median itself.
    let step = 1.0 / 203.7;
    let frames: Vec<BodyFrame> = (0..50).map(|k| frame(k as f64 * step, 0.0)).collect();
    assert!((on_grid(&frames).unwrap().dt_secs - step).abs() < 1e-12);
    // One frame: nothing to infer from.
    let one = on_grid(&frames[..1]).unwrap();
    assert_eq!((one.dt_secs, one.slots.len()), (FALLBACK_PERIOD_SECS, 1));
}

#[test]
fn validity_columns_follow_the_gaps_per_segment() {
    let mut frames = run(0.0, 12);
    for f in &mut frames[3..6] {
        f.gaps[Segment::UpperArmL] = true;
    }
    frames[7].gaps[Segment::Pelvis] = true;
    frames[9].gaps[Segment::ForearmR] = true;
    for (text, delimiter) in [(csv_text(&frames), ','), (mot_text(&frames), '\t')] {
        let (header, rows) = table(&text, delimiter);
        assert_eq!(rows.len(), frames.len());
        let valid = column(&header, "valid");
        for (row, f) in rows.iter().zip(&frames) {
            assert_eq!(row.len(), header.len());
            for s in Segment::ALL {
                let cell = &row[column(&header, &format!("valid_{}", s.name()))];
                assert_eq!(cell, if f.gaps[s] { "0" } else { "1" }, "{s:?} {row:?}");
            }
            assert_eq!(row[valid], if f.any_gap() { "0" } else { "1" });
        }
    }
}

#[test]
fn values_past_the_hold_limit_are_missing_in_csv_and_nan_in_mot() {
    // The right forearm's board is silent for 1 s: held, flagged.
    let mut frames = run(0.0, 400);
    for f in &mut frames[100..300] {
        f.gaps[Segment::ForearmR] = true;
    }
    let (header, rows) = table(&csv_text(&frames), ',');
    let elbow_r = column(&header, "elbow_r_rad");
    let wrist_r = column(&header, "wrist_r_x_m");
    let shoulder_flex_r = column(&header, "shoulder_flexion_r_deg");
    let elbow_l = column(&header, "elbow_l_rad");
    let trunk = column(&header, "trunk_flexion_deg");
    let shoulder_pos_r = column(&header, "shoulder_r_x_m");
    // Held 100 steps (0.5 s) at row 199: still data; 101 steps at row 200: not.
    for (k, row) in rows.iter().enumerate() {
        let past = (200..300).contains(&k);
        for c in [elbow_r, wrist_r, shoulder_flex_r] {
            assert_eq!(row[c].is_empty(), past, "row {k} column {}", header[c]);
        }
        for c in [elbow_l, trunk, shoulder_pos_r] {
            assert!(
                row[c].parse::<f64>().is_ok(),
                "row {k} column {}",
                header[c]
            );
        }
    }
    let (header, rows) = table(&mot_text(&frames), '\t');
    let elbow_r = column(&header, "elbow_r");
    let elbow_l = column(&header, "elbow_l");
    for (k, row) in rows.iter().enumerate() {
        assert_eq!(row[elbow_r] == "NaN", (200..300).contains(&k), "row {k}");
        assert!(row[elbow_l].parse::<f64>().unwrap().is_finite());
    }
}

/// Writes through to `inner`, then fails once `left` bytes are used up.
struct FailAfter<'a> {
    inner: &'a mut dyn Write,
    left: usize,
}

impl Write for FailAfter<'_> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if self.left == 0 {
            return Err(std::io::Error::other("disk full (test)"));
        }
        let n = buf.len().min(self.left);
        self.left -= n;
        self.inner.write(&buf[..n])
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

#[test]
fn a_failed_write_keeps_the_old_file_and_leaves_no_temp_file() {
    let dir = test_dir("atomic");
    let path = dir.join("take.csv");
    let old = b"time,old\n0.0,1\n";
    std::fs::write(&path, old).unwrap();
    let frames = run(0.0, 200);
    let r = atomic::write_atomically(&path, |out| {
        let mut failing = FailAfter {
            inner: out,
            left: 5000,
        };
        write_csv(&mut failing, &frames, &mut |_| {})
    });
    let e = r.unwrap_err();
    assert!(
        matches!(&e, ExportError::Io { path: p, .. } if p == &path),
        "{e:?}"
    );
    let message = e.to_string();
    assert!(
        message.starts_with(&path.display().to_string()),
        "{message}"
    );
    assert!(message.contains("disk full (test)") && !message.contains('\n'));
    assert_eq!(std::fs::read(&path).unwrap(), old);
    assert_eq!(entries(&dir), ["take.csv"]);
    // A write that succeeds replaces it, and leaves no temp file either.
    export_file(&path, &frames, &model(), &mut |_| {}).unwrap();
    assert_eq!(std::fs::read_to_string(&path).unwrap(), csv_text(&frames));
    assert_eq!(entries(&dir), ["take.csv"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn zero_frames_is_an_error_and_creates_no_file() {
    let dir = test_dir("empty");
    for name in ["a.csv", "a.mot", "a.bvh"] {
        let path = dir.join(name);
        let r = export_file(&path, &[], &model(), &mut |_| {});
        assert!(matches!(r, Err(ExportError::NoFrames)), "{r:?}");
    }
    assert!(entries(&dir).is_empty(), "{:?}", entries(&dir));
    // An existing file stays as it was.
    let path = dir.join("b.bvh");
    std::fs::write(&path, "old").unwrap();
    assert!(export_file(&path, &[], &model(), &mut |_| {}).is_err());
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "old");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_export_that_cannot_create_its_file_names_it() {
    let dir = test_dir("nodir");
    let path = dir.join("missing").join("take.mot");
    let e = export_file(&path, &run(0.0, 3), &model(), &mut |_| {}).unwrap_err();
    let message = e.to_string();
    assert!(
        message.starts_with(&format!("{}: ", path.display())),
        "{message}"
    );
    assert!(!message.contains('\n'));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn too_many_holes_are_refused_before_anything_is_created() {
    let dir = test_dir("holes");
    let path = dir.join("take.csv");
    let mut frames = run(0.0, 100);
    frames.extend(run(2.0 * MAX_FILL_SECS, 100));
    let r = export_file(&path, &frames, &model(), &mut |_| {});
    assert!(matches!(r, Err(ExportError::TooManyHoles { .. })), "{r:?}");
    assert!(entries(&dir).is_empty());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_segment_never_valid_has_no_value_to_hold_from_the_first_row() {
    // The left forearm's board never streamed: the pipeline holds it at neutral.
    let mut frames = run(0.0, 20);
    for f in &mut frames {
        f.gaps[Segment::ForearmL] = true;
    }
    let grid = on_grid(&frames).unwrap();
    assert!(
        grid.slots
            .iter()
            .all(|s| s.held_secs[Segment::ForearmL].is_infinite())
    );
    let (header, rows) = table(&csv_text(&frames), ',');
    let (elbow_l, elbow_r) = (
        column(&header, "elbow_l_rad"),
        column(&header, "elbow_r_rad"),
    );
    for row in &rows {
        assert!(
            row[elbow_l].is_empty() && !row[elbow_r].is_empty(),
            "{row:?}"
        );
    }
}

#[test]
fn csv_ends_with_the_arm_residuals_and_every_joint_s_confidence() {
    let mut frames = run_with_a_six_second_hole();
    let mut mag = SegmentMap::splat(false);
    mag[Segment::ForearmR] = true;
    let quality = crate::confidence::frame_quality(
        &SegmentMap::splat(0.01),
        &SegmentMap::splat(false),
        &mag,
        &SegmentMap::splat(false),
        crate::confidence::FUSION_SIGMA_RAD,
        None,
    );
    for f in &mut frames {
        f.quality = quality;
    }
    let (header, rows) = table(&csv_text(&frames), ',');
    let names: Vec<&str> = header.iter().map(String::as_str).collect();
    assert_eq!(
        names[names.len() - 12..],
        [
            "arm_residual_r_rad",
            "arm_residual_l_rad",
            "confidence_waist",
            "sigma_waist_rad",
            "confidence_shoulder_r",
            "sigma_shoulder_r_rad",
            "confidence_elbow_r",
            "sigma_elbow_r_rad",
            "confidence_shoulder_l",
            "sigma_shoulder_l_rad",
            "confidence_elbow_l",
            "sigma_elbow_l_rad",
        ]
    );
    assert_eq!(names.len(), 87);
    let value = |row: &[String], name: &str| row[column(&header, name)].parse::<f64>().unwrap();
    let row = &rows[10];
    assert!((value(row, "arm_residual_l_rad") - 0.01).abs() < 1e-9);
    assert!((value(row, "confidence_elbow_r") - quality.elbow.right.confidence).abs() < 1e-4);
    assert!((value(row, "sigma_elbow_l_rad") - quality.elbow.left.sigma_rad).abs() < 1e-6);
    assert!(value(row, "confidence_elbow_r") < value(row, "confidence_elbow_l"));
    // A slot filled over the hole held a frame that measured nothing there.
    let held = &rows[400 + 150];
    assert_eq!(value(held, "confidence_waist"), 0.0);
    for row in &rows {
        for name in &names[names.len() - 12..] {
            assert!(value(row, name).is_finite(), "{name}: {row:?}");
        }
    }
}

#[test]
fn a_refused_solve_is_exported_as_invalid_for_every_segment() {
    let mut frames = run(0.0, 50);
    frames[20].refused = true;
    let (header, rows) = table(&csv_text(&frames), ',');
    let valid = column(&header, "valid");
    let pelvis = column(&header, "valid_pelvis");
    for (k, row) in rows.iter().enumerate() {
        let expected = if k == 20 { "0" } else { "1" };
        assert_eq!(row[valid], expected, "row {k}");
        assert_eq!(row[pelvis], expected, "row {k}");
    }
}

/// Frames of every kind the grid handles: a gap, a refused solve, a frame off the grid, two
/// frames in one slot and a hole.
fn frames_of_every_kind() -> Vec<BodyFrame> {
    let mut frames = run(10.0, 300);
    frames[20].gaps[Segment::ForearmL] = true;
    frames[21].refused = true;
    frames[40].t_secs += 0.3 * DT;
    // A frame 0.2 steps after frame 60: both in frame 60's slot, the first the nearer.
    let mut close = frames[60];
    close.t_secs += 0.2 * DT;
    close.joints.elbow_rad.right = 2.0;
    frames.insert(61, close);
    // A 0.4 s hole, longer than the hold limit's slack (0.5 s from the last valid slot).
    frames.retain(|f| !(10.9..11.3).contains(&f.t_secs));
    frames
}

/// The frames' export through an [`ExportStream`] to `path`, one frame at a time.
fn stream_to(path: &Path, frames: &[BodyFrame]) -> Result<(), ExportError> {
    let times: Vec<f64> = frames.iter().map(|f| f.t_secs).collect();
    let plan = GridPlan::of_sorted_times(&times)?;
    let model = model();
    let mut stream = ExportStream::create(path, plan, &model)?.expect("streams");
    for f in frames {
        stream.push(*f)?;
    }
    stream.finish()
}

#[test]
fn a_streamed_export_is_the_whole_take_export_byte_for_byte() {
    let dir = test_dir("stream-same");
    let frames = frames_of_every_kind();
    for name in ["take.csv", "take.mot", "take_joints.mot", "take.bvh"] {
        let (whole, streamed) = (dir.join(format!("whole-{name}")), dir.join(name));
        export_file(&whole, &frames, &model(), &mut |_| {}).unwrap();
        stream_to(&streamed, &frames).unwrap();
        let (a, b) = (
            std::fs::read(&whole).unwrap(),
            std::fs::read(&streamed).unwrap(),
        );
        assert!(a.len() > 1000, "{name}");
        assert!(a == b, "{name}: the streamed export differs");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The slots as `on_grid` found them before the [`Slotter`]: every frame's nearest slot in
/// one table, then the holes held: per slot, its time, the right elbow of its frame (to
/// tell frames apart) and whether it is filled.
fn slots_by_table(frames: &[BodyFrame]) -> Vec<(f64, f64, bool)> {
    let times: Vec<f64> = frames.iter().map(|f| f.t_secs).collect();
    let plan = GridPlan::of_sorted_times(&times).unwrap();
    let (t0, dt, n) = (plan.t0_secs, plan.dt_secs, plan.slots);
    let mut nearest: Vec<Option<(usize, f64)>> = vec![None; n];
    for (i, f) in frames.iter().enumerate() {
        let k = (((f.t_secs - t0) / dt).round() as usize).min(n - 1);
        let d = (f.t_secs - (t0 + k as f64 * dt)).abs();
        if nearest[k].is_none_or(|(_, best)| d < best) {
            nearest[k] = Some((i, d));
        }
    }
    let mut held = 0;
    nearest
        .iter()
        .enumerate()
        .map(|(k, slot)| {
            let filled = slot.is_none();
            if let Some((i, _)) = slot {
                held = *i;
            }
            (
                t0 + k as f64 * dt,
                frames[held].joints.elbow_rad.right,
                filled,
            )
        })
        .collect()
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(256))]

    #[test]
    fn the_slotter_puts_each_frame_where_the_table_did(
        jitter in proptest::collection::vec(-0.49f64..0.49, 50..300),
        holes in proptest::collection::vec((0usize..300, 1usize..40), 0..4),
        doubles in proptest::collection::vec(0usize..300, 0..6),
    ) {
        // Jittered ticks (up to half a step), some runs left out, some ticks twice.
        let mut frames: Vec<BodyFrame> = jitter
            .iter()
            .enumerate()
            .filter(|(k, _)| k == &0 || !holes.iter().any(|(at, len)| (*at..at + len).contains(k)))
            .flat_map(|(k, j)| {
                let f = frame(2.0 + (k as f64 + j) * DT, k as f64);
                let mut twin = f;
                twin.t_secs += 0.3 * DT;
                twin.joints.elbow_rad.right += 0.5;
                if doubles.contains(&k) { vec![f, twin] } else { vec![f] }
            })
            .collect();
        frames.sort_by(|a, b| a.t_secs.total_cmp(&b.t_secs));
        let times: Vec<f64> = frames.iter().map(|f| f.t_secs).collect();
        let mut slotter = Slotter::new(GridPlan::of_sorted_times(&times).unwrap());
        let mut emitted = Vec::new();
        let mut emit = |info: SlotInfo, f: &BodyFrame| {
            emitted.push((info.t_secs, f.joints.elbow_rad.right, info.filled));
            Ok::<(), ()>(())
        };
        for f in &frames {
            slotter.push(f.t_secs, *f, &mut emit).unwrap();
        }
        slotter.finish(&mut emit).unwrap();
        proptest::prop_assert_eq!(&emitted, &slots_by_table(&frames));
        let grid: Vec<_> = on_grid(&frames)
            .unwrap()
            .slots
            .iter()
            .map(|s| (s.t_secs, s.frame.joints.elbow_rad.right, s.filled))
            .collect();
        proptest::prop_assert_eq!(grid, emitted);
    }
}

#[test]
fn an_orientation_sto_is_not_streamed() {
    let dir = test_dir("stream-sto");
    let plan = GridPlan::of_sorted_times(&[0.0, DT]).unwrap();
    let model = model();
    assert!(
        ExportStream::create(&dir.join("take.sto"), plan, &model)
            .unwrap()
            .is_none()
    );
    assert!(entries(&dir).is_empty());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_stream_dropped_before_it_finishes_leaves_the_old_file_and_no_temp_file() {
    let dir = test_dir("stream-drop");
    let path = dir.join("take.csv");
    std::fs::write(&path, "the old take\n").unwrap();
    let frames = run(0.0, 5000);
    let times: Vec<f64> = frames.iter().map(|f| f.t_secs).collect();
    let model = model();
    let mut stream =
        ExportStream::create(&path, GridPlan::of_sorted_times(&times).unwrap(), &model)
            .unwrap()
            .unwrap();
    // Enough rows that blocks were written to the temporary file.
    for f in &frames[..4000] {
        stream.push(*f).unwrap();
    }
    assert_eq!(
        entries(&dir).len(),
        2,
        "the temporary file is being written"
    );
    drop(stream);
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "the old take\n");
    assert_eq!(entries(&dir), vec!["take.csv".to_string()]);
    std::fs::remove_dir_all(&dir).unwrap();
}
