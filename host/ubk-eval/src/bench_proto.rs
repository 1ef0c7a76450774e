//! `ubk bench proto`: wire-protocol throughput, frame sizes and the link budget.
//!
//! Builds one board's realistic stream (an orientation sample and a raw sample per tick,
//! a status every 200 ticks), then times the frame encoder over it and the streaming
//! decoder over its bytes in 4 KiB chunks (as a serial read delivers them) and byte by
//! byte. Also measures the quaternion packing error over pseudo-random rotations, and
//! prints the 115,200-baud link budget from the encoder's actual frame lengths.
//!
//! Throughputs are computed from the time the benchmark thread spent on a CPU (the
//! thread CPU clock), so other processes competing for the cores do not deflate them; the wall
//! time figure for decoding is printed too. Best of `--passes` runs.
//!
//! Prints a table, then one JSON object as the last line. Run it with `--release`.

use std::hint::black_box;
use std::time::Instant;

use anyhow::{Context, bail};
use ubk_proto::{
    Decoder, MAX_FRAME_LEN, Message, PackedQuaternion, Quaternion, RawSample, Sample, SampleFlags,
    Status, encode_frame, frame_len,
};

/// Arguments of `ubk bench proto`.
#[derive(clap::Args)]
pub struct Args {
    /// Ticks (sample + raw pairs) in the benchmark stream.
    #[arg(long, default_value_t = 200_000)]
    pub ticks: u32,
    /// Timed passes; the best one is reported (the first also warms the caches).
    #[arg(long, default_value_t = 5)]
    pub passes: usize,
    /// Stream rate for the link budget, Hz.
    #[arg(long, default_value_t = 200)]
    pub rate_hz: u32,
    /// UART baud rate for the link budget (8N1: 10 bits per byte).
    #[arg(long, default_value_t = 115_200)]
    pub baud: u32,
}

/// A small deterministic generator (xorshift64*), so runs are comparable.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Uniform in [−1, 1).
    fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 23) as f32 - 1.0
    }
}

fn random_quaternion(rng: &mut Rng) -> Quaternion {
    loop {
        let q = Quaternion::from_wxyz([rng.unit(), rng.unit(), rng.unit(), rng.unit()]);
        let n2: f32 = q.to_wxyz().iter().map(|v| v * v).sum();
        if n2 > 0.01 && n2 <= 1.0 {
            return q;
        }
    }
}

fn stream_messages(ticks: u32) -> anyhow::Result<Vec<Message>> {
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let mut messages = Vec::with_capacity(ticks as usize * 2 + ticks as usize / 200 + 1);
    for tick in 0..ticks {
        let seq = tick as u8;
        let t_micros = tick.wrapping_mul(5000);
        let world_from_sensor = random_quaternion(&mut rng)
            .pack()
            .context("packing a quaternion")?;
        messages.push(Message::Sample(Sample {
            seq,
            t_micros,
            world_from_sensor,
            flags: SampleFlags::BIAS_CONVERGED,
        }));
        let r = rng.next_u64();
        messages.push(Message::RawSample(RawSample {
            seq,
            t_micros,
            accel: [(r as i16) >> 4, (r >> 16) as i16 >> 4, 256],
            gyro: [
                1526 + (r >> 32) as u16 % 64,
                1526,
                1500 + (r >> 48) as u16 % 64,
            ],
            mag: [
                (r >> 8) as i16 >> 6,
                ((r >> 24) as i16 >> 6).wrapping_neg(),
                400,
            ],
        }));
        if tick % 200 == 0 {
            messages.push(Message::Status(Status {
                t_micros,
                battery_mv: 3700,
                ..Status::default()
            }));
        }
    }
    Ok(messages)
}

fn encode_all(messages: &[Message], out: &mut Vec<u8>) -> anyhow::Result<()> {
    out.clear();
    let mut buf = [0u8; MAX_FRAME_LEN];
    for m in messages {
        let n = encode_frame(m, &mut buf).context("encoding a frame")?;
        out.extend_from_slice(&buf[..n]);
    }
    Ok(())
}

