//! End-to-end: virtual boards on ptys → serial readers → decoder, clock sync, timeline, IK.
#![allow(clippy::unwrap_used)]

use std::time::{Duration, Instant};
use ubk_core::model::{BodyModel, Segment, Side};
use ubk_host::capture::Capture;
use ubk_host::live::{LinkState, LiveSession, PortAssignment, SourceConfig};
use ubk_host::offline::solve_capture;
use ubk_sim::link::LinkFaultConfig;
use ubk_sim::motion::{MotionScript, STATIC_SECS};
use ubk_sim::rig::{OfflineRun, PtyRig, RigConfig};
use ubk_sim::subject::nominal_placements;

/// The tests here run six virtual boards in real time, or simulate and solve long takes: run
/// them one at a time, so that a busy machine cannot starve a real-time test of its CPU and
/// make it see gaps that are not in the stream.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

fn temp_dir(tag: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("ubk-e2e-{tag}-{}", std::process::id()))
}

fn serial_session(rig: &PtyRig) -> LiveSession {
    let ports = rig
        .paths()
        .iter()
        .zip(Segment::ALL)
        .map(|(p, s)| PortAssignment {
            path: p.clone(),
            segment: Some(s),
        })
        .collect();
    LiveSession::start(
        SourceConfig::Serial {
            ports,
            baud: 115_200,
        },
        BodyModel::from_height(1.75).unwrap(),
    )
    .unwrap()
}

fn collect(session: &LiveSession, secs: f64) -> Vec<ubk_host::pipeline::BodyFrame> {
    let start = Instant::now();
    let mut frames = Vec::new();
    while start.elapsed().as_secs_f64() < secs {
        std::thread::sleep(Duration::from_millis(50));
        frames.extend(session.drain_frames());
    }
    frames
}

#[test]
fn six_boards_on_ptys_give_solved_frames_at_the_stream_rate() {
    let _serial = one_at_a_time();
    let rig = PtyRig::spawn(
        RigConfig::realistic(MotionScript::ArmsOverHead, 1),
        &temp_dir("rate"),
    )
    .unwrap();
    let session = serial_session(&rig);
    let _ = collect(&session, 1.0);
    let frames = collect(&session, 2.0);
    assert!(frames.len() > 300, "only {} frames in 2 s", frames.len());
    let late: Vec<_> = frames.iter().filter(|f| !f.any_gap()).collect();
    assert!(late.len() as f64 > 0.9 * frames.len() as f64);
    let boards = session.boards();
    assert_eq!(boards.len(), 6);
    for b in &boards {
        assert_eq!(b.link, LinkState::Ok, "{b:?}");
        assert!(b.name.is_some(), "hello identifies the board");
        assert!(b.rate_hz > 150.0, "{b:?}");
    }
    session.stop();
    rig.stop();
}

#[test]
fn a_port_that_vanishes_mid_stream_is_picked_up_again() {
    let _serial = one_at_a_time();
    let rig = PtyRig::spawn(
        RigConfig::realistic(MotionScript::ArmStill, 2),
        &temp_dir("vanish"),
    )
    .unwrap();
    let session = serial_session(&rig);
    let _ = collect(&session, 1.0);
    rig.vanish(3, 1.0);
    let during = collect(&session, 0.7);
    assert!(
        !during.is_empty(),
        "the other boards keep the pipeline going"
    );
    assert!(
        during.iter().any(|f| f.gaps[Segment::ForearmR]),
        "the vanished board's segment is flagged"
    );
    let _ = collect(&session, 1.5);
    let after = collect(&session, 1.0);
    assert!(after.len() > 150);
    let ok = after.iter().filter(|f| !f.gaps[Segment::ForearmR]).count();
    assert!(
        ok as f64 > 0.8 * after.len() as f64,
        "board back: {ok}/{}",
        after.len()
    );
    assert_eq!(session.boards()[3].link, LinkState::Ok);
    session.stop();
    rig.stop();
}

