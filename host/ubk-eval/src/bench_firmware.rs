//! `ubk bench firmware`: the firmware's cost on the Cortex-M3, counted under QEMU.
//!
//! 1. Builds both boards of the firmware workspace (`firmware/`) in release unless
//!    `--no-build`.
//! 2. Builds the instruction-counting TCG plugin (`../shared/tools/qemu-insncount.c`) with
//!    `gcc -shared -fPIC -O2` into `firmware/target/`.
//! 3. Writes a raw-sample replay: a BROAD trial resampled to 200 Hz, magnetometer at 50 Hz,
//!    quantised to the board's counts (synthetic motion when the data is absent).
//! 4. Runs the bench binary (`ubk-qemu-bench`) for N and 2N samples in the modes `9d`, `6d`
//!    and `base` (the harness without fusion) and the streaming application (`ubk-qemu`,
//!    orientation frames at 200 Hz) for N and 2N samples. Per-sample figures are
//!    `(count(2N) − count(N)) / N`, so boot and set-up cancel; fusion figures also subtract
//!    the harness (`base`).
//! 5. Reads flash and RAM use from the STM32F103 ELF (allocated sections) and the stack's
//!    high-water mark from the streaming run.
//!
//! Last line: one JSON object with `fusion_9d_insns_per_update`,
//! `fusion_6d_insns_per_update`, `loop_insns_per_sample`, `flash_bytes`, `ram_bytes` (statics +
//! measured stack), and the parts they are made of.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use anyhow::{Context, bail};
use ubk_node::convert::{SiScales, board_scales};
use ubk_node::replay::{self, Header, SiSample, Synthetic};
use ubk_proto::{Action, MAX_FRAME_LEN, Message, Streams, encode_frame};

/// Arguments of this subcommand.
#[derive(clap::Args)]
pub struct Args {
    /// Samples in the short run; the long run has twice as many.
    #[arg(long, default_value_t = 2000)]
    pub n: u32,
    /// BROAD trial to replay, read from `<data-dir>/<trial>.csv.gz`.
    #[arg(long, default_value = "21_undisturbed_fast_combined")]
    pub trial: String,
    /// Folder of the BROAD trials (default: `data/broad` in the shared folder,
    /// `../shared` from the repository root or `UBK_SHARED_DIR`).
    #[arg(long)]
    pub data_dir: Option<PathBuf>,
    /// Use the firmware ELFs already in `firmware/target` instead of building them.
    #[arg(long)]
    pub no_build: bool,
}

const RATE_HZ: u16 = 200;
const MAG_EVERY: usize = 4;
/// STM32F103C8 budgets of issue 5.
const FLASH_BUDGET: u64 = 48 * 1024;
const RAM_BUDGET: u64 = 12 * 1024;

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Builds both boards of the firmware workspace `fw` in release into `target`.
fn build_firmware(fw: &Path, target: &Path) -> anyhow::Result<()> {
    // One cargo invocation per board: built together, cargo would unify the blue
    // pill's device features (its interrupt vector table) into the QEMU board.
    for board in ["ubk-board-bluepill", "ubk-board-qemu"] {
        eprintln!("building {board} (release)…");
        let status = Command::new("cargo")
            .args(["build", "--release", "--locked", "-p", board])
            .current_dir(fw)
            .env("CARGO_TARGET_DIR", target)
            .status()
            .context("run cargo in firmware/")?;
        if !status.success() {
            bail!("firmware build of {board} failed");
        }
    }
    Ok(())
}

/// Instructions per sample from the counts of a run of `n` samples and one of `2n`: boot
/// and set-up, the same in both, cancel.
fn per_sample(short: u64, long: u64, n: u32) -> f64 {
    (long as f64 - short as f64) / f64::from(n)
}

/// What the QEMU runs counted, per sample.
struct Counts {
    /// The bench harness without fusion.
    harness: f64,
    /// The harness with 9D fusion.
    with_9d: f64,
    /// The harness with 6D fusion.
    with_6d: f64,
    /// The streaming application's whole loop.
    app_loop: f64,
    /// The streaming application's stack high-water mark, bytes.
    stack_bytes: u64,
}