/// Decodes `bytes` in `chunk`-byte reads; returns the messages decoded.
fn decode_chunked(bytes: &[u8], chunk: usize) -> u64 {
    let mut decoder = Decoder::new();
    let mut count = 0u64;
    for mut part in bytes.chunks(chunk) {
        while let Some(result) = decoder.feed(&mut part) {
            if let Ok(m) = result {
                black_box(&m);
                count += 1;
            }
        }
    }
    count
}

fn decode_bytewise(bytes: &[u8]) -> u64 {
    let mut decoder = Decoder::new();
    let mut count = 0u64;
    for &b in bytes {
        if let Some(Ok(m)) = decoder.push(b) {
            black_box(&m);
            count += 1;
        }
    }
    count
}

/// Time this thread has spent on a CPU, seconds (`CLOCK_THREAD_CPUTIME_ID`); `None` if the
/// clock is unavailable. Unlike wall time it does not count time the scheduler gave to
/// other processes, which matters on a shared 2-core machine.
fn thread_cpu_secs() -> Option<f64> {
    let t = nix::time::clock_gettime(nix::time::ClockId::CLOCK_THREAD_CPUTIME_ID).ok()?;
    Some(t.tv_sec() as f64 + t.tv_nsec() as f64 * 1e-9)
}

/// Best times of `passes` runs of `f`: (wall seconds, on-CPU seconds or wall if unknown).
fn best_secs(
    passes: usize,
    mut f: impl FnMut() -> anyhow::Result<()>,
) -> anyhow::Result<(f64, f64)> {
    let (mut best_wall, mut best_cpu) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..passes.max(1) {
        let cpu_start = thread_cpu_secs();
        let start = Instant::now();
        f()?;
        let wall = start.elapsed().as_secs_f64();
        let cpu = match (cpu_start, thread_cpu_secs()) {
            (Some(a), Some(b)) if b > a => b - a,
            _ => wall,
        };
        best_wall = best_wall.min(wall);
        best_cpu = best_cpu.min(cpu);
    }
    Ok((best_wall, best_cpu))
}

/// Worst and mean rotation error of pack → unpack over `n` rotations, degrees.
fn packing_error_deg(n: usize) -> anyhow::Result<(f64, f64)> {
    let mut rng = Rng(0x0123_4567_89AB_CDEF);
    let (mut worst, mut sum) = (0.0f64, 0.0f64);
    for _ in 0..n {
        let q = random_quaternion(&mut rng);
        let c = q.to_wxyz().map(f64::from);
        let norm = c.iter().map(|v| v * v).sum::<f64>().sqrt();
        let back = q
            .pack()
            .context("packing")?
            .unpack()
            .to_wxyz()
            .map(f64::from);
        let dot: f64 = c.iter().zip(back).map(|(a, b)| a / norm * b).sum();
        let diff = c
            .iter()
            .zip(back)
            .map(|(a, b)| (a / norm - b * dot.signum()).powi(2))
            .sum::<f64>()
            .sqrt();
        let angle = (4.0 * (diff / 2.0).min(1.0).asin()).to_degrees();
        worst = worst.max(angle);
        sum += angle;
    }
    Ok((worst, sum / n.max(1) as f64))
}

/// Refuses a stream, rate or baud rate of zero.
fn check_args(args: &Args) -> anyhow::Result<()> {
    if args.ticks == 0 || args.rate_hz == 0 || args.baud == 0 {
        bail!("--ticks, --rate-hz and --baud must be positive");
    }
    Ok(())
}

/// The codec's best times over the passes, seconds.
struct CodecSecs {
    /// Encoding the whole stream, on-CPU.
    encode: f64,
    /// Decoding in 4 KiB chunks, on-CPU.
    decode: f64,
    /// Decoding in 4 KiB chunks, wall clock.
    decode_wall: f64,
    /// Decoding byte by byte, on-CPU.
    decode_bytewise: f64,
}

