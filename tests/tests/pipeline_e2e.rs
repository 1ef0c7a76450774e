//! End-to-end: virtual boards on ptys → serial readers → decoder, clock sync, timeline, IK.
#![allow(clippy::unwrap_used)]

use std::time::{Duration, Instant};
use ubk_core::model::{BodyModel, Segment, Side};
use ubk_host::capture::Capture;
use ubk_host::live::{
    CalibrationPose, CalibrationState, GyroBiasOutcome, LinkState, LiveSession, PortAssignment,
    SourceConfig,
};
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
    session_on(rig.paths())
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
    // ubk's own joint variables: a `.mot` named `…_joints.mot`.
    let path = std::env::temp_dir().join(format!("ubk-e2e-{}_joints.mot", std::process::id()));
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
fn opensim_export_reads_back_as_rajagopal_coordinates_and_sensor_orientations() {
    let _serial = one_at_a_time();
    let (_, capture, _) = simulated_capture(MotionScript::ArmsOverHead, 8);
    let model = BodyModel::from_height(1.75).unwrap();
    let (frames, _) = solve_capture(&capture, &model, None, &mut |_| {});
    let mot = temp_dir("rajagopal").with_extension("mot");
    ubk_host::export::export_file(&mot, &frames, &model, &mut |_| {}).unwrap();
    let text = std::fs::read_to_string(&mot).unwrap();
    let _ = std::fs::remove_file(&mot);
    let (header, body) = text.split_once("endheader\n").unwrap();
    assert!(header.contains("inDegrees=yes") && header.contains("nColumns=24"));
    let mut reader = csv::ReaderBuilder::new()
        .delimiter(b'\t')
        .from_reader(body.as_bytes());
    let names: Vec<String> = reader.headers().unwrap().iter().map(String::from).collect();
    let mut expected: Vec<String> = vec!["time".into()];
    expected.extend(ubk_host::export::opensim::RAJAGOPAL_COORDINATES.map(String::from));
    expected.push("valid".into());
    expected.extend(Segment::ALL.iter().map(|s| format!("valid_{}", s.name())));
    assert_eq!(names, expected);
    let add_r = names.iter().position(|n| n == "arm_add_r").unwrap();
    let rows: Vec<csv::StringRecord> = reader.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), frames.len());
    let mut raised = 0;
    for r in &rows {
        for cell in r.iter() {
            let v: f64 = cell.parse().unwrap();
            assert!(v.is_finite(), "{r:?}");
        }
        // Arms spread: abduction is negative adduction.
        raised += usize::from(r[add_r].parse::<f64>().unwrap() < -60.0);
    }
    assert!(raised > 100, "the arms-over-head motion shows in arm_add_r");

    let sto = temp_dir("orientations").with_extension("sto");
    ubk_host::export::export_file(&sto, &frames, &model, &mut |_| {}).unwrap();
    let text = std::fs::read_to_string(&sto).unwrap();
    let _ = std::fs::remove_file(&sto);
    let columns =
        ubk_core::model::SegmentMap::from_fn(|s| ubk_host::sto::default_sto_column(s).to_string());
    let read = ubk_host::sto::read_sto(&text, &columns, ubk_host::sto::UpAxis::Y).unwrap();
    assert_eq!(read.len(), frames.len());
    for (row, f) in read.iter().zip(&frames) {
        let expected = f.pose.world_from_sensor(&model);
        for s in Segment::ALL {
            assert!(row.world_from_sensor[s].angle_to(&expected[s]) < 1e-6);
        }
    }
}

