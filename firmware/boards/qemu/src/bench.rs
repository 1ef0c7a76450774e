//! Instruction-count harness for `ubk bench firmware`: runs the fusion over replayed raw
//! samples on the emulated Cortex-M3, then exits. QEMU's TCG plugin counts the instructions;
//! the host runs N and 2N samples and subtracts, so boot and file reading cancel out.
//!
//! Command line (`-semihosting-config enable=on,target=native,arg=bench,arg=MODE,arg=N`):
//! `MODE` is `9d` (`update_imu` every sample, `update_mag` where the replay has a
//! magnetometer reading), `6d` (`update_imu` only) or `base` (the same loop with the
//! conversions but no fusion, to subtract the harness itself); `N` samples are taken from
//! `ubk-replay.bin`.
#![no_std]
#![no_main]

mod semihost;

use core::hint::black_box;

use cortex_m_rt::entry;
use ubk_core::fusion::{Fusion, FusionConfig};
use ubk_node::convert::{SiScales, board_scales, mag_is_overflow};
use ubk_node::node::sample_period_secs;
use ubk_node::replay::{self, HEADER_LEN, Header, RECORD_LEN, Record};

use crate::semihost::File;

#[derive(Clone, Copy, PartialEq)]
enum Mode {
    NineD,
    SixD,
    Base,
}

fn fail(why: &str) -> ! {
    semihost::print(why);
    semihost::exit(false)
}

/// Parses "bench MODE N".
fn parse_cmdline(line: &[u8]) -> Option<(Mode, u32)> {
    let mut words = line.split(|&b| b == b' ').filter(|w| !w.is_empty());
    let _program = words.next()?;
    let mode = match words.next()? {
        b"9d" => Mode::NineD,
        b"6d" => Mode::SixD,
        b"base" => Mode::Base,
        _ => return None,
    };
    let mut n: u32 = 0;
    for &d in words.next()? {
        if !d.is_ascii_digit() {
            return None;
        }
        n = n.checked_mul(10)?.checked_add(u32::from(d - b'0'))?;
    }
    Some((mode, n))
}

#[entry]
fn main() -> ! {
    let mut line = [0u8; 64];
    let len = semihost::cmdline(&mut line);
    let Some((mode, n)) = parse_cmdline(&line[..len]) else {
        fail("usage: bench 9d|6d|base N\n")
    };
    let Some(file) = File::open(b"ubk-replay.bin\0", false) else {
        fail("bench: cannot open ubk-replay.bin\n")
    };
    let mut head = [0u8; HEADER_LEN];
    file.read_full(&mut head);
    let Ok(header) = Header::decode(&head) else {
        fail("bench: bad replay header\n")
    };
    if header.count < n {
        fail("bench: replay shorter than N\n")
    }
    let si = SiScales::new(&board_scales());
    let Ok(mut fusion) = Fusion::new(FusionConfig::DEFAULT, sample_period_secs(header.rate_hz))
    else {
        fail("bench: fusion config\n")
    };
    let mut chunk = [0u8; 32 * RECORD_LEN];
    let mut left = n;
    while left > 0 {
        let want = (left as usize).min(32);
        let got = file.read_full(&mut chunk[..want * RECORD_LEN]) / RECORD_LEN;
        if got == 0 {
            fail("bench: replay ended early\n")
        }
        for rec in chunk[..got * RECORD_LEN].chunks_exact(RECORD_LEN) {
            let Ok(r) = Record::decode(rec) else {
                fail("bench: bad record\n")
            };
            let gyro = si.gyro_rad_s(r.gyro);
            let accel = si.accel_m_s2(r.accel);
            let mag = (r.flags & replay::FLAG_MAG != 0 && !mag_is_overflow(&r.mag))
                .then(|| si.mag_micro_tesla(r.mag));
            match mode {
                Mode::NineD => {
                    let _ = fusion.update_imu(gyro, accel);
                    if let Some(m) = mag {
                        let _ = fusion.update_mag(m);
                    }
                }
                Mode::SixD => {
                    let _ = fusion.update_imu(gyro, accel);
                }
                Mode::Base => {
                    black_box((gyro, accel, mag));
                }
            }
            black_box(&fusion);
        }
        left -= got as u32;
    }
    black_box(fusion.world_from_sensor());
    semihost::exit(true)
}

#[panic_handler]
fn panic(_info: &core::panic::PanicInfo) -> ! {
    fail("bench: panic\n")
}