/// Times encoding `messages` and decoding their `bytes` both ways, best of `passes`; an
/// error if a decoder does not give back every message.
fn measure_codec(messages: &[Message], bytes: &[u8], passes: usize) -> anyhow::Result<CodecSecs> {
    let (_, encode) = best_secs(passes, || {
        let mut out = Vec::with_capacity(bytes.len());
        encode_all(black_box(messages), &mut out)?;
        black_box(&out);
        Ok(())
    })?;
    let mut decoded = 0;
    let (decode_wall, decode) = best_secs(passes, || {
        decoded = decode_chunked(black_box(bytes), 4096);
        Ok(())
    })?;
    if decoded != messages.len() as u64 {
        bail!("decoded {decoded} of {} messages", messages.len());
    }
    let (_, decode_bytewise) = best_secs(passes, || {
        decoded = decode_bytewise(black_box(bytes));
        Ok(())
    })?;
    if decoded != messages.len() as u64 {
        bail!("byte-wise decoded {decoded} of {} messages", messages.len());
    }
    Ok(CodecSecs {
        encode,
        decode,
        decode_wall,
        decode_bytewise,
    })
}

/// The link budget from the encoder's real frame lengths.
#[derive(Debug, PartialEq)]
struct LinkBudget {
    sample_frame_bytes: usize,
    raw_frame_bytes: usize,
    status_frame_bytes: usize,
    /// The UART's capacity, 8N1 (10 bits a byte), B/s.
    link_bytes_s: f64,
    /// Orientation samples at the rate, % of the link.
    orientation_pct: f64,
    /// Orientation and raw samples at the rate and one status a second, % of the link.
    orientation_raw_pct: f64,
    /// The highest whole rate the link carries with orientation samples only, Hz.
    max_rate_orientation_hz: f64,
    /// The same with orientation and raw samples (and one status a second), Hz.
    max_rate_orientation_raw_hz: f64,
}

impl LinkBudget {
    /// The budget of streaming at `rate_hz` over a `baud` UART.
    fn new(rate_hz: u32, baud: u32) -> Self {
        let sample_msg = Message::Sample(Sample {
            seq: 0,
            t_micros: 0,
            world_from_sensor: PackedQuaternion::IDENTITY,
            flags: SampleFlags::EMPTY,
        });
        let raw_msg = Message::RawSample(RawSample {
            seq: 0,
            t_micros: 0,
            accel: [0; 3],
            gyro: [0; 3],
            mag: [0; 3],
        });
        let status_msg = Message::Status(Status::default());
        let (sample_b, raw_b, status_b) = (
            frame_len(&sample_msg),
            frame_len(&raw_msg),
            frame_len(&status_msg),
        );
        let link_b_s = f64::from(baud) / 10.0;
        let rate = f64::from(rate_hz);
        let orient_b_s = rate * sample_b as f64;
        let full_b_s = rate * (sample_b + raw_b) as f64 + status_b as f64;
        Self {
            sample_frame_bytes: sample_b,
            raw_frame_bytes: raw_b,
            status_frame_bytes: status_b,
            link_bytes_s: link_b_s,
            orientation_pct: 100.0 * orient_b_s / link_b_s,
            orientation_raw_pct: 100.0 * full_b_s / link_b_s,
            max_rate_orientation_hz: (link_b_s / sample_b as f64).floor(),
            max_rate_orientation_raw_hz: ((link_b_s - status_b as f64) / (sample_b + raw_b) as f64)
                .floor(),
        }
    }
}

/// The figures the benchmark prints.
struct Figures {
    /// Frames in the stream.
    frames: usize,
    /// The stream's size, MB.
    mb: f64,
    secs: CodecSecs,
    link: LinkBudget,
    quat_error_worst_deg: f64,
    quat_error_mean_deg: f64,
}