#[test]
fn a_corrupted_stream_costs_only_the_damaged_frames() {
    let _serial = one_at_a_time();
    let mut config = RigConfig::realistic(MotionScript::WaistSideBend, 3);
    config.link = LinkFaultConfig {
        byte_corrupt_prob: 2e-3,
        ..LinkFaultConfig::BLUETOOTH
    };
    let rig = PtyRig::spawn(config, &temp_dir("corrupt")).unwrap();
    let session = serial_session(&rig);
    let frames = collect(&session, 3.0);
    assert!(frames.len() > 400, "{} frames", frames.len());
    let crc: u32 = session.boards().iter().map(|b| b.crc_errors).sum();
    assert!(crc > 0, "corruption is detected");
    assert!(frames.iter().all(|f| f.joints.is_finite()));
    session.stop();
    rig.stop();
}

fn simulated_capture(script: MotionScript, seed: u64) -> (OfflineRun, Capture, RigConfig) {
    let config = RigConfig::realistic(script, seed);
    let run = OfflineRun::generate(&config, None).unwrap();
    let capture = Capture::from_simulation(&run);
    (run, capture, config)
}

/// Elbow RMS (degrees) and worst wrist error (m) against the ground truth, from the end of
/// the static window on; also the number of frames that flagged a disturbed field.
fn truth_errors(
    run: &OfflineRun,
    config: &RigConfig,
    frames: &[ubk_host::pipeline::BodyFrame],
) -> (f64, f64, usize) {
    let dt = ubk_sim::board::SENSOR_PERIOD_SECS;
    let (mut worst_wrist, mut sum_elbow_sq, mut n) = (0.0_f64, 0.0, 0);
    for f in frames
        .iter()
        .filter(|f| f.t_secs > STATIC_SECS + 0.5 && !f.any_gap())
    {
        let idx = ((f.t_secs - config.link.delay_mean_secs) / dt).round() as usize;
        let Some(truth) = run.truth.get(idx) else {
            continue;
        };
        for side in Side::ALL {
            let e = (f.pose.wrist_in_world_m[side] - truth.body.wrist_in_world_m[side]).norm();
            worst_wrist = worst_wrist.max(e);
            let de = f.joints.elbow_rad[side] - truth.pose.joints.elbow_rad[side];
            sum_elbow_sq += de * de;
            n += 1;
        }
    }
    assert!(n > 1000, "{n} frames compared");
    let disturbed = frames
        .iter()
        .filter(|f| f.mag_disturbed.0.iter().any(|d| *d))
        .count();
    (
        (sum_elbow_sq / n as f64).sqrt().to_degrees(),
        worst_wrist,
        disturbed,
    )
}

fn solve_calibrated(capture: &Capture) -> Vec<ubk_host::pipeline::BodyFrame> {
    let model = BodyModel::from_height(1.75).unwrap();
    let model = model.with_mounts(nominal_placements(&model).map(|_, p| p.segment_from_sensor));
    let (frames, calib) =
        solve_capture(capture, &model, Some((0.5, STATIC_SECS - 0.5)), &mut |_| {});
    assert!(calib.unwrap().still);
    frames
}

#[test]
fn joint_angles_and_wrists_match_the_ground_truth() {
    let _serial = one_at_a_time();
    let (run, capture, config) = simulated_capture(MotionScript::ForearmsUpStretch, 5);
    // Through a recording file (the project's format) and back, as `ubk record` + `ubk solve`.
    let path = temp_dir("truth").with_extension("ubkrec");
    let _ = std::fs::remove_file(&path);
    capture.write(&path).unwrap();
    let capture = Capture::read(&path).unwrap();
    let _ = std::fs::remove_file(&path);
    assert!(capture.damage.is_empty());
    let frames = solve_calibrated(&capture);
    let (elbow_rms_deg, worst_wrist, _) = truth_errors(&run, &config, &frames);
    assert!(elbow_rms_deg < 4.0, "elbow RMS {elbow_rms_deg}°");
    assert!(worst_wrist < 0.08, "worst wrist error {worst_wrist} m");
}