#[test]
fn csv_export_reads_back_with_an_independent_parser() {
    let _serial = one_at_a_time();
    let (_, capture, _) = simulated_capture(MotionScript::ForearmRaise, 9);
    let model = BodyModel::from_height(1.75).unwrap();
    let (frames, _) = solve_capture(&capture, &model, None, &mut |_| {});
    let path = temp_dir("csv").with_extension("csv");
    ubk_host::export::export_file(&path, &frames, &model, &mut |_| {}).unwrap();
    let mut reader = csv::Reader::from_path(&path).unwrap();
    let names: Vec<String> = reader.headers().unwrap().iter().map(String::from).collect();
    let col = |n: &str| names.iter().position(|x| x == n).unwrap();
    let (t, elbow, wrist_z, torso_w) = (
        col("time_s"),
        col("elbow_r_rad"),
        col("wrist_r_z_m"),
        col("world_from_torso_w"),
    );
    let (waist_z, valid) = (col("waist_z_m"), col("valid_forearm_r"));
    let rows: Vec<csv::StringRecord> = reader.records().map(Result::unwrap).collect();
    let _ = std::fs::remove_file(&path);
    assert_eq!(rows.len(), frames.len());
    let num = |r: &csv::StringRecord, i: usize| -> f64 { r[i].parse().unwrap() };
    for (r, f) in rows.iter().zip(&frames) {
        assert_eq!(r.len(), names.len());
        assert!((num(r, t) - f.t_secs).abs() < 1e-5);
        assert!((num(r, elbow) - f.joints.elbow_rad.right).abs() < 1e-5);
        assert!((num(r, wrist_z) - f.pose.wrist_in_world_m.right.z).abs() < 1e-4);
        assert!((num(r, waist_z) - f.pose.waist_in_world_m.z).abs() < 1e-4);
        let w = f.pose.world_from_segment[Segment::Torso].w;
        assert!((num(r, torso_w).abs() - w.abs()).abs() < 1e-6);
        assert_eq!(
            num(r, valid),
            if f.gaps[Segment::ForearmR] { 0.0 } else { 1.0 }
        );
    }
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

/// Six virtual boards on ptys, at rest in the neutral pose, driven by the test (unlike
/// [`PtyRig`], which hides its boards) so that each gyro can carry a known bias and one
/// board can be made to tremble; the boards' applied gyro offsets are published.
struct BiasRig {
    paths: Vec<std::path::PathBuf>,
    offsets_rad_s: std::sync::Arc<std::sync::Mutex<Vec<ubk_core::types::Vec3>>>,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// Tremble of the moving board: a rotation about its own z axis of this amplitude (rad) and
/// frequency (Hz): a peak rate of 7.5°/s, under the host's stillness limit (10°/s) but a
/// spread of 15°/s between readings (12–13 ADC counts), more than a board accepts as rest
/// (`ubk_node::node::CALIBRATION_MAX_SPREAD_COUNTS`, 10 counts: 12°/s).
const TREMBLE: (f64, f64) = (0.8 * std::f64::consts::PI / 180.0, 1.5);

impl BiasRig {
    fn spawn(tag: &str, bias_rad_s: Vec<ubk_core::types::Vec3>, trembling: Option<usize>) -> Self {
        use ubk_sim::board::{BoardConfig, SENSOR_PERIOD_SECS, VirtualBoard};
        use ubk_sim::clock::BoardClock;
        use ubk_sim::motion::Motion;
        use ubk_sim::pty::PtyPort;
        use ubk_sim::sensors::ErrorLevel;
        use ubk_sim::subject::Subject;
        let dir = temp_dir(tag);
        std::fs::create_dir_all(&dir).unwrap();
        let model = BodyModel::from_height(1.75).unwrap();
        let subject = Subject::new(
            model,
            nominal_placements(&model),
            Motion::new(MotionScript::ArmStill),
        );
        // Standing still in the script's static window: every joint at neutral.
        let rest = subject.truth_at(1.0);
        let mut boards: Vec<VirtualBoard> = Segment::ALL
            .into_iter()
            .enumerate()
            .map(|(i, segment)| {
                VirtualBoard::new(BoardConfig {
                    index: i as u8,
                    segment,
                    errors: ErrorLevel::Ideal,
                    clock: BoardClock::IDEAL,
                    link: LinkFaultConfig::PERFECT,
                    disturbances: vec![],
                    seed: 100 + i as u64,
                    autostart: false,
                    fusion: ubk_core::fusion::FusionConfig::DEFAULT,
                    per_sensor_errors: None,
                })
                .unwrap()
            })
            .collect();
        let paths: Vec<_> = (0..boards.len())
            .map(|i| dir.join(format!("board{i}")))
            .collect();
        let mut ports: Vec<PtyPort> = paths
            .iter()
            .map(|p| PtyPort::open(Some(p)).unwrap())
            .collect();
        let offsets_rad_s = std::sync::Arc::new(std::sync::Mutex::new(vec![
            ubk_core::types::Vec3::zeros();
            boards.len()
        ]));
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let thread = {
            let (offsets, stop) = (offsets_rad_s.clone(), stop.clone());
            std::thread::spawn(move || {
                let start = Instant::now();
                let mut ticks = 0u64;
                let mut due = Vec::new();
                let mut buf = [0u8; 256];
                for b in boards.iter_mut() {
                    b.announce(0.0);
                }
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    let now = start.elapsed().as_secs_f64();
                    while ticks as f64 * SENSOR_PERIOD_SECS <= now {
                        let t = ticks as f64 * SENSOR_PERIOD_SECS;
                        for (i, (board, segment)) in boards.iter_mut().zip(Segment::ALL).enumerate()
                        {
                            let mut imu = rest.imu[segment];
                            if trembling == Some(i) {
                                let (amplitude, hz) = TREMBLE;
                                let phase = std::f64::consts::TAU * hz * t;
                                let angle = amplitude * phase.sin();
                                let rate = amplitude * std::f64::consts::TAU * hz * phase.cos();
                                let turn =
                                    ubk_core::so3::exp_quat(&(ubk_core::types::Vec3::z() * angle));
                                imu.world_from_sensor *= turn;
                                imu.specific_force_in_sensor_m_s2 =
                                    turn.inverse() * imu.specific_force_in_sensor_m_s2;
                                imu.omega_in_sensor_rad_s = ubk_core::types::Vec3::z() * rate;
                            }
                            // The gyro's bias: what the sensor adds to the true rate.
                            imu.omega_in_sensor_rad_s += bias_rad_s[i];
                            board.tick(&imu, t);
                        }
                        ticks += 1;
                    }
                    for (board, port) in boards.iter_mut().zip(ports.iter_mut()) {
                        loop {
                            let n = port.read_nonblocking(&mut buf);
                            if n == 0 {
                                break;
                            }
                            board.receive(&buf[..n], now);
                        }
                        board.take_due(now, &mut due);
                        for o in due.drain(..) {
                            port.write_nonblocking(&o.bytes);
                        }
                    }
                    if let Ok(mut o) = offsets.lock() {
                        for (slot, board) in o.iter_mut().zip(&boards) {
                            *slot = board.gyro_offset_rad_s();
                        }
                    }
                    std::thread::sleep(Duration::from_millis(2));
                }
                for p in ports {
                    p.vanish();
                }
            })
        };
        Self {
            paths,
            offsets_rad_s,
            stop,
            thread: Some(thread),
        }
    }

    fn offsets_rad_s(&self) -> Vec<ubk_core::types::Vec3> {
        self.offsets_rad_s.lock().unwrap().clone()
    }
}

impl Drop for BiasRig {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn session_on(paths: &[std::path::PathBuf]) -> LiveSession {
    let ports = paths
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

/// Calibrates in the neutral pose over `hold_secs` and waits for the pose result and every
/// board's gyro-bias answer (or the deadline).
fn calibrate_and_wait(
    session: &LiveSession,
    hold_secs: f64,
) -> (CalibrationState, Vec<Option<GyroBiasOutcome>>) {
    session
        .calibrate(CalibrationPose::Neutral, hold_secs)
        .unwrap();
    let start = Instant::now();
    loop {
        let _ = session.drain_frames();
        let state = session.calibration();
        let outcomes: Vec<_> = session.boards().iter().map(|b| b.gyro_bias).collect();
        let answered = outcomes.iter().all(|o| o.is_some_and(|o| o.is_final()));
        let posed = matches!(
            state,
            CalibrationState::Done(_) | CalibrationState::Failed(_)
        );
        if (answered && posed) || start.elapsed().as_secs_f64() > hold_secs + 10.0 {
            return (state, outcomes);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A distinct bias per board, 2–4°/s per axis (a few ADC counts of the LPY5150AL).
fn known_biases() -> Vec<ubk_core::types::Vec3> {
    (0..6)
        .map(|i| {
            let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
            let k = 1.0 + 0.2 * i as f64;
            ubk_core::types::Vec3::new(2.0 * sign, -1.6 * k, 1.8 * sign * k).map(f64::to_radians)
        })
        .collect()
}

#[test]
fn a_live_calibration_has_every_board_measure_its_gyro_bias() {
    let _serial = one_at_a_time();
    let biases = known_biases();
    let rig = BiasRig::spawn("gyro-bias", biases.clone(), None);
    let session = session_on(&rig.paths);
    let _ = collect(&session, 1.0);
    assert!(
        session.boards().iter().all(|b| b.gyro_bias.is_none()),
        "nothing is asked before a calibration"
    );
    let (state, outcomes) = calibrate_and_wait(&session, 1.5);
    assert!(matches!(state, CalibrationState::Done(_)), "{state:?}");
    assert_eq!(outcomes, vec![Some(GyroBiasOutcome::Acked); 6]);
    // Each board now subtracts what it measured: the simulated bias, to within half a count
    // of the 12-bit ADC (the ideal sensors here have no noise to average the rounding away).
    let half_count = 0.5 * ubk_sim::sensors::Lpy5150al::lsb_rad_s() + 1e-9;
    let mut worst = 0.0_f64;
    for (i, (applied, simulated)) in rig.offsets_rad_s().iter().zip(&biases).enumerate() {
        let error = (applied - simulated).amax();
        worst = worst.max(error);
        assert!(
            error <= half_count,
            "board {i}: applied {applied:?} vs simulated {simulated:?} rad/s"
        );
    }
    eprintln!(
        "gyro bias applied vs simulated: worst axis error {:.3} deg/s (half an ADC count: {:.3})",
        worst.to_degrees(),
        half_count.to_degrees()
    );
    session.stop();
}

#[test]
fn a_board_that_moves_during_the_hold_refuses_and_the_pose_still_calibrates() {
    let _serial = one_at_a_time();
    // Half the biases: the trembling board's fused orientation turns with its bias and the
    // tremble together, and the host must still see a subject holding still.
    let biases = known_biases().into_iter().map(|b| 0.5 * b).collect();
    let rig = BiasRig::spawn("gyro-bias-moving", biases, Some(3));
    let session = session_on(&rig.paths);
    let _ = collect(&session, 1.0);
    let (state, outcomes) = calibrate_and_wait(&session, 1.5);
    assert!(
        matches!(&state, CalibrationState::Done(r) if r.still),
        "the pose calibrates all the same: {state:?}"
    );
    for (i, o) in outcomes.iter().enumerate() {
        let expected = if i == 3 {
            GyroBiasOutcome::Refused(ubk_proto::NackReason::NotAtRest)
        } else {
            GyroBiasOutcome::Acked
        };
        assert_eq!(*o, Some(expected), "board {i}");
    }
    assert_eq!(
        rig.offsets_rad_s()[3],
        ubk_core::types::Vec3::zeros(),
        "the refusing board keeps its previous (zero) offset"
    );
    session.stop();
}

#[test]
fn realistic_boards_at_rest_all_accept_the_gyro_bias_capture() {
    let _serial = one_at_a_time();
    // Realistic sensors, clocks and link timing; a loss-free link so that no ack can be lost
    // (a lost ack is reported as "no answer", which this test is not about).
    let mut config = RigConfig::realistic(MotionScript::ArmStill, 21);
    config.link = LinkFaultConfig {
        frame_loss_prob: 0.0,
        byte_corrupt_prob: 0.0,
        ..LinkFaultConfig::BLUETOOTH
    };
    let rig = PtyRig::spawn(config, &temp_dir("gyro-bias-realistic")).unwrap();
    let session = serial_session(&rig);
    let _ = collect(&session, 0.6);
    // Inside the script's static window (its first STATIC_SECS).
    let (state, outcomes) = calibrate_and_wait(&session, 1.2);
    assert!(matches!(state, CalibrationState::Done(_)), "{state:?}");
    assert_eq!(outcomes, vec![Some(GyroBiasOutcome::Acked); 6]);
    session.stop();
    rig.stop();
}
