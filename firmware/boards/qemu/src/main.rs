//! ubk firmware on QEMU's lm3s6965evb (Cortex-M3).
//!
//! The same application as the real board ([`ubk_node::Node`]), with the sensors replaced
//! by a replay: each sample tick takes the next record of `ubk-replay.bin` (in QEMU's
//! working directory, read by semihosting; format in [`ubk_node::replay`]). Frames leave
//! through UART0 and commands arrive on it. The board waits for a `StartStreaming` before
//! it replays; when the replay is over it drains UART0 and exits QEMU with status 0.
//!
//! Its sensor calibration lives in RAM that survives a soft reset ([`calibration_ram`]), so
//! a calibration written before a `Reboot` is loaded again after it.
//!
//! At the end it writes the stack's high-water mark in bytes, as decimal text, to
//! `ubk-stack.txt` (the RAM figure of `ubk bench firmware`).
//!
//! For the bit-exactness check the board also writes every fused `world_from_sensor` as
//! four little-endian `f32` (w, x, y, z) to `ubk-quat.bin` when that file can be created.
//!
//! Run: `qemu-system-arm -cpu cortex-m3 -machine lm3s6965evb -display none
//! -icount shift=0,align=off,sleep=off -semihosting-config enable=on,target=native
//! -serial stdio -kernel ubk-qemu < commands.bin > uart0.bin` (see `firmware/scripts/ci.sh`).
#![no_std]
#![no_main]

mod calibration_ram;
mod replay;
mod semihost;
mod stack;
mod uart0;

use core::sync::atomic::{AtomicBool, Ordering};

use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::{entry, exception};
use ubk_core::fusion::FusionConfig;
use ubk_node::{Node, NodeConfig};
use ubk_proto::{BoardId, Name, Sensors};

use crate::replay::ReplayBoard;
use crate::semihost::File;
use crate::uart0::Uart0;

/// SysTick input clock of QEMU's lm3s6965evb at reset (12 MHz crystal, PLL bypassed).
const SYSTICK_HZ: u32 = 12_000_000;
/// Highest rate the application accepts.
const MAX_RATE_HZ: u16 = 1000;
/// Tick rate while waiting for a command.
const IDLE_RATE_HZ: u16 = 100;
/// Fused orientations buffered before each semihosting write.
const QUAT_CHUNK: usize = 32;

static TICK: AtomicBool = AtomicBool::new(false);

#[exception]
fn SysTick() {
    TICK.store(true, Ordering::Release);
}

fn set_systick(syst: &mut cortex_m::peripheral::SYST, rate_hz: u16) {
    syst.disable_counter();
    syst.set_clock_source(SystClkSource::Core);
    syst.set_reload(SYSTICK_HZ / u32::from(rate_hz.max(1)) - 1);
    syst.clear_current();
    syst.enable_interrupt();
    syst.enable_counter();
}

fn fail(why: &str) -> ! {
    semihost::print(why);
    semihost::exit(false)
}

#[entry]
fn main() -> ! {
    stack::paint();
    let Some(mut cp) = cortex_m::Peripherals::take() else {
        fail("peripherals taken twice\n")
    };
    let mut uart = Uart0::take();
    let Some(mut board) = ReplayBoard::open(b"ubk-replay.bin\0", IDLE_RATE_HZ) else {
        fail("ubk-qemu: cannot read ubk-replay.bin in QEMU's working directory\n")
    };
    let Ok(name) = Name::new("ubk-qemu") else {
        fail("bad name\n")
    };
    let cfg = NodeConfig {
        board_id: BoardId(*b"QEMU-LM3S\0\0\x01"),
        name,
        max_rate_hz: MAX_RATE_HZ,
        idle_rate_hz: IDLE_RATE_HZ,
        sensors: Sensors::ACCEL | Sensors::GYRO | Sensors::MAG,
        scales: ubk_node::convert::board_scales(),
        fusion: FusionConfig::DEFAULT,
    };
    let Ok(mut node) = Node::boot(cfg, &mut board) else {
        fail("fusion configuration rejected\n")
    };
    let quat_file = File::open(b"ubk-quat.bin\0", true);
    let mut quat_buf = [0u8; QUAT_CHUNK * 16];
    let mut quat_len = 0usize;

    set_systick(&mut cp.SYST, node.rate_hz());
    let mut finished = false;
    loop {
        while let Some(b) = uart.try_read() {
            node.receive(b, &mut board);
        }
        if board.rate_changed {
            board.rate_changed = false;
            set_systick(&mut cp.SYST, board.rate_hz);
        }
        if TICK.swap(false, Ordering::Acquire) {
            board.step_clock();
            if node.is_streaming() && !finished {
                if board.advance() {
                    node.tick(&mut board);
                    if let Some(f) = quat_file {
                        let q = node.fusion().world_from_sensor();
                        for (i, v) in [q.w, q.x, q.y, q.z].into_iter().enumerate() {
                            quat_buf[quat_len + 4 * i..quat_len + 4 * i + 4]
                                .copy_from_slice(&v.to_le_bytes());
                        }
                        quat_len += 16;
                        if quat_len == quat_buf.len() {
                            f.write(&quat_buf);
                            quat_len = 0;
                        }
                    }
                } else {
                    finished = true;
                }
            } else {
                node.tick(&mut board);
            }
        }
        node.tx().drain(|b| uart.try_write(b));
        if finished && node.tx().is_empty() {
            if let Some(f) = quat_file {
                f.write(&quat_buf[..quat_len]);
                f.close();
            }
            if let Some(f) = File::open(b"ubk-stack.txt\0", true) {
                let mut text = [0u8; 12];
                f.write(stack::decimal(stack::high_water_bytes(), &mut text));
                f.close();
            }
            semihost::exit(true);
        }
        if node.reboot_requested() && node.tx().is_empty() {
            cortex_m::peripheral::SCB::sys_reset();
        }
        if !TICK.load(Ordering::Acquire) && uart_idle(&mut uart, &mut node) {
            cortex_m::asm::wfi();
        }
    }
}

/// True when nothing is left to do before the next tick (nothing to send, nothing received).
fn uart_idle(_uart: &mut Uart0, node: &mut Node) -> bool {
    node.tx().is_empty()
}

#[panic_handler]
fn panic(_info: &core::panic::PanicInfo) -> ! {
    // Not expected in normal operation; end the run as a failure so CI sees it.
    fail("ubk-qemu: panic\n")
}