/// Runs the bench binary in its three modes and the streaming application, each for `n` and
/// `2n` of `samples` (which holds `2n`), in `work`.
fn measure(
    plugin: &Path,
    elf_dir: &Path,
    work: &Path,
    samples: &[SiSample],
    n: u32,
) -> anyhow::Result<Counts> {
    let bench_elf = elf_dir.join("ubk-qemu-bench");
    let app_elf = elf_dir.join("ubk-qemu");
    std::fs::write(work.join("ubk-replay.bin"), replay_bytes(samples))?;
    let per_update = |mode: &str| -> anyhow::Result<f64> {
        let short = count_bench(plugin, &bench_elf, work, mode, n)?;
        let long = count_bench(plugin, &bench_elf, work, mode, 2 * n)?;
        Ok(per_sample(short, long, n))
    };
    let harness = per_update("base")?;
    let with_9d = per_update("9d")?;
    let with_6d = per_update("6d")?;
    let short = samples
        .get(..n as usize)
        .context("fewer input samples than --n")?;
    let (short, _) = count_app(plugin, &app_elf, work, short)?;
    let (long, stack_bytes) = count_app(plugin, &app_elf, work, samples)?;
    Ok(Counts {
        harness,
        with_9d,
        with_6d,
        app_loop: per_sample(short, long, n),
        stack_bytes,
    })
}

/// The figures the subcommand prints.
#[derive(Debug, PartialEq)]
struct Figures {
    fusion_9d_insns: f64,
    fusion_6d_insns: f64,
    harness_insns: f64,
    loop_insns: f64,
    /// The loop's CPU time per sample on a 72 MHz M3, µs (estimate).
    cpu_us: f64,
    /// The blocking sensor reads per sample at 1 kHz, µs.
    bus_us: f64,
    flash_bytes: u64,
    ram_static_bytes: u64,
    stack_bytes: u64,
}

impl Figures {
    /// The figures from the counts and the ELF's sizes: fusion without the harness, and the
    /// 1 kHz estimate.
    fn new(counts: &Counts, sizes: &Sizes) -> Self {
        // Budget at 1 kHz on a 72 MHz M3: CPU cycles ≈ 1.25 × instructions (2 flash wait
        // states, prefetch), plus the blocking I²C reads at 400 kHz (ADXL345: ~85 bit times =
        // 212 µs every sample; HMC5843: 212 µs at 50 Hz) and three ADC conversions (5 µs).
        Self {
            fusion_9d_insns: counts.with_9d - counts.harness,
            fusion_6d_insns: counts.with_6d - counts.harness,
            harness_insns: counts.harness,
            loop_insns: counts.app_loop,
            cpu_us: counts.app_loop * 1.25 / 72.0,
            bus_us: 212.0 + 212.0 * 50.0 / 1000.0 + 5.0,
            flash_bytes: sizes.flash,
            ram_static_bytes: sizes.ram_static,
            stack_bytes: counts.stack_bytes,
        }
    }

    /// Static RAM and the measured stack, bytes.
    fn ram_bytes(&self) -> u64 {
        self.ram_static_bytes + self.stack_bytes
    }

    /// One loop at 1 kHz, µs of the 1000 available (estimate).
    fn loop_us_at_1khz(&self) -> f64 {
        self.cpu_us + self.bus_us
    }
}

/// Prints the figures for a run of `n` samples.
fn print_figures(n: u32, f: &Figures) {
    let (nine, six, loop_per_sample) = (f.fusion_9d_insns, f.fusion_6d_insns, f.loop_insns);
    let (cpu_us, bus_us, loop_us_1khz) = (f.cpu_us, f.bus_us, f.loop_us_at_1khz());
    println!(
        "firmware on the Cortex-M3 (QEMU lm3s6965evb, TCG instruction counts, N = {}):",
        n
    );
    println!("  fusion 9D (200 Hz, mag 50 Hz): {nine:8.0} insns per update (target <= 8000)");
    println!("  fusion 6D:                     {six:8.0} insns per update");
    println!("  whole loop (replay, fusion, frames, UART): {loop_per_sample:8.0} insns per sample");
    println!(
        "  1 kHz estimate: {cpu_us:.0} us CPU + {bus_us:.0} us bus = {loop_us_1khz:.0} us of 1000 us"
    );
    println!(
        "STM32F103C8 build: flash {} B (budget {FLASH_BUDGET}), RAM {} B = {} static + {} stack (budget {RAM_BUDGET})",
        f.flash_bytes,
        f.ram_bytes(),
        f.ram_static_bytes,
        f.stack_bytes
    );
}

