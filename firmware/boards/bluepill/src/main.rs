//! ubk firmware on an STM32F103C8 "blue pill" (72 MHz Cortex-M3, 64 KiB flash, 20 KiB RAM).
//!
//! | signal | MCU pin | part pin |
//! |---|---|---|
//! | I²C1 SCL (400 kHz, 4.7 kΩ pull-ups to 3.3 V) | PB6 | ADXL345 SCL, HMC5843 SCL |
//! | I²C1 SDA | PB7 | ADXL345 SDA, HMC5843 SDA |
//! | gyro x, y, z `4xOUT` | PA0, PA1, PA2 (ADC12_IN0–2) | LPY5150AL #1 4xOUTX, #2 4xOUTX, #1 4xOUTZ |
//! | gyro x, y, z `OUT` | PA3, PA4, PA5 (ADC12_IN3–5) | the same parts' OUT pins |
//! | USART1 TX (115 200 8N1) | PA9 | FB155BC RXD |
//! | USART1 RX | PA10 | FB155BC TXD |
//! | status LED (active low) | PC13 | on-board LED |
//! | SWD | PA13 SWDIO, PA14 SWCLK | debug probe |
//!
//! ADXL345: CS to 3.3 V (I²C mode), SDO/ALT ADDRESS to GND (address 0x53). HMC5843 at 0x1E.
//! Sensor axes are the ADXL345's; the gyros and the magnetometer are mounted with their
//! axes along it.
//!
//! Main loop: SysTick ticks at the sample rate; each tick runs [`ubk_node::Node::tick`]
//! (sensor reads, fusion, frames); between ticks the loop moves received bytes (buffered by
//! the USART1 interrupt) into the node and queued frame bytes into USART1, and feeds the
//! independent watchdog (500 ms).
#![no_std]
#![no_main]

mod bus_recovery;
mod calibration_flash;
mod delay;

use core::cell::RefCell;
use core::sync::atomic::{AtomicU32, Ordering};

use cortex_m::interrupt::Mutex;
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m::peripheral::{NVIC, SYST};
use cortex_m_rt::{entry, exception};
use embedded_hal::delay::DelayNs;
use stm32f1xx_hal::adc::{Adc, SampleTime};
use stm32f1xx_hal::gpio::{Analog, Output, PA0, PA1, PA2, PA3, PA4, PA5, PC13, PushPull};
use stm32f1xx_hal::i2c::{BlockingI2c, DutyCycle, Mode};
use stm32f1xx_hal::pac::{self, interrupt};
use stm32f1xx_hal::prelude::*;
use stm32f1xx_hal::rcc;
use stm32f1xx_hal::serial::{Config, Rx, Serial};
use stm32f1xx_hal::watchdog::IndependentWatchdog;
use ubk_core::fusion::FusionConfig;
use ubk_drivers::adc::{AdcChannels, AdcSpec};
use ubk_drivers::adxl345::{self, Adxl345};
use ubk_drivers::fb155bc::Fb155bc;
use ubk_drivers::hmc5843::{self, Hmc5843};
use ubk_drivers::lpy5150al::{GyroChannels, Lpy5150al};
use ubk_node::{Hardware, Node, NodeConfig, Sensor, SensorFault};
use ubk_proto::{BoardId, Name, Sensors};

use crate::calibration_flash::CalibrationFlash;
use crate::delay::CycleDelay;
use ubk_node::StorageFault;
use ubk_node::calibration_store::RECORD_LEN;

const SYSCLK_HZ: u32 = 72_000_000;
/// SysTick runs from HCLK / 8.
const SYSTICK_HZ: u32 = SYSCLK_HZ / 8;
const MAX_RATE_HZ: u16 = 1000;
const IDLE_RATE_HZ: u16 = 50;
/// The HMC5843's fastest output rate.
const MAG_RATE_HZ: u16 = 50;
const LINK_BAUD: u32 = 115_200;
/// The FB155BC's factory baud rate, tried when it does not answer at `LINK_BAUD`.
const FACTORY_BAUD: u32 = 9_600;

type I2cBus = BlockingI2c<pac::I2C1>;
type Link = Serial<pac::USART1>;

/// Board time in µs, advanced by the SysTick handler.
static MICROS: AtomicU32 = AtomicU32::new(0);
static PERIOD_MICROS: AtomicU32 = AtomicU32::new(20_000);
/// Ticks not yet handled by the main loop.
static PENDING_TICKS: AtomicU32 = AtomicU32::new(0);

/// Received bytes, filled by the USART1 interrupt.
struct RxRing {
    buf: [u8; 128],
    head: usize,
    len: usize,
    overruns: u32,
}

