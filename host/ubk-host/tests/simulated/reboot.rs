//! A board that reboots mid-take (its clock restarts) must not corrupt the rest of an offline
//! solve: the frames after the restart solve as if the recording had started there.

use ubk_core::model::{BodyModel, Segment, SegmentMap, Side};
use ubk_core::types::{Quat, Vec3};
use ubk_host::capture::{Capture, Chunk};
use ubk_host::offline::solve_capture;
use ubk_host::pipeline::BodyFrame;
use ubk_host::port_event::{CaptureEvent, PortEventKind};
use ubk_host::timeline::slerp;
use ubk_sim::motion::MotionScript;
use ubk_sim::rig::{OfflineRun, RigConfig};

/// Seconds between the first run's last frame and the rebooted boards' first one.
const OUTAGE_SECS: f64 = 1.0;

fn run(seed: u64, secs: f64) -> Capture {
    let config = RigConfig::realistic(MotionScript::ForearmRaise, seed);
    let run = OfflineRun::generate(&config, Some(secs)).expect("simulated run");
    Capture::from_simulation(&run)
}

fn shifted(capture: &Capture, by_secs: f64) -> Vec<Chunk> {
    capture
        .chunks
        .iter()
        .map(|c| Chunk {
            arrival_secs: c.arrival_secs + by_secs,
            ..c.clone()
        })
        .collect()
}

/// The reference's pose at `t`: every joint's rotation (parent → child, slerped) and the
/// wrists (lerped); the two solves' tick grids differ in phase by up to one tick.
fn reference_at(reference: &[BodyFrame], t: f64) -> Option<(SegmentMap<Quat>, [Vec3; 2])> {
    let i = reference.partition_point(|f| f.t_secs < t);
    let (a, b) = (reference.get(i.checked_sub(1)?)?, reference.get(i)?);
    let w = (t - a.t_secs) / (b.t_secs - a.t_secs).max(1e-9);
    let (ja, jb) = (joint_rotations(a), joint_rotations(b));
    let joints = SegmentMap::from_fn(|s| slerp(&ja[s], &jb[s], w));
    let wrist = |side| {
        let (pa, pb) = (a.pose.wrist_in_world_m[side], b.pose.wrist_in_world_m[side]);
        pa + (pb - pa) * w
    };
    Some((joints, [wrist(Side::Right), wrist(Side::Left)]))
}

/// Every segment's rotation from its parent (the pelvis: from the world).
fn joint_rotations(f: &BodyFrame) -> SegmentMap<Quat> {
    let world_from = f.world_from_segment();
    SegmentMap::from_fn(|s| match s.parent() {
        Some(p) => world_from[p].inverse() * world_from[s],
        None => world_from[s],
    })
}

fn check(with_events: bool) {
    let before = run(3, 8.0);
    let after = run(4, 8.0);
    let restart_secs = before.duration_secs() + OUTAGE_SECS;
    let after_chunks = shifted(&after, restart_secs);
    let mut joined = Capture {
        ports: before.ports.clone(),
        chunks: before.chunks.clone(),
        ..Capture::default()
    };
    if with_events {
        let n = joined.chunks.len();
        for port in 0..joined.ports.len() {
            for (t, kind) in [
                (
                    before.duration_secs() + 0.1,
                    PortEventKind::Disconnected("gone".into()),
                ),
                (restart_secs - 0.01, PortEventKind::Connected),
            ] {
                joined.events.push(CaptureEvent {
                    port,
                    arrival_secs: t,
                    before_chunk: n,
                    kind,
                });
            }
        }
    }
    joined.chunks.extend(after_chunks.iter().cloned());
    let reference_capture = Capture {
        ports: before.ports.clone(),
        chunks: after_chunks,
        ..Capture::default()
    };
    // The boards as the virtual subject wears them, as a live simulator session starts.
    let model = BodyModel::from_height(1.75).expect("model");
    let nominal = ubk_sim::subject::nominal_placements(&model);
    let model = model.with_mounts(nominal.map(|_, p| p.segment_from_sensor));
    let (frames, _) = solve_capture(&joined, &model, None, &mut |_| {});
    let (reference, _) = solve_capture(&reference_capture, &model, None, &mut |_| {});
    // The reference's own first two ticks sit on the edge of its data (the first sample of
    // each board, held), where the two solves may differ for 10 ms; compare from 50 ms on.
    let settled = reference.first().expect("reference frames").t_secs + 0.05;
    let (mut worst_rad, mut worst_m, mut compared) = (0.0f64, 0.0f64, 0);
    for f in frames.iter().filter(|f| f.t_secs >= settled) {
        let Some((joints, wrists)) = reference_at(&reference, f.t_secs) else {
            continue;
        };
        let mine = joint_rotations(f);
        for s in Segment::ALL {
            worst_rad = worst_rad.max(mine[s].angle_to(&joints[s]));
        }
        for (k, side) in [Side::Right, Side::Left].into_iter().enumerate() {
            worst_m = worst_m.max((f.pose.wrist_in_world_m[side] - wrists[k]).norm());
        }
        compared += 1;
    }
    assert!(compared > 1000, "only {compared} frames after the restart");
    eprintln!(
        "after the restart ({compared} frames): {:.3}°, {:.3} cm",
        worst_rad.to_degrees(),
        100.0 * worst_m
    );
    assert!(
        worst_rad.to_degrees() < 0.5 && worst_m < 0.005,
        "after the restart: {:.2}° and {:.2} cm off the solve of the restarted records alone",
        worst_rad.to_degrees(),
        100.0 * worst_m
    );
    // Inside the outage nothing is presented as measured.
    assert!(
        frames
            .iter()
            .filter(|f| f.t_secs > before.duration_secs() + 0.2 && f.t_secs < restart_secs - 0.05)
            .all(BodyFrame::any_gap)
    );
}

#[test]
fn a_board_clock_restart_without_a_reconnect_solves_as_a_fresh_start() {
    check(false);
}

#[test]
fn a_reboot_with_its_reconnect_events_solves_as_a_fresh_start() {
    check(true);
}

#[test]
fn frames_after_a_silence_stay_on_the_same_time_grid() {
    let mut capture = run(5, 8.0);
    // Every board silent from 3 s to 6 s, as in a link drop of all six.
    capture
        .chunks
        .retain(|c| c.arrival_secs < 3.0 || c.arrival_secs > 6.0);
    let model = BodyModel::from_height(1.75).expect("model");
    let (frames, _) = solve_capture(&capture, &model, None, &mut |_| {});
    let t0 = frames.first().expect("frames").t_secs;
    let period = 1.0 / ubk_host::ingest::IngestConfig::default().rate_hz;
    assert!(frames.iter().any(|f| f.t_secs > 6.5));
    for f in &frames {
        let steps = (f.t_secs - t0) / period;
        assert!(
            (steps - steps.round()).abs() < 1e-6,
            "frame at {:.6} s is {:.3} steps from the grid of the first frame",
            f.t_secs,
            steps - steps.round()
        );
    }
}