/// Prints the table.
fn print_table(args: &Args, f: &Figures) {
    let frames = f.frames as f64;
    let link = &f.link;
    println!(
        "ubk bench proto: {} frames, {:.2} MB stream, best of {} passes",
        f.frames, f.mb, args.passes
    );
    println!("{:<44} {:>14}", "figure", "value");
    println!(
        "{:<44} {:>14.1}",
        "decode, 4 KiB chunks (MB/s)",
        f.mb / f.secs.decode
    );
    println!(
        "{:<44} {:>14.2}",
        "decode, 4 KiB chunks (M frames/s)",
        frames / f.secs.decode / 1e6
    );
    println!(
        "{:<44} {:>14.1}",
        "decode, byte by byte (MB/s)",
        f.mb / f.secs.decode_bytewise
    );
    println!("{:<44} {:>14.1}", "encode (MB/s)", f.mb / f.secs.encode);
    println!(
        "{:<44} {:>14.2}",
        "encode (M frames/s)",
        frames / f.secs.encode / 1e6
    );
    println!(
        "{:<44} {:>14}",
        "orientation sample frame (bytes)", link.sample_frame_bytes
    );
    println!(
        "{:<44} {:>14}",
        "raw sample frame (bytes)", link.raw_frame_bytes
    );
    println!(
        "{:<44} {:>14}",
        "status frame (bytes)", link.status_frame_bytes
    );
    println!(
        "{:<44} {:>14.0}",
        format!("link capacity at {} baud 8N1 (B/s)", args.baud),
        link.link_bytes_s
    );
    println!(
        "{:<44} {:>14.1}",
        format!("orientation at {} Hz (% of link)", args.rate_hz),
        link.orientation_pct
    );
    println!(
        "{:<44} {:>14.1}",
        format!("orientation + raw + status at {} Hz (%)", args.rate_hz),
        link.orientation_raw_pct
    );
    println!(
        "{:<44} {:>14.0}",
        "max rate, orientation only (Hz)", link.max_rate_orientation_hz
    );
    println!(
        "{:<44} {:>14.0}",
        "max rate, orientation + raw (Hz)", link.max_rate_orientation_raw_hz
    );
    println!(
        "{:<44} {:>14.4}",
        "quaternion packing error, worst (deg)", f.quat_error_worst_deg
    );
    println!(
        "{:<44} {:>14.4}",
        "quaternion packing error, mean (deg)", f.quat_error_mean_deg
    );
}

/// `value` rounded to `decimals` decimal places (the JSON's figures carry no more digits
/// than they mean).
fn rounded(value: f64, decimals: i32) -> f64 {
    let scale = 10f64.powi(decimals);
    (value * scale).round() / scale
}