/// The receive half of USART1 and its ring, shared with the interrupt handler.
type RxState = Option<(Rx<pac::USART1>, RxRing)>;

static RX: Mutex<RefCell<RxState>> = Mutex::new(RefCell::new(None));

#[exception]
fn SysTick() {
    MICROS.fetch_add(PERIOD_MICROS.load(Ordering::Relaxed), Ordering::Relaxed);
    PENDING_TICKS.fetch_add(1, Ordering::Release);
}

#[interrupt]
fn USART1() {
    cortex_m::interrupt::free(|cs| {
        if let Some((rx, ring)) = RX.borrow(cs).borrow_mut().as_mut() {
            while let Ok(b) = rx.read() {
                if ring.len < ring.buf.len() {
                    let tail = (ring.head + ring.len) % ring.buf.len();
                    ring.buf[tail] = b;
                    ring.len += 1;
                } else {
                    ring.overruns += 1;
                }
            }
        }
    });
}

fn rx_pop() -> Option<u8> {
    cortex_m::interrupt::free(|cs| {
        let mut guard = RX.borrow(cs).borrow_mut();
        let (_, ring) = guard.as_mut()?;
        if ring.len == 0 {
            return None;
        }
        let b = ring.buf[ring.head];
        ring.head = (ring.head + 1) % ring.buf.len();
        ring.len -= 1;
        Some(b)
    })
}

fn set_systick(syst: &mut SYST, rate_hz: u16) {
    let rate = u32::from(rate_hz.max(1));
    PERIOD_MICROS.store(1_000_000 / rate, Ordering::Relaxed);
    syst.disable_counter();
    syst.set_clock_source(SystClkSource::External);
    syst.set_reload((SYSTICK_HZ / rate).clamp(2, 0x00FF_FFFF) - 1);
    syst.clear_current();
    syst.enable_interrupt();
    syst.enable_counter();
}

/// PA0–PA5 as analog inputs: the gyros' 4× and 1× outputs.
type GyroPins = (
    PA0<Analog>,
    PA1<Analog>,
    PA2<Analog>,
    PA3<Analog>,
    PA4<Analog>,
    PA5<Analog>,
);

/// The six gyro outputs on ADC1.
struct GyroAdc {
    adc: Adc<pac::ADC1>,
    pins: GyroPins,
}

impl AdcChannels for GyroAdc {
    type Error = ();

    fn read_counts(&mut self, channel: u8) -> Result<u16, ()> {
        use stm32f1xx_hal::hal_02::adc::OneShot;
        let p = &mut self.pins;
        let r: nb::Result<u16, ()> = match channel {
            0 => self.adc.read(&mut p.0),
            1 => self.adc.read(&mut p.1),
            2 => self.adc.read(&mut p.2),
            3 => self.adc.read(&mut p.3),
            4 => self.adc.read(&mut p.4),
            5 => self.adc.read(&mut p.5),
            _ => return Err(()),
        };
        nb::block!(r)
    }

    fn spec(&self) -> AdcSpec {
        AdcSpec::STM32F103_3V3
    }
}

/// Gyro channel numbers, per the pin map.
const GYRO_CHANNELS: GyroChannels = GyroChannels {
    out_4x: [0, 1, 2],
    out: [3, 4, 5],
    vref: None,
};

/// The real board under the application.
struct BluePill {
    i2c: I2cBus,
    gyro: Lpy5150al<GyroAdc>,
    led: PC13<Output<PushPull>>,
    delay: CycleDelay,
    rate_hz: u16,
    mag_divider: u16,
    mag_phase: u16,
    rate_changed: bool,
    calibration: CalibrationFlash,
}

impl BluePill {
    /// The accelerometer's driver, in the format the hello announces. The two I²C parts
    /// share the bus, so each call borrows it for one driver; making every driver here
    /// keeps initialisation and reads at the same configuration.
    fn accel(&mut self) -> Adxl345<&mut I2cBus> {
        Adxl345::new(&mut self.i2c, adxl345::Address::AltLow)
            .with_format(ubk_node::convert::ACCEL_FORMAT)
    }

    /// The magnetometer's driver, at the gain the hello announces (see [`Self::accel`]).
    fn mag(&mut self) -> Hmc5843<&mut I2cBus> {
        Hmc5843::new(&mut self.i2c).with_gain(ubk_node::convert::MAG_GAIN)
    }

    fn init_accel(&mut self, rate_hz: u16) -> bool {
        self.accel()
            .init(adxl345::OutputRate::for_sampling_hz(rate_hz))
            .is_ok()
    }