/// The last line: one JSON object with every figure, `n` and the input's description.
fn json(n: u32, source: &str, f: &Figures) -> serde_json::Value {
    serde_json::json!({
        "fusion_9d_insns_per_update": f.fusion_9d_insns.round(),
        "fusion_6d_insns_per_update": f.fusion_6d_insns.round(),
        "harness_insns_per_sample": f.harness_insns.round(),
        "loop_insns_per_sample": f.loop_insns.round(),
        "loop_us_at_1khz_72mhz_estimate": f.loop_us_at_1khz().round(),
        "flash_bytes": f.flash_bytes,
        "ram_bytes": f.ram_bytes(),
        "ram_static_bytes": f.ram_static_bytes,
        "stack_bytes": f.stack_bytes,
        "n": n,
        "input": source,
    })
}

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.n == 0 {
        bail!("--n must be positive");
    }
    let root = repo_root();
    let fw = root.join("firmware");
    let target = fw.join("target");
    let elf_dir = target.join("thumbv7m-none-eabi/release");
    if !args.no_build {
        build_firmware(&fw, &target)?;
    }
    let plugin = build_plugin(&root, &target)?;

    let data_dir = args
        .data_dir
        .clone()
        .unwrap_or_else(|| crate::shared_dir(&root).join("data/broad"));
    let total = 2 * args.n as usize;
    let (samples, source) = input_samples(&data_dir, &args.trial, total)?;
    eprintln!("input: {source}, {} samples at {RATE_HZ} Hz", samples.len());

    let work = target.join("bench-firmware");
    std::fs::create_dir_all(&work)?;
    let counts = measure(&plugin, &elf_dir, &work, &samples, args.n)?;
    let sizes = elf_sizes(&elf_dir.join("ubk-bluepill"))?;
    let figures = Figures::new(&counts, &sizes);
    print_figures(args.n, &figures);
    println!("{}", json(args.n, &source, &figures));
    Ok(())
}

fn build_plugin(root: &Path, target: &Path) -> anyhow::Result<PathBuf> {
    let src = crate::shared_dir(root).join("tools/qemu-insncount.c");
    let out = target.join("libinsncount.so");
    std::fs::create_dir_all(target)?;
    let status = Command::new("gcc")
        .args(["-shared", "-fPIC", "-O2", "-o"])
        .arg(&out)
        .arg(&src)
        .status()
        .context("run gcc")?;
    if !status.success() {
        bail!("building the QEMU plugin from {} failed", src.display());
    }
    Ok(out)
}

fn input_samples(dir: &Path, trial: &str, n: usize) -> anyhow::Result<(Vec<SiSample>, String)> {
    let path = dir.join(format!("{trial}.csv.gz"));
    if path.exists() {
        let t =
            crate::broad::read_trial(&path).with_context(|| format!("read {}", path.display()))?;
        let src: Vec<SiSample> = t
            .samples
            .iter()
            .map(|s| SiSample {
                gyro_rad_s: s.gyro_rad_s,
                accel_m_s2: s.accel_m_s2,
                mag_ut: s.mag_ut,
            })
            .collect();
        let out: Vec<SiSample> = (0..n)
            .map_while(|k| {
                replay::interpolate(&src, t.sample_period_secs, k as f64 / f64::from(RATE_HZ))
            })
            .collect();
        if out.len() < n {
            bail!("trial {trial} is shorter than {n} samples at {RATE_HZ} Hz; lower --n");
        }
        return Ok((out, format!("BROAD {trial}")));
    }
    Ok((
        Synthetic::new(RATE_HZ).take(n).collect(),
        "synthetic motion".to_owned(),
    ))
}

fn replay_bytes(samples: &[SiSample]) -> Vec<u8> {
    let scales = SiScales::new(&board_scales());
    let mut bytes = Header {
        rate_hz: RATE_HZ,
        count: samples.len() as u32,
    }
    .encode()
    .to_vec();
    for (k, s) in samples.iter().enumerate() {
        bytes.extend_from_slice(&replay::record_from_si(s, &scales, k % MAG_EVERY == 0).encode());
    }
    bytes
}

