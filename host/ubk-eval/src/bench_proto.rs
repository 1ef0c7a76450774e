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

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.ticks == 0 || args.rate_hz == 0 || args.baud == 0 {
        bail!("--ticks, --rate-hz and --baud must be positive");
    }
    let messages = stream_messages(args.ticks)?;
    let mut bytes = Vec::with_capacity(messages.len() * 24);
    encode_all(&messages, &mut bytes)?;
    let mb = bytes.len() as f64 / 1e6;
    let frames = messages.len() as f64;

    let (_, encode_secs) = best_secs(args.passes, || {
        let mut out = Vec::with_capacity(bytes.len());
        encode_all(black_box(&messages), &mut out)?;
        black_box(&out);
        Ok(())
    })?;
    let mut decoded = 0;
    let (decode_wall_secs, decode_secs) = best_secs(args.passes, || {
        decoded = decode_chunked(black_box(&bytes), 4096);
        Ok(())
    })?;
    if decoded != messages.len() as u64 {
        bail!("decoded {decoded} of {} messages", messages.len());
    }
    let (_, bytewise_secs) = best_secs(args.passes, || {
        decoded = decode_bytewise(black_box(&bytes));
        Ok(())
    })?;
    if decoded != messages.len() as u64 {
        bail!("byte-wise decoded {decoded} of {} messages", messages.len());
    }
    let (q_worst_deg, q_mean_deg) = packing_error_deg(200_000)?;

    // Link budget from the encoder's real frame lengths.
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
    let link_b_s = f64::from(args.baud) / 10.0;
    let rate = f64::from(args.rate_hz);
    let orient_b_s = rate * sample_b as f64;
    let full_b_s = rate * (sample_b + raw_b) as f64 + status_b as f64;
    let orient_util = 100.0 * orient_b_s / link_b_s;
    let full_util = 100.0 * full_b_s / link_b_s;
    let max_rate_orient = (link_b_s / sample_b as f64).floor();
    let max_rate_full = ((link_b_s - status_b as f64) / (sample_b + raw_b) as f64).floor();

    let decode_mb_s = mb / decode_secs;
    let decode_wall_mb_s = mb / decode_wall_secs;
    let bytewise_mb_s = mb / bytewise_secs;
    let encode_mb_s = mb / encode_secs;
    println!(
        "ubk bench proto: {} frames, {:.2} MB stream, best of {} passes",
        messages.len(),
        mb,
        args.passes
    );
    println!("{:<44} {:>14}", "figure", "value");
    println!(
        "{:<44} {:>14.1}",
        "decode, 4 KiB chunks (MB/s)", decode_mb_s
    );
    println!(
        "{:<44} {:>14.2}",
        "decode, 4 KiB chunks (M frames/s)",
        frames / decode_secs / 1e6
    );
    println!(
        "{:<44} {:>14.1}",
        "decode, byte by byte (MB/s)", bytewise_mb_s
    );
    println!("{:<44} {:>14.1}", "encode (MB/s)", encode_mb_s);
    println!(
        "{:<44} {:>14.2}",
        "encode (M frames/s)",
        frames / encode_secs / 1e6
    );
    println!(
        "{:<44} {:>14}",
        "orientation sample frame (bytes)", sample_b
    );
    println!("{:<44} {:>14}", "raw sample frame (bytes)", raw_b);
    println!("{:<44} {:>14}", "status frame (bytes)", status_b);
    println!(
        "{:<44} {:>14.0}",
        format!("link capacity at {} baud 8N1 (B/s)", args.baud),
        link_b_s
    );
    println!(
        "{:<44} {:>14.1}",
        format!("orientation at {} Hz (% of link)", args.rate_hz),
        orient_util
    );
    println!(
        "{:<44} {:>14.1}",
        format!("orientation + raw + status at {} Hz (%)", args.rate_hz),
        full_util
    );
    println!(
        "{:<44} {:>14.0}",
        "max rate, orientation only (Hz)", max_rate_orient
    );
    println!(
        "{:<44} {:>14.0}",
        "max rate, orientation + raw (Hz)", max_rate_full
    );
    println!(
        "{:<44} {:>14.4}",
        "quaternion packing error, worst (deg)", q_worst_deg
    );
    println!(
        "{:<44} {:>14.4}",
        "quaternion packing error, mean (deg)", q_mean_deg
    );
    let json = serde_json::json!({
        "decode_mb_s": (decode_mb_s * 10.0).round() / 10.0,
        "decode_wall_mb_s": (decode_wall_mb_s * 10.0).round() / 10.0,
        "decode_bytewise_mb_s": (bytewise_mb_s * 10.0).round() / 10.0,
        "decode_mframes_s": (frames / decode_secs / 1e4).round() / 100.0,
        "encode_mb_s": (encode_mb_s * 10.0).round() / 10.0,
        "encode_mframes_s": (frames / encode_secs / 1e4).round() / 100.0,
        "sample_frame_bytes": sample_b,
        "raw_frame_bytes": raw_b,
        "status_frame_bytes": status_b,
        "rate_hz": args.rate_hz,
        "baud": args.baud,
        "link_bytes_s": link_b_s,
        "orientation_link_pct": (orient_util * 10.0).round() / 10.0,
        "orientation_raw_link_pct": (full_util * 10.0).round() / 10.0,
        "max_rate_orientation_hz": max_rate_orient,
        "max_rate_orientation_raw_hz": max_rate_full,
        "quat_error_worst_deg": (q_worst_deg * 1e4).round() / 1e4,
        "quat_error_mean_deg": (q_mean_deg * 1e4).round() / 1e4,
    });
    println!("{json}");
    Ok(())
}