    fn init_mag(&mut self) -> bool {
        self.mag().init(hmc5843::OutputRate::Hz50).is_ok()
    }
}

impl Hardware for BluePill {
    fn read_accel(&mut self) -> Result<[i16; 3], SensorFault> {
        self.accel()
            .read()
            .map(|r| r.counts())
            .map_err(|_| SensorFault)
    }

    fn read_gyro(&mut self) -> Result<[u16; 3], SensorFault> {
        self.gyro
            .read()
            .map(|r| r.counts_4x())
            .map_err(|_| SensorFault)
    }

    fn read_mag(&mut self) -> Result<Option<[i16; 3]>, SensorFault> {
        self.mag_phase += 1;
        if self.mag_phase < self.mag_divider {
            return Ok(None);
        }
        self.mag_phase = 0;
        self.mag()
            .read()
            .map(|r| Some(r.counts()))
            .map_err(|_| SensorFault)
    }

    fn recover(&mut self, sensor: Sensor) -> bool {
        match sensor {
            Sensor::Gyro => true,
            Sensor::Accel | Sensor::Mag => {
                bus_recovery::recover(&mut self.delay);
                self.i2c.reset();
                if sensor == Sensor::Accel {
                    self.init_accel(self.rate_hz)
                } else {
                    self.init_mag()
                }
            }
        }
    }

    fn set_sample_rate(&mut self, rate_hz: u16) {
        self.rate_hz = rate_hz;
        self.mag_divider = rate_hz.div_ceil(MAG_RATE_HZ).max(1);
        self.mag_phase = 0;
        self.rate_changed = true;
        // The accelerometer's output rate follows the sampling rate.
        let _ = self.init_accel(rate_hz);
    }

    fn set_led(&mut self, on: bool) {
        // Active low.
        if on {
            self.led.set_low();
        } else {
            self.led.set_high();
        }
    }

    fn now_micros(&mut self) -> u32 {
        MICROS.load(Ordering::Relaxed)
    }

    fn load_calibration(&mut self) -> Result<[u8; RECORD_LEN], StorageFault> {
        self.calibration.load()
    }

    fn store_calibration(&mut self, record: &[u8; RECORD_LEN]) -> Result<(), StorageFault> {
        self.calibration.store(record)
    }

    fn erase_calibration(&mut self) -> Result<(), StorageFault> {
        self.calibration.erase()
    }
}

/// The MCU's 96-bit unique id (reference manual §30.2).
fn unique_id() -> BoardId {
    let mut id = [0u8; 12];
    for (i, b) in id.iter_mut().enumerate() {
        // SAFETY: the unique-id area is 12 readable bytes of system memory at 0x1FFF_F7E8.
        *b = unsafe { core::ptr::read_volatile((0x1FFF_F7E8 + i) as *const u8) };
    }
    BoardId(id)
}

/// Sets the FB155BC up (name, slave mode, 115 200 baud), at its factory rate if needed.
/// A module that is already connected (data mode) does not answer; that is not an error.
fn setup_bluetooth(link: &mut Link, clocks: &rcc::Clocks, name: &str, delay: &mut CycleDelay) {
    if Fb155bc::new(&mut *link)
        .setup(name, LINK_BAUD, delay)
        .is_ok()
    {
        return;
    }
    if nb::block!(link.reconfigure(Config::default().baudrate(FACTORY_BAUD.bps()), clocks)).is_ok()
    {
        let _ = Fb155bc::new(&mut *link).setup(name, LINK_BAUD, delay);
        let _ = nb::block!(link.reconfigure(Config::default().baudrate(LINK_BAUD.bps()), clocks));
    }
}

fn halt() -> ! {
    // The watchdog resets the board.
    loop {
        cortex_m::asm::nop();
    }
}

