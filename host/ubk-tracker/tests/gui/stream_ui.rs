//! The "Stream VMC" switch, clicked in the Record tab: datagrams reach a localhost socket.
#![allow(clippy::unwrap_used)] // test helpers: a failure should stop the test

use egui::accesskit::Role;
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use std::time::{Duration, Instant};
use ubk_tracker::app::{RunOptions, Tab, TrackerApp};
use ubk_tracker::settings::Settings;

#[test]
fn ticking_stream_vmc_sends_to_the_address_typed() {
    let socket = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    socket.set_nonblocking(true).unwrap();
    let ctx = egui::Context::default();
    let mut app = TrackerApp::new(&ctx, Settings::default(), RunOptions::default()).unwrap();
    app.set_tab(Tab::Record);
    app.stream_mut().target = socket.local_addr().unwrap().to_string();
    let mut h = Harness::builder()
        .with_size(egui::vec2(1280.0, 800.0))
        .build_ui_state(|ui, app: &mut TrackerApp| app.show(ui), app);
    h.step();
    h.get_by_role_and_label(Role::CheckBox, "Stream VMC to")
        .click();
    h.step();
    assert!(h.state().stream().is_on(), "{:?}", h.state().stream().error);
    let start = Instant::now();
    let mut buf = [0u8; 2048];
    let mut received = 0;
    while received < 5 {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "no datagrams; messages {:?}",
            h.state().messages()
        );
        h.step();
        std::thread::sleep(Duration::from_millis(20));
        while let Ok((n, _)) = socket.recv_from(&mut buf) {
            assert!(is_bundle(&buf[..n]));
            received += 1;
        }
    }
    h.step();
    assert!(
        h.state()
            .stream()
            .status_line()
            .is_some_and(|l| l.contains("sent"))
    );
    h.get_by_role_and_label(Role::CheckBox, "Stream VMC to")
        .click();
    h.step();
    assert!(!h.state().stream().is_on());
}

/// An OSC bundle starts with `#bundle\0` (decoding is tested in ubk-host).
fn is_bundle(bytes: &[u8]) -> bool {
    bytes.starts_with(b"#bundle\0")
}