#[test]
fn a_magnetic_disturbance_keeps_the_pose_sane() {
    let _serial = one_at_a_time();
    let solve = |disturbed: bool| {
        let mut config = RigConfig::realistic(MotionScript::ForearmsUpStretch, 5);
        config.mag_disturbance = disturbed;
        let run = OfflineRun::generate(&config, None).unwrap();
        let frames = solve_calibrated(&Capture::from_simulation(&run));
        truth_errors(&run, &config, &frames)
    };
    let (clean_elbow, clean_wrist, _) = solve(false);
    let (elbow_rms_deg, worst_wrist, flagged) = solve(true);
    // A 2 s field of 0.1 G added at the left forearm board half way through (mild enough
    // that the board need not flag it): the solved body stays close to the undisturbed run.
    eprintln!(
        "disturbed: {flagged} frames flagged, elbow RMS {elbow_rms_deg:.2}° (clean {clean_elbow:.2}°), worst wrist {worst_wrist:.3} m (clean {clean_wrist:.3} m)"
    );
    assert!(
        elbow_rms_deg < clean_elbow + 1.0,
        "elbow RMS {elbow_rms_deg}°"
    );
    assert!(
        worst_wrist < clean_wrist + 0.02,
        "worst wrist {worst_wrist} m"
    );
    assert!(worst_wrist < 0.08);
}

#[test]
fn bvh_export_reads_back_with_an_independent_parser() {
    let _serial = one_at_a_time();
    let (_, capture, _) = simulated_capture(MotionScript::ArmStill, 6);
    let model = BodyModel::from_height(1.75).unwrap();
    let (frames, _) = solve_capture(&capture, &model, None, &mut |_| {});
    let path = temp_dir("bvh").with_extension("bvh");
    ubk_host::export::export_file(&path, &frames, &model, &mut |_| {}).unwrap();
    let file = std::fs::File::open(&path).unwrap();
    let bvh = bvh_anim::from_reader(std::io::BufReader::new(file)).unwrap();
    let names: Vec<String> = bvh.joints().map(|j| j.data().name().to_string()).collect();
    for s in Segment::ALL {
        assert!(names.iter().any(|n| n == s.name()), "{names:?}");
    }
    assert_eq!(bvh.frames().len(), frames.len());
    let _ = std::fs::remove_file(&path);
}

#[test]
fn mot_export_reads_back_with_an_independent_parser() {
    let _serial = one_at_a_time();
    let (_, capture, _) = simulated_capture(MotionScript::ArmsOverHead, 7);
    let model = BodyModel::from_height(1.75).unwrap();
    let (frames, _) = solve_capture(&capture, &model, None, &mut |_| {});
    let path = temp_dir("mot").with_extension("mot");
    ubk_host::export::export_file(&path, &frames, &model, &mut |_| {}).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let _ = std::fs::remove_file(&path);
    let (header, body) = text.split_once("endheader\n").unwrap();
    assert!(header.contains("inDegrees=yes"));
    let field = |key: &str| -> usize {
        header
            .lines()
            .find_map(|l| l.strip_prefix(key))
            .unwrap()
            .parse()
            .unwrap()
    };
    let mut reader = csv::ReaderBuilder::new()
        .delimiter(b'\t')
        .from_reader(body.as_bytes());
    let names: Vec<String> = reader.headers().unwrap().iter().map(String::from).collect();
    assert_eq!(names.len(), field("nColumns="));
    assert_eq!(names[0], "time");
    let col = |n: &str| names.iter().position(|x| x == n).unwrap();
    let (elbow_r, shoulder_l_y, trunk_flex) =
        (col("elbow_r"), col("shoulder_l_y"), col("trunk_flexion"));
    let rows: Vec<csv::StringRecord> = reader.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), field("nRows="));
    assert_eq!(rows.len(), frames.len());
    let num = |r: &csv::StringRecord, i: usize| -> f64 { r[i].trim().parse().unwrap() };
    let mut moved = 0;
    for (r, f) in rows.iter().zip(&frames) {
        assert_eq!(r.len(), names.len());
        assert!((num(r, 0) - f.t_secs).abs() < 1e-5);
        assert!((num(r, elbow_r) - f.joints.elbow_rad.right.to_degrees()).abs() < 1e-3);
        assert!((num(r, shoulder_l_y) - f.joints.shoulder.left.y.to_degrees()).abs() < 1e-3);
        let trunk = ubk_core::clinical::trunk_angles(&f.joints.waist);
        assert!((num(r, trunk_flex) - trunk.flexion_rad.to_degrees()).abs() < 1e-3);
        moved += usize::from(num(r, shoulder_l_y).abs() > 30.0);
    }
    assert!(
        moved > 100,
        "the arms-over-head motion shows in the columns"
    );
}