#[entry]
fn main() -> ! {
    let (Some(mut cp), Some(dp)) = (cortex_m::Peripherals::take(), pac::Peripherals::take()) else {
        halt()
    };
    // First the watchdog, with a long period: the HAL's wait for the crystal is unbounded.
    let mut watchdog = IndependentWatchdog::new(dp.IWDG);
    watchdog.start(20_000.millis());

    let mut flash = dp.FLASH.constrain();
    let mut rcc = dp.RCC.freeze(
        rcc::Config::hse(8.MHz())
            .sysclk(SYSCLK_HZ.Hz())
            .pclk1(36.MHz())
            .adcclk(12.MHz()),
        &mut flash.acr,
    );
    cp.DCB.enable_trace();
    cp.DWT.enable_cycle_counter();
    let mut delay = CycleDelay::new(SYSCLK_HZ);

    let mut gpioa = dp.GPIOA.split(&mut rcc);
    let gpiob = dp.GPIOB.split(&mut rcc);
    let mut gpioc = dp.GPIOC.split(&mut rcc);
    let mut led = gpioc.pc13.into_push_pull_output(&mut gpioc.crh);
    led.set_high();

    // Bounded I²C: 1 ms start/address/data timeouts, 3 start retries.
    let i2c = BlockingI2c::new(
        dp.I2C1,
        (gpiob.pb6, gpiob.pb7),
        Mode::fast(400.kHz(), DutyCycle::Ratio2to1),
        &mut rcc,
        1_000,
        3,
        1_000,
        1_000,
    );
    let mut adc = Adc::new(dp.ADC1, &mut rcc);
    adc.set_sample_time(SampleTime::T_7);
    let pins = (
        gpioa.pa0.into_analog(&mut gpioa.crl),
        gpioa.pa1.into_analog(&mut gpioa.crl),
        gpioa.pa2.into_analog(&mut gpioa.crl),
        gpioa.pa3.into_analog(&mut gpioa.crl),
        gpioa.pa4.into_analog(&mut gpioa.crl),
        gpioa.pa5.into_analog(&mut gpioa.crl),
    );
    let tx_pin = gpioa.pa9.into_alternate_push_pull(&mut gpioa.crh);
    let mut link: Link = dp.USART1.serial(
        (tx_pin, gpioa.pa10),
        Config::default().baudrate(LINK_BAUD.bps()),
        &mut rcc,
    );

    let id = unique_id();
    let mut name_buf = *b"ubk-0000";
    const HEX: &[u8; 16] = b"0123456789abcdef";
    for (i, nibble) in [id.0[0] >> 4, id.0[0] & 15, id.0[1] >> 4, id.0[1] & 15]
        .iter()
        .enumerate()
    {
        name_buf[4 + i] = HEX[usize::from(*nibble)];
    }
    let name_str = core::str::from_utf8(&name_buf).unwrap_or("ubk");
    delay.delay_ms(500); // the module boots
    setup_bluetooth(&mut link, &rcc.clocks, name_str, &mut delay);
    watchdog.feed();

    let mut board = BluePill {
        i2c,
        gyro: Lpy5150al::new(GyroAdc { adc, pins }, GYRO_CHANNELS),
        led,
        delay,
        rate_hz: IDLE_RATE_HZ,
        mag_divider: 1,
        mag_phase: 0,
        rate_changed: false,
        calibration: CalibrationFlash::new(flash),
    };
    let mut sensors = Sensors::GYRO;
    if board.init_accel(IDLE_RATE_HZ) {
        sensors = sensors | Sensors::ACCEL;
    }
    if board.init_mag() {
        sensors = sensors | Sensors::MAG;
    }
    let Ok(name) = Name::new(name_str) else {
        halt()
    };
    let cfg = NodeConfig {
        board_id: id,
        name,
        max_rate_hz: MAX_RATE_HZ,
        idle_rate_hz: IDLE_RATE_HZ,
        sensors,
        scales: ubk_node::convert::board_scales(),
        fusion: FusionConfig::DEFAULT,
    };
    let Ok(mut node) = Node::boot(cfg, &mut board) else {
        halt()
    };

    let (mut tx, mut rx) = link.split();
    rx.listen();
    cortex_m::interrupt::free(|cs| {
        RX.borrow(cs).replace(Some((
            rx,
            RxRing {
                buf: [0; 128],
                head: 0,
                len: 0,
                overruns: 0,
            },
        )));
    });
    // SAFETY: the handler above only touches state behind the critical-section mutex.
    unsafe { NVIC::unmask(pac::Interrupt::USART1) };

    watchdog.start(500.millis());
    set_systick(&mut cp.SYST, node.rate_hz());
    loop {
        watchdog.feed();
        while let Some(b) = rx_pop() {
            node.receive(b, &mut board);
        }
        if board.rate_changed {
            board.rate_changed = false;
            set_systick(&mut cp.SYST, board.rate_hz);
        }
        let pending = PENDING_TICKS.swap(0, Ordering::Acquire);
        if pending > 0 {
            if pending > 1 {
                node.record_overrun();
            }
            node.tick(&mut board);
        }
        node.tx().drain(|b| tx.write_u8(b).is_ok());
        if node.reboot_requested() && node.tx().is_empty() {
            let _ = nb::block!(tx.flush());
            cortex_m::peripheral::SCB::sys_reset();
        }
    }
}

#[panic_handler]
fn panic(_info: &core::panic::PanicInfo) -> ! {
    // Not expected in normal operation. Reset into a known state rather than hang.
    cortex_m::peripheral::SCB::sys_reset()
}
