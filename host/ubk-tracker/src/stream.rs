//! The "Stream VMC" switch: a [`StreamSender`] fed with the newest frame the UI polled.
//!
//! The sender runs on its own thread (`ubk_host::stream::sender`): the UI hands it each
//! frame batch's newest frame and never waits for the network.

use ubk_core::model::BodyModel;
use ubk_host::pipeline::BodyFrame;
use ubk_host::stream::sender::VMC_DEFAULT_PORT;
use ubk_host::stream::{StreamConfig, StreamSender, StreamStats, resolve_target};

/// The switch's state.
pub struct StreamSwitch {
    /// Where to send, `HOST:PORT` as typed.
    pub target: String,
    /// Why the last start failed, or the sender's last send error.
    pub error: Option<String>,
    sender: Option<StreamSender>,
}

impl Default for StreamSwitch {
    fn default() -> Self {
        Self {
            target: format!("127.0.0.1:{VMC_DEFAULT_PORT}"),
            error: None,
            sender: None,
        }
    }
}

impl StreamSwitch {
    /// Streaming now.
    pub fn is_on(&self) -> bool {
        self.sender.is_some()
    }

    /// Starts (VMC at 60 Hz to [`StreamSwitch::target`], rest offsets from `model` and
    /// `body_height_m`) or stops the stream. A start that fails leaves it off, with
    /// [`StreamSwitch::error`] naming the address.
    pub fn set_on(&mut self, on: bool, model: &BodyModel, body_height_m: f64) {
        if !on {
            self.sender = None;
            return;
        }
        if self.sender.is_some() {
            return;
        }
        let started = resolve_target(self.target.trim()).and_then(|target| {
            StreamSender::start(StreamConfig {
                model: *model,
                body_height_m,
                ..StreamConfig::vmc(target)
            })
        });
        match started {
            Ok(sender) => {
                self.error = None;
                self.sender = Some(sender);
            }
            Err(e) => self.error = Some(e.to_string()),
        }
    }

    /// Hands the newest frame to the sender (if on).
    pub fn publish(&mut self, frame: &BodyFrame, calibrated: bool) {
        if let Some(sender) = &self.sender {
            sender.set_calibrated(calibrated);
            sender.publish(*frame);
        }
    }

    /// The sender's counters, while on.
    pub fn stats(&self) -> Option<StreamStats> {
        let stats = self.sender.as_ref()?.stats();
        Some(stats)
    }

    /// One line for the panel: rate, counts and latency, or the error.
    pub fn status_line(&self) -> Option<String> {
        let stats = self.stats()?;
        let latency = stats
            .latency_median_secs()
            .map_or(String::new(), |s| format!(", +{:.2} ms", s * 1e3));
        Some(format!(
            "{:.1} Hz, {} sent, {} failed{latency}",
            stats.rate_hz().unwrap_or(0.0),
            stats.sent,
            stats.failed
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};
    use ubk_core::types::Quat;

    #[test]
    fn a_bad_address_leaves_the_switch_off_with_an_error_naming_it() {
        let mut s = StreamSwitch {
            target: "nowhere".into(),
            ..StreamSwitch::default()
        };
        s.set_on(true, &BodyModel::default(), 1.75);
        assert!(!s.is_on());
        assert!(
            s.error
                .as_deref()
                .is_some_and(|e| e.starts_with("nowhere: "))
        );
    }

    #[test]
    fn on_it_sends_the_published_frames_to_localhost() {
        let socket = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
        socket
            .set_read_timeout(Some(Duration::from_secs(2)))
            .expect("timeout");
        let mut s = StreamSwitch {
            target: socket.local_addr().expect("addr").to_string(),
            ..StreamSwitch::default()
        };
        let model = BodyModel::default();
        s.set_on(true, &model, 1.75);
        assert!(s.is_on(), "{:?}", s.error);
        let joints = ubk_core::kinematics::JointVariables::ZERO;
        let frame = BodyFrame::exact(1.0, &model, &Quat::identity(), &joints);
        s.publish(&frame, true);
        let mut buf = [0u8; 2048];
        let (n, _) = socket.recv_from(&mut buf).expect("a datagram");
        assert!(is_bundle(&buf[..n]));
        let start = Instant::now();
        while s.stats().is_some_and(|st| st.sent == 0) && start.elapsed().as_secs() < 2 {
            std::thread::sleep(Duration::from_millis(5));
        }
        assert!(s.status_line().is_some_and(|l| l.contains("1 sent")));
        s.set_on(false, &model, 1.75);
        assert!(!s.is_on() && s.status_line().is_none());
    }

    /// An OSC bundle starts with `#bundle\0` (the decoding is tested in ubk-host).
    fn is_bundle(bytes: &[u8]) -> bool {
        bytes.starts_with(b"#bundle\0")
    }
}
