//! The live stream end to end: six virtual boards → live session → VMC over UDP to a
//! localhost socket, decoded with rosc's decoder (a parser we did not write). Checks every
//! datagram parses as one bundle of OK, T, Root and the seven bones with the right types,
//! the rate (±10 %), and that the bones turned back into ubk's frame are the solver's
//! `world_from_segment` of the frame sent. Prints the added latency (not asserted).

use rosc::{OscMessage, OscPacket, OscType};
use std::net::UdpSocket;
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};
use ubk_core::model::{BodyModel, Segment, SegmentMap};
use ubk_core::types::Quat;
use ubk_host::live::{LiveSession, SourceConfig};
use ubk_host::pipeline::BodyFrame;
use ubk_host::stream::unity::world_from_heading;
use ubk_host::stream::vmc::{BONE_NAMES, world_from_segment_of_bones};
use ubk_host::stream::{StreamConfig, StreamFormat, StreamSender, StreamStats, resolve_target};
use ubk_sim::motion::MotionScript;

/// Seconds of streaming measured.
const STREAM_SECS: f64 = 3.0;

/// Every datagram received, with its arrival time.
type Received = Vec<(Instant, Vec<u8>)>;

/// Receives datagrams on a localhost socket until `stop` says so.
fn receiver() -> (
    std::net::SocketAddr,
    Arc<Mutex<bool>>,
    std::thread::JoinHandle<Received>,
) {
    let socket = UdpSocket::bind("127.0.0.1:0").expect("bind a localhost socket");
    socket
        .set_read_timeout(Some(Duration::from_millis(50)))
        .expect("read timeout");
    let addr = socket.local_addr().expect("local address");
    let stop = Arc::new(Mutex::new(false));
    let stop_rx = stop.clone();
    let handle = std::thread::spawn(move || {
        let mut got = Vec::new();
        let mut buf = vec![0u8; 65536];
        while !*stop_rx.lock().expect("stop flag") {
            if let Ok((n, _)) = socket.recv_from(&mut buf) {
                got.push((Instant::now(), buf[..n].to_vec()));
            }
        }
        got
    });
    (addr, stop, handle)
}

/// Runs the simulator for [`STREAM_SECS`] after its first frame, publishing every newest
/// frame to `sender`; returns every frame published.
fn feed(sender: &StreamSender) -> Vec<BodyFrame> {
    let session = LiveSession::start(
        SourceConfig::Simulator {
            script: MotionScript::ForearmRaise,
            seed: 7,
        },
        BodyModel::default(),
    )
    .expect("simulator session");
    let woken = Arc::new((Mutex::new(false), Condvar::new()));
    let w = woken.clone();
    session.set_waker(Box::new(move || {
        if let Ok(mut flag) = w.0.lock() {
            *flag = true;
            w.1.notify_one();
        }
    }));
    let mut published = Vec::new();
    let mut started: Option<Instant> = None;
    let deadline = Instant::now() + Duration::from_secs(20);
    while started.is_none_or(|s| s.elapsed().as_secs_f64() < STREAM_SECS) {
        assert!(Instant::now() < deadline, "the simulator solved no frame");
        {
            let (lock, cv) = &*woken;
            let mut flag = lock.lock().expect("waker flag");
            if !*flag {
                flag = cv
                    .wait_timeout(flag, Duration::from_millis(20))
                    .expect("waker wait")
                    .0;
            }
            *flag = false;
        }
        if let Some(frame) = session.drain_frames().pop() {
            sender.publish(frame);
            started.get_or_insert_with(Instant::now);
            published.push(frame);
        }
    }
    session.stop();
    published
}

fn floats(args: &[OscType]) -> Vec<f64> {
    args.iter()
        .map(|a| match a {
            OscType::Float(f) => f64::from(*f),
            other => panic!("expected a float, got {other:?}"),
        })
        .collect()
}

/// One decoded datagram: the messages of its bundle.
fn messages(bytes: &[u8]) -> Vec<OscMessage> {
    let (rest, packet) = rosc::decoder::decode_udp(bytes).expect("every datagram parses");
    assert!(rest.is_empty(), "trailing bytes after the bundle");
    let OscPacket::Bundle(bundle) = packet else {
        panic!("expected a bundle");
    };
    assert_eq!((bundle.timetag.seconds, bundle.timetag.fractional), (0, 1));
    bundle
        .content
        .into_iter()
        .map(|p| match p {
            OscPacket::Message(m) => m,
            OscPacket::Bundle(_) => panic!("nested bundle"),
        })
        .collect()
}

fn print_latency(label: &str, stats: &StreamStats) {
    let ms = |v: Option<f64>| v.map_or(f64::NAN, |s| s * 1e3);
    println!(
        "{label}: sent {}, failed {}, rate {:.2} Hz, added latency median {:.3} ms, p99 {:.3} ms",
        stats.sent,
        stats.failed,
        stats.rate_hz().unwrap_or(f64::NAN),
        ms(stats.latency_median_secs()),
        ms(stats.latency_p99_secs())
    );
}

