//! Stack high-water mark: the free RAM between the statics and the stack is painted at boot
//! and scanned at the end.

use core::ptr::{addr_of, read_volatile, write_volatile};

const PAINT: u32 = 0xA5A5_A5A5;
/// Bytes below the current stack pointer left unpainted (the painting function's own frame).
const GUARD: usize = 256;

unsafe extern "C" {
    /// End of the statics (cortex-m-rt's linker script).
    static __sheap: u32;
    /// Top of the stack (cortex-m-rt's linker script).
    static _stack_start: u32;
}

fn bounds() -> (usize, usize) {
    // Only the addresses of the linker symbols are taken, never their values.
    (addr_of!(__sheap) as usize, addr_of!(_stack_start) as usize)
}

/// Paints the unused RAM. Call first thing in `main`.
pub fn paint() {
    let (bottom, _) = bounds();
    let sp = cortex_m::register::msp::read() as usize;
    let mut p = (bottom + 3) & !3;
    while p + GUARD < sp {
        // SAFETY: [bottom, sp − GUARD) is RAM that holds neither statics nor live stack.
        unsafe { write_volatile(p as *mut u32, PAINT) };
        p += 4;
    }
}

/// Bytes of stack used so far at most (from the top of RAM down to the lowest overwritten
/// word).
pub fn high_water_bytes() -> u32 {
    let (bottom, top) = bounds();
    let mut p = (bottom + 3) & !3;
    // SAFETY: reads of the painted region, which is plain RAM.
    while p < top && unsafe { read_volatile(p as *const u32) } == PAINT {
        p += 4;
    }
    (top - p) as u32
}

/// `value` as decimal ASCII at the end of `buf`.
pub fn decimal(mut value: u32, buf: &mut [u8; 12]) -> &[u8] {
    let mut i = buf.len();
    loop {
        i -= 1;
        buf[i] = b'0' + (value % 10) as u8;
        value /= 10;
        if value == 0 || i == 0 {
            break;
        }
    }
    &buf[i..]
}