#[test]
fn a_live_recording_carries_its_header_and_replays_and_solves() {
    let _serial = one_at_a_time();
    let session = LiveSession::start(
        SourceConfig::Simulator {
            script: MotionScript::ArmsOverHead,
            seed: 11,
        },
        BodyModel::from_height(1.8).unwrap(),
    )
    .unwrap();
    let _ = collect(&session, 1.0);
    let path = temp_dir("live").with_extension("ubkrec");
    let _ = std::fs::remove_file(&path);
    session.start_recording(&path).unwrap();
    assert!(
        session.start_recording(&path).is_err(),
        "one recording at a time"
    );
    let _ = collect(&session, 1.5);
    let status = session.stop_recording().unwrap();
    assert!(status.bytes > 10_000, "{status:?}");
    session.stop();

    let capture = Capture::read(&path).unwrap();
    assert!(capture.damage.is_empty(), "{:?}", capture.damage);
    assert_eq!(capture.ports.len(), 6);
    for (i, s) in Segment::ALL.into_iter().enumerate() {
        assert_eq!(capture.segment(i), Some(s));
        assert!(capture.port_info[i].board_id.is_some());
    }
    let model = capture.body_model.unwrap();
    let reference = BodyModel::from_height(1.8).unwrap();
    assert!(
        (model.arms.left.elbow_in_upper_arm_m - reference.arms.left.elbow_in_upper_arm_m).norm()
            < 1e-9
    );
    assert!(capture.duration_secs() > 1.0);
    // Started mid-session, the recording has no hellos: the header's segments place the
    // boards.
    let (frames, _) = solve_capture(&capture, &model, None, &mut |_| {});
    assert!(frames.len() > 200, "{} frames", frames.len());
    let clean = frames.iter().filter(|f| !f.any_gap()).count();
    assert!(
        clean as f64 > 0.8 * frames.len() as f64,
        "{clean}/{}",
        frames.len()
    );

    let replay = LiveSession::start(
        SourceConfig::Replay {
            path: path.clone(),
            speed: 4.0,
            start_paused: false,
        },
        reference,
    )
    .unwrap();
    let replayed = collect(&replay, 0.8);
    assert!(replayed.len() > 100, "{} replayed frames", replayed.len());
    assert!(replay.replay().is_some());
    replay.stop();
    let _ = std::fs::remove_file(&path);
}

#[test]
fn a_parallel_offline_solve_matches_the_serial_one() {
    let _serial = one_at_a_time();
    let config = RigConfig::realistic(MotionScript::Random { seed: 4 }, 4);
    let run = OfflineRun::generate(&config, Some(40.0)).unwrap();
    let capture = Capture::from_simulation(&run);
    let model = BodyModel::from_height(1.75).unwrap();
    let (serial, _) = solve_capture(&capture, &model, None, &mut |_| {});
    let (parallel, _) = ubk_host::offline::solve_capture_parallel(&capture, &model, None, 2);
    assert!(
        serial.len().abs_diff(parallel.len()) <= 2,
        "{} vs {}",
        serial.len(),
        parallel.len()
    );
    assert!(parallel.windows(2).all(|w| w[1].t_secs > w[0].t_secs));
    // Away from the piece boundary's cold start, the same instants solve to the same pose.
    let mut compared = 0;
    let mut worst = 0.0_f64;
    for p in parallel
        .iter()
        .filter(|f| f.t_secs > 25.0 && f.t_secs < 38.0)
    {
        let i = serial.partition_point(|s| s.t_secs < p.t_secs - 1e-4);
        let Some(s) = serial.get(i) else { continue };
        if (s.t_secs - p.t_secs).abs() > 1e-3 {
            continue;
        }
        compared += 1;
        // Compared as orientations: a shoulder near π may take either equivalent vector.
        for seg in Segment::ALL {
            let (a, b) = (s.world_from_segment()[seg], p.world_from_segment()[seg]);
            worst = worst.max(a.angle_to(&b));
        }
    }
    assert!(compared > 1000, "{compared} instants compared");
    assert!(
        worst < 0.02,
        "worst segment orientation difference {worst} rad"
    );
}