#[test]
fn vmc_stream_from_the_simulator_parses_keeps_its_rate_and_carries_the_solved_pose() {
    let (addr, stop, handle) = receiver();
    let sender = StreamSender::start(StreamConfig::vmc(addr)).expect("sender");
    let published = feed(&sender);
    std::thread::sleep(Duration::from_millis(100));
    let stats = sender.stop();
    *stop.lock().expect("stop flag") = true;
    let datagrams = handle.join().expect("receiver thread");
    print_latency("vmc", &stats);

    assert_eq!(stats.failed, 0);
    assert_eq!(datagrams.len() as u64, stats.sent, "every datagram arrived");
    assert!(datagrams.len() > 100, "only {} datagrams", datagrams.len());
    let span = datagrams[datagrams.len() - 1]
        .0
        .duration_since(datagrams[0].0)
        .as_secs_f64();
    let rate = (datagrams.len() - 1) as f64 / span;
    assert!((54.0..=66.0).contains(&rate), "received at {rate:.2} Hz");

    let mut heading: Option<Quat> = None;
    let mut checked = 0;
    for (_, bytes) in &datagrams {
        let msgs = messages(bytes);
        let addrs: Vec<&str> = msgs.iter().map(|m| m.addr.as_str()).collect();
        let mut expected = vec!["/VMC/Ext/OK", "/VMC/Ext/T", "/VMC/Ext/Root/Pos"];
        expected.extend([&"/VMC/Ext/Bone/Pos"; 7]);
        assert_eq!(addrs, expected);
        assert!(msgs[0].args.iter().all(|a| matches!(a, OscType::Int(_))));
        assert_eq!(msgs[0].args.first(), Some(&OscType::Int(1)));
        let t = floats(&msgs[1].args);
        assert_eq!(msgs[2].args.first(), Some(&OscType::String("root".into())));
        assert_eq!(
            floats(&msgs[2].args[1..]),
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
        );
        let mut rotations = [[0.0; 4]; 7];
        for (i, (m, name)) in msgs[3..].iter().zip(BONE_NAMES).enumerate() {
            assert_eq!(m.args.first(), Some(&OscType::String(name.into())));
            let v = floats(&m.args[1..]);
            assert_eq!(v.len(), 7, "{name}: position and rotation");
            assert!(v.iter().all(|x| x.is_finite()));
            rotations[i] = [v[3], v[4], v[5], v[6]];
        }
        // The frame this datagram carries: the published one with the same time as f32.
        let Some(frame) = published.iter().find(|f| f.t_secs as f32 as f64 == t[0]) else {
            panic!("no published frame at t = {}", t[0]);
        };
        // The sender took its heading frame from the first frame it sent.
        let h = *heading.get_or_insert_with(|| {
            world_from_heading(&frame.pose.world_from_segment[Segment::Pelvis])
        });
        let back: SegmentMap<Quat> = world_from_segment_of_bones(&h, &rotations);
        for s in Segment::ALL {
            let err = back[s].angle_to(&frame.pose.world_from_segment[s]);
            assert!(err < 1e-6, "{s:?} at t = {}: {err:e} rad", frame.t_secs);
        }
        checked += 1;
    }
    assert_eq!(checked, datagrams.len());
}

#[test]
fn plain_osc_carries_every_joint_by_name() {
    let (addr, stop, handle) = receiver();
    let mut config = StreamConfig::vmc(addr);
    config.format = StreamFormat::Osc;
    config.rate_hz = 100.0;
    let sender = StreamSender::start(config).expect("sender");
    let model = BodyModel::default();
    let mut joints = ubk_core::kinematics::JointVariables::ZERO;
    joints.elbow_rad.right = 1.0;
    joints.shoulder.left = ubk_core::types::Vec3::new(0.2, -0.3, 0.1);
    let frame = BodyFrame::exact(2.5, &model, &Quat::identity(), &joints);
    sender.publish(frame);
    let start = Instant::now();
    while sender.stats().sent == 0 && start.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(50));
    let stats = sender.stop();
    *stop.lock().expect("stop flag") = true;
    let datagrams = handle.join().expect("receiver thread");
    // One frame published: one datagram, however many ticks passed.
    assert_eq!((stats.sent, datagrams.len()), (1, 1));
    let msgs = messages(&datagrams[0].1);
    let addrs: Vec<String> = msgs.iter().map(|m| m.addr.clone()).collect();
    assert_eq!(addrs, ubk_host::stream::osc::addresses());
    let value = |addr: &str| {
        let m = msgs.iter().find(|m| m.addr == addr).expect("address sent");
        floats(&m.args)[0]
    };
    assert_eq!(value("/ubk/t"), 2.5);
    assert!((value("/ubk/joint/elbow_flexion_r_deg") - 1.0f64.to_degrees()).abs() < 1e-4);
    assert!((value("/ubk/joint/shoulder_l_y_rad") + 0.3).abs() < 1e-7);
    assert_eq!(value("/ubk/joint/elbow_l_rad"), 0.0);
    let tracking = msgs
        .iter()
        .find(|m| m.addr == "/ubk/tracking")
        .expect("sent");
    assert_eq!(tracking.args, [OscType::Int(1)]);
}

#[test]
fn a_bad_address_or_rate_is_one_clear_error_naming_it() {
    let e = resolve_target("no-such-host.invalid:39539").expect_err("unresolvable");
    assert!(
        e.to_string().starts_with("no-such-host.invalid:39539: "),
        "{e}"
    );
    let e = resolve_target("127.0.0.1").expect_err("no port");
    assert!(e.to_string().starts_with("127.0.0.1: "), "{e}");
    let mut config = StreamConfig::vmc(resolve_target("127.0.0.1:39539").expect("resolves"));
    config.rate_hz = 0.0;
    assert!(StreamSender::start(config).is_err());
}