/// The last line: one JSON object with the run's settings and every figure.
fn json(args: &Args, f: &Figures) -> serde_json::Value {
    let frames = f.frames as f64;
    let link = &f.link;
    serde_json::json!({
        "decode_mb_s": rounded(f.mb / f.secs.decode, 1),
        "decode_wall_mb_s": rounded(f.mb / f.secs.decode_wall, 1),
        "decode_bytewise_mb_s": rounded(f.mb / f.secs.decode_bytewise, 1),
        "decode_mframes_s": (frames / f.secs.decode / 1e4).round() / 100.0,
        "encode_mb_s": rounded(f.mb / f.secs.encode, 1),
        "encode_mframes_s": (frames / f.secs.encode / 1e4).round() / 100.0,
        "sample_frame_bytes": link.sample_frame_bytes,
        "raw_frame_bytes": link.raw_frame_bytes,
        "status_frame_bytes": link.status_frame_bytes,
        "rate_hz": args.rate_hz,
        "baud": args.baud,
        "link_bytes_s": link.link_bytes_s,
        "orientation_link_pct": rounded(link.orientation_pct, 1),
        "orientation_raw_link_pct": rounded(link.orientation_raw_pct, 1),
        "max_rate_orientation_hz": link.max_rate_orientation_hz,
        "max_rate_orientation_raw_hz": link.max_rate_orientation_raw_hz,
        "quat_error_worst_deg": rounded(f.quat_error_worst_deg, 4),
        "quat_error_mean_deg": rounded(f.quat_error_mean_deg, 4),
    })
}

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    check_args(&args)?;
    let messages = stream_messages(args.ticks)?;
    let mut bytes = Vec::with_capacity(messages.len() * 24);
    encode_all(&messages, &mut bytes)?;
    let secs = measure_codec(&messages, &bytes, args.passes)?;
    let (quat_error_worst_deg, quat_error_mean_deg) = packing_error_deg(200_000)?;
    let figures = Figures {
        frames: messages.len(),
        mb: bytes.len() as f64 / 1e6,
        secs,
        link: LinkBudget::new(args.rate_hz, args.baud),
        quat_error_worst_deg,
        quat_error_mean_deg,
    };
    print_table(&args, &figures);
    println!("{}", json(&args, &figures));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(ticks: u32, rate_hz: u32, baud: u32) -> Args {
        Args {
            ticks,
            passes: 1,
            rate_hz,
            baud,
        }
    }

    #[test]
    fn a_zero_stream_rate_or_baud_is_refused() {
        assert!(check_args(&args(10, 200, 115_200)).is_ok());
        for a in [
            args(0, 200, 115_200),
            args(10, 0, 115_200),
            args(10, 200, 0),
        ] {
            assert!(check_args(&a).is_err());
        }
    }

    #[test]
    fn the_link_budget_follows_from_the_frame_lengths() {
        let b = LinkBudget::new(200, 115_200);
        // 8N1: ten bits on the wire per byte.
        assert_eq!(b.link_bytes_s, 11_520.0);
        let sample = b.sample_frame_bytes as f64;
        let raw = b.raw_frame_bytes as f64;
        let status = b.status_frame_bytes as f64;
        assert!((b.orientation_pct - 100.0 * 200.0 * sample / 11_520.0).abs() < 1e-9);
        assert!(
            (b.orientation_raw_pct - 100.0 * (200.0 * (sample + raw) + status) / 11_520.0).abs()
                < 1e-9
        );
        // The highest whole rate fits, one more does not.
        let max = b.max_rate_orientation_raw_hz;
        assert!(max * (sample + raw) + status <= 11_520.0);
        assert!((max + 1.0) * (sample + raw) + status > 11_520.0);
        assert_eq!(b.max_rate_orientation_hz, (11_520.0 / sample).floor());
        // Twice the rate, twice the share.
        let fast = LinkBudget::new(400, 115_200);
        assert!((fast.orientation_pct - 2.0 * b.orientation_pct).abs() < 1e-9);
    }

    #[test]
    fn a_small_stream_round_trips_through_both_decoders() {
        let messages = stream_messages(50).unwrap();
        let mut bytes = Vec::new();
        encode_all(&messages, &mut bytes).unwrap();
        assert_eq!(decode_chunked(&bytes, 4096), messages.len() as u64);
        assert_eq!(decode_chunked(&bytes, 7), messages.len() as u64);
        assert_eq!(decode_bytewise(&bytes), messages.len() as u64);
        let secs = measure_codec(&messages, &bytes, 1).unwrap();
        assert!(secs.encode > 0.0 && secs.decode_bytewise > 0.0);
        // One message short: the check refuses the run.
        assert!(measure_codec(&messages[1..], &bytes, 1).is_err());
    }

    #[test]
    fn packing_errors_are_small_and_the_worst_bounds_the_mean() {
        let (worst, mean) = packing_error_deg(2_000).unwrap();
        assert!(worst > 0.0 && worst < 0.1, "{worst}");
        assert!(mean > 0.0 && mean <= worst, "{mean} {worst}");
    }

    #[test]
    fn the_json_rounds_and_has_every_figure() {
        assert_eq!(rounded(1.23456, 1), 1.2);
        assert_eq!(rounded(0.123456, 4), 0.1235);
        let f = Figures {
            frames: 2_000_000,
            mb: 10.0,
            secs: CodecSecs {
                encode: 0.5,
                decode: 0.25,
                decode_wall: 0.3,
                decode_bytewise: 1.0,
            },
            link: LinkBudget::new(200, 115_200),
            quat_error_worst_deg: 0.012345,
            quat_error_mean_deg: 0.005,
        };
        let json = json(&args(10, 200, 115_200), &f);
        assert_eq!(json.as_object().unwrap().len(), 18);
        assert_eq!(json["decode_mb_s"], 40.0);
        assert_eq!(json["decode_wall_mb_s"], 33.3);
        assert_eq!(json["decode_mframes_s"], 8.0);
        assert_eq!(json["encode_mb_s"], 20.0);
        assert_eq!(json["quat_error_worst_deg"], 0.0123);
        assert_eq!(json["baud"], 115_200);
    }
}
