//! `ubk stream`: the simulator streamed as VMC to a localhost socket, decoded with rosc; and
//! its address errors.

use std::net::UdpSocket;
use std::process::Command;
use std::time::{Duration, Instant};

const UBK: &str = env!("CARGO_BIN_EXE_ubk");

#[test]
fn streams_the_simulator_as_vmc_and_reports_what_it_sent() {
    let socket = UdpSocket::bind("127.0.0.1:0").expect("bind a localhost socket");
    socket
        .set_read_timeout(Some(Duration::from_millis(100)))
        .expect("read timeout");
    let addr = socket.local_addr().expect("local address");
    let mut child = Command::new(UBK)
        .args(["stream", "--simulate", "a", "--secs", "2", "--vmc"])
        .arg(addr.to_string())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("run ubk stream");
    let mut received = 0u64;
    let mut buf = vec![0u8; 65536];
    let deadline = Instant::now() + Duration::from_secs(60);
    while child.try_wait().expect("child status").is_none() && Instant::now() < deadline {
        if let Ok((n, _)) = socket.recv_from(&mut buf) {
            let (rest, packet) = rosc::decoder::decode_udp(&buf[..n]).expect("parses");
            assert!(rest.is_empty());
            let rosc::OscPacket::Bundle(bundle) = packet else {
                panic!("expected a bundle");
            };
            let bones = bundle
                .content
                .iter()
                .filter(
                    |p| matches!(p, rosc::OscPacket::Message(m) if m.addr == "/VMC/Ext/Bone/Pos"),
                )
                .count();
            assert_eq!(bones, 7);
            received += 1;
        }
    }
    // Whatever is still queued on the socket.
    while let Ok((_n, _)) = socket.recv_from(&mut buf) {
        received += 1;
    }
    let out = child.wait_with_output().expect("ubk stream output");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let last = stdout.lines().last().expect("a summary");
    let json: serde_json::Value = serde_json::from_str(last).expect("last line is JSON");
    assert_eq!(json["datagrams_sent"].as_u64(), Some(received), "{last}");
    let rate = json["rate_hz"].as_f64().expect("rate");
    assert!((54.0..=66.0).contains(&rate), "{last}");
    assert!(
        json["latency_ms_median"]
            .as_f64()
            .is_some_and(f64::is_finite)
    );
    println!("{last}");
}

#[test]
fn an_unresolvable_address_is_one_line_naming_it_and_fails() {
    let out = Command::new(UBK)
        .args([
            "stream",
            "--simulate",
            "a",
            "--secs",
            "1",
            "--vmc",
            "not-a-host.invalid:39539",
        ])
        .output()
        .expect("run ubk stream");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(
        stderr.starts_with("ubk: not-a-host.invalid:39539: cannot resolve"),
        "{stderr}"
    );
    assert!(out.stdout.is_empty());
}

#[test]
fn smooth_lag_streams_and_states_its_added_latency() {
    let socket = UdpSocket::bind("127.0.0.1:0").expect("bind a localhost socket");
    let addr = socket.local_addr().expect("local address");
    let out = Command::new(UBK)
        .args([
            "stream",
            "--simulate",
            "a",
            "--secs",
            "1",
            "--smooth-lag",
            "4",
            "--osc",
        ])
        .arg(addr.to_string())
        .output()
        .expect("run ubk stream");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // 4 frames at the pipeline's 200 Hz.
    assert!(
        stdout.contains("live smoother: fixed lag of 4 frames, adds 20.0 ms"),
        "{stdout}"
    );
    let json: serde_json::Value =
        serde_json::from_str(stdout.lines().last().expect("a summary")).expect("JSON");
    assert_eq!(json["smooth_lag_frames"].as_u64(), Some(4));
    assert_eq!(json["smooth_added_latency_ms"].as_f64(), Some(20.0));
    assert!(json["datagrams_sent"].as_u64().is_some_and(|n| n > 0));
}

#[test]
fn a_smooth_lag_too_long_is_refused_in_one_line() {
    let out = Command::new(UBK)
        .args([
            "stream",
            "--simulate",
            "a",
            "--secs",
            "1",
            "--smooth-lag",
            "99",
            "--osc",
        ])
        .arg("127.0.0.1:9")
        .output()
        .expect("run ubk stream");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("--smooth-lag must be 0–32 frames, got 99"),
        "{stderr}"
    );
}