fn qemu(plugin: &Path, elf: &Path, dir: &Path, semihosting: &str) -> Command {
    let mut c = Command::new("timeout");
    c.arg("300")
        .arg("qemu-system-arm")
        .args([
            "-cpu",
            "cortex-m3",
            "-machine",
            "lm3s6965evb",
            "-display",
            "none",
        ])
        .args(["-icount", "shift=0,align=off,sleep=off"])
        .arg("-semihosting-config")
        .arg(semihosting)
        .arg("-plugin")
        .arg(plugin)
        .args(["-d", "plugin", "-serial", "stdio", "-kernel"])
        .arg(elf)
        .current_dir(dir);
    c
}

fn parse_insns(output: &std::process::Output) -> anyhow::Result<u64> {
    let text = String::from_utf8_lossy(&output.stderr).into_owned()
        + &String::from_utf8_lossy(&output.stdout);
    text.lines()
        .rev()
        .find_map(|l| l.trim().strip_prefix("insns: ")?.trim().parse().ok())
        .with_context(|| format!("no instruction count in QEMU's output: {text}"))
}

fn count_bench(plugin: &Path, elf: &Path, dir: &Path, mode: &str, n: u32) -> anyhow::Result<u64> {
    let out = qemu(
        plugin,
        elf,
        dir,
        &format!("enable=on,target=native,arg=bench,arg={mode},arg={n}"),
    )
    .stdin(Stdio::null())
    .output()
    .context("run qemu-system-arm (apt-get install qemu-system-arm)")?;
    if !out.status.success() {
        bail!(
            "bench {mode} {n} failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    parse_insns(&out)
}

/// Runs the streaming application over `samples`; returns (instructions, stack bytes).
fn count_app(
    plugin: &Path,
    elf: &Path,
    dir: &Path,
    samples: &[SiSample],
) -> anyhow::Result<(u64, u64)> {
    let run_dir = dir.join(format!("app-{}", samples.len()));
    std::fs::create_dir_all(&run_dir)?;
    std::fs::write(run_dir.join("ubk-replay.bin"), replay_bytes(samples))?;
    let mut buf = [0u8; MAX_FRAME_LEN];
    let start = Message::Command(ubk_proto::Command {
        id: 1,
        action: Action::StartStreaming {
            rate_hz: RATE_HZ,
            streams: Streams::ORIENTATION,
        },
    });
    let n = encode_frame(&start, &mut buf)?;
    std::fs::write(run_dir.join("commands.bin"), &buf[..n])?;
    let out = qemu(plugin, elf, &run_dir, "enable=on,target=native")
        .stdin(std::fs::File::open(run_dir.join("commands.bin"))?)
        .output()
        .context("run qemu-system-arm")?;
    if !out.status.success() {
        bail!(
            "streaming run failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let insns = parse_insns(&out)?;
    let stack: u64 = std::fs::read_to_string(run_dir.join("ubk-stack.txt"))
        .context("ubk-stack.txt from the board")?
        .trim()
        .parse()
        .context("stack figure")?;
    Ok((insns, stack))
}

/// Flash and static RAM of an ELF32 (little-endian) image, from its section headers.
struct Sizes {
    /// Allocated sections with contents: vector table, code, read-only data, `.data`'s image.
    flash: u64,
    /// Writable allocated sections: `.data`, `.bss`, `.uninit`.
    ram_static: u64,
}

fn elf_sizes(path: &Path) -> anyhow::Result<Sizes> {
    let b = std::fs::read(path).with_context(|| format!("read {}", path.display()))?;
    let u16_at = |o: usize| -> anyhow::Result<u64> {
        let s = b.get(o..o + 2).context("truncated ELF")?;
        Ok(u64::from(u16::from_le_bytes([s[0], s[1]])))
    };
    let u32_at = |o: usize| -> anyhow::Result<u64> {
        let s = b.get(o..o + 4).context("truncated ELF")?;
        Ok(u64::from(u32::from_le_bytes([s[0], s[1], s[2], s[3]])))
    };
    if b.get(..5) != Some(b"\x7fELF\x01") {
        bail!("{} is not a 32-bit ELF", path.display());
    }
    let shoff = u32_at(0x20)? as usize;
    let shentsize = u16_at(0x2E)? as usize;
    let shnum = u16_at(0x30)? as usize;
    const SHT_NOBITS: u64 = 8;
    const SHF_WRITE: u64 = 1;
    const SHF_ALLOC: u64 = 2;
    let (mut flash, mut ram) = (0, 0);
    for i in 0..shnum {
        let h = shoff + i * shentsize;
        let (ty, flags, size) = (u32_at(h + 4)?, u32_at(h + 8)?, u32_at(h + 20)?);
        if flags & SHF_ALLOC == 0 {
            continue;
        }
        if ty != SHT_NOBITS {
            flash += size;
        }
        if flags & SHF_WRITE != 0 {
            ram += size;
        }
    }
    Ok(Sizes {
        flash,
        ram_static: ram,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn per_sample_counts_cancel_the_boot() {
        // 10 000 instructions of boot, 300 per sample.
        assert_eq!(
            per_sample(10_000 + 300 * 100, 10_000 + 300 * 200, 100),
            300.0
        );
    }

    #[test]
    fn fusion_figures_leave_out_the_harness_and_ram_adds_the_stack() {
        let counts = Counts {
            harness: 500.0,
            with_9d: 6_500.0,
            with_6d: 3_500.0,
            app_loop: 7_200.0,
            stack_bytes: 1_024,
        };
        let sizes = Sizes {
            flash: 30_000,
            ram_static: 4_000,
        };
        let f = Figures::new(&counts, &sizes);
        assert_eq!(f.fusion_9d_insns, 6_000.0);
        assert_eq!(f.fusion_6d_insns, 3_000.0);
        assert_eq!(f.ram_bytes(), 5_024);
        // 7 200 × 1.25 cycles at 72 MHz: 125 µs of CPU, plus 227.6 µs of bus.
        assert!((f.cpu_us - 125.0).abs() < 1e-9);
        assert!((f.loop_us_at_1khz() - 352.6).abs() < 1e-9);
        let json = json(2000, "synthetic", &f);
        assert_eq!(json.as_object().unwrap().len(), 11);
        assert_eq!(json["fusion_9d_insns_per_update"], 6_000.0);
        assert_eq!(json["loop_us_at_1khz_72mhz_estimate"], 353.0);
        assert_eq!(json["ram_bytes"], 5_024);
        assert_eq!(json["input"], "synthetic");
    }

    /// A 32-bit little-endian ELF with no program and these section headers
    /// `(type, flags, size)`.
    fn elf(sections: &[(u32, u32, u32)]) -> Vec<u8> {
        let shoff = 52u32;
        let mut b = vec![0u8; 52];
        b[..5].copy_from_slice(b"\x7fELF\x01");
        b[0x20..0x24].copy_from_slice(&shoff.to_le_bytes());
        b[0x2E..0x30].copy_from_slice(&40u16.to_le_bytes());
        b[0x30..0x32].copy_from_slice(&(sections.len() as u16).to_le_bytes());
        for &(ty, flags, size) in sections {
            let mut h = [0u8; 40];
            h[4..8].copy_from_slice(&ty.to_le_bytes());
            h[8..12].copy_from_slice(&flags.to_le_bytes());
            h[20..24].copy_from_slice(&size.to_le_bytes());
            b.extend_from_slice(&h);
        }
        b
    }

    #[test]
    fn elf_sizes_count_allocated_sections_into_flash_and_ram() {
        let dir = std::env::temp_dir().join(format!("ubk-eval-elf-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("board.elf");
        const PROGBITS: u32 = 1;
        const NOBITS: u32 = 8;
        const WRITE: u32 = 1;
        const ALLOC: u32 = 2;
        std::fs::write(
            &path,
            elf(&[
                (PROGBITS, ALLOC, 1_000),       // .text: flash
                (PROGBITS, ALLOC | WRITE, 100), // .data: flash (its image) and RAM
                (NOBITS, ALLOC | WRITE, 400),   // .bss: RAM only
                (PROGBITS, 0, 5_000),           // debug info: neither
            ]),
        )
        .unwrap();
        let sizes = elf_sizes(&path).unwrap();
        assert_eq!((sizes.flash, sizes.ram_static), (1_100, 500));
        std::fs::write(&path, b"not an elf").unwrap();
        let e = elf_sizes(&path).err().unwrap().to_string();
        assert!(e.contains("board.elf is not a 32-bit ELF"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
