//! Error models of the board's three sensors, after their datasheets.
//!
//! Each model turns a true physical quantity (in the sensor frame) into the raw counts the
//! firmware's driver reads, with bias, scale-factor error, white noise, range clipping and
//! quantization, and back into SI units the way the firmware converts them (nominal scale, no
//! knowledge of the errors). At [`ErrorLevel::Realistic`] the figures are the datasheets'
//! typical values and the biases are the residuals left after the usual calibration (an
//! accelerometer offset trim, a gyroscope zero-rate capture at rest, a magnetometer field
//! calibration), not the raw chip tolerances. [`ErrorLevel::Uncalibrated`] is the board as
//! assembled, before any of that: the magnetometer's hard and soft iron from the battery and
//! the Bluetooth module beside it, the accelerometer's 0 g offset and sensitivity tolerance,
//! the gyroscope's zero-rate offset. A user calibration (the host's `board_calibration`
//! fits) removes those and leaves about the residual level.
//!
//! - ADXL345 accelerometer, full-resolution mode, ±16 g, 3.9 mg/LSB, 13 bits, 200 Hz ODR.
//! - LPY5150AL gyroscope (1× outputs, ±1500 °/s, 0.67 mV/(°/s), zero-rate level 1.23 V) read
//!   by the Cortex-M3's 12-bit ADC over 3.3 V, 200 Hz.
//! - HMC5843 magnetometer, gain setting ±1.0 Ga, 1300 counts/Ga, 12-bit signed output
//!   (−2048…2047), 50 Hz (its fastest continuous rate).

use crate::rng::SimRng;
use nalgebra::{Matrix3, Vector3};

/// Standard gravity, m/s² (the accelerometer's `g`).
pub const STANDARD_GRAVITY_M_S2: f64 = 9.80665;

/// Which error terms a model applies. [`ErrorLevel::Realistic`] is the default; the others
/// help isolate one error source in tests and evaluations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ErrorLevel {
    /// No noise, bias or scale error; range and quantization still apply.
    Ideal,
    /// The datasheet figures, biases as left after the usual calibration (see the module
    /// docs): what a calibrated board shows.
    #[default]
    Realistic,
    /// The board before its user calibration: the magnetometer's hard and soft iron, the
    /// accelerometer's raw 0 g offset and sensitivity error, the gyroscope's raw zero-rate
    /// offset; the same noise as [`ErrorLevel::Realistic`].
    Uncalibrated,
}

/// Per-unit constant errors of one triaxial sensor, drawn once per board.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriaxialErrors {
    /// Additive bias, in the sensor's physical unit.
    pub bias: Vector3<f64>,
    /// Relative scale-factor error per axis (0.01 = +1 %).
    pub scale_error: Vector3<f64>,
}

impl TriaxialErrors {
    /// No bias, no scale error.
    pub fn none() -> Self {
        Self {
            bias: Vector3::zeros(),
            scale_error: Vector3::zeros(),
        }
    }

    fn draw(rng: &mut SimRng, bias_sigma: f64, scale_sigma: f64) -> Self {
        Self {
            bias: rng.normal3(bias_sigma),
            scale_error: rng.normal3(scale_sigma),
        }
    }

    /// The reading for a true `value`, without noise: `value ∘ (1 + scale_error) + bias`.
    pub fn apply(&self, value: Vector3<f64>) -> Vector3<f64> {
        value.component_mul(&(Vector3::repeat(1.0) + self.scale_error)) + self.bias
    }
}

/// A magnetometer's distortion by the board it sits on: the reading is
/// `soft_iron · field + hard_iron_gauss` (before noise and quantization).
///
/// The soft-iron matrix is symmetric: any distortion matrix is a rotation times a symmetric
/// one, and the rotation is a misalignment of the chip that no field calibration can tell
/// from the mount, so the model leaves it out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IronErrors {
    /// The board's own constant field (battery, Bluetooth module, screws), sensor frame,
    /// gauss.
    pub hard_iron_gauss: Vector3<f64>,
    /// Symmetric matrix near identity: scale errors on the diagonal (the chip's gain
    /// tolerance and the board's permeable parts), cross-axis coupling off it.
    pub soft_iron: Matrix3<f64>,
}

impl IronErrors {
    /// No distortion.
    pub fn none() -> Self {
        Self {
            hard_iron_gauss: Vector3::zeros(),
            soft_iron: Matrix3::identity(),
        }
    }

    /// A board's distortion drawn from `rng`: hard iron uniform within ±0.1 G per axis (a
    /// board with a battery and a Bluetooth module a few centimetres away reads tens of mG
    /// up to about 0.1 G), soft iron 2.5 % rms on the diagonal and 1.5 % rms cross-axis.
    pub fn draw(rng: &mut SimRng) -> Self {
        let hard_iron_gauss = Vector3::new(
            rng.range(-0.1, 0.1),
            rng.range(-0.1, 0.1),
            rng.range(-0.1, 0.1),
        );
        let diag = rng.normal3(0.025);
        let cross = rng.normal3(0.015);
        let soft_iron = Matrix3::new(
            1.0 + diag.x,
            cross.z,
            cross.y,
            cross.z,
            1.0 + diag.y,
            cross.x,
            cross.y,
            cross.x,
            1.0 + diag.z,
        );
        Self {
            hard_iron_gauss,
            soft_iron,
        }
    }

    /// The distorted field for a true `field_gauss`, without noise.
    pub fn apply(&self, field_gauss: Vector3<f64>) -> Vector3<f64> {
        self.soft_iron * field_gauss + self.hard_iron_gauss
    }
}

fn quantize_clamp(value: f64, lsb: f64, min_count: i32, max_count: i32) -> i32 {
    let counts = (value / lsb).round();
    if counts.is_nan() {
        return 0;
    }
    (counts as i64).clamp(min_count as i64, max_count as i64) as i32
}

/// The ADXL345 accelerometer in full-resolution ±16 g mode.
#[derive(Debug, Clone)]
pub struct Adxl345 {
    /// This unit's constant errors (m/s²).
    pub errors: TriaxialErrors,
    noise_sigma_m_s2: f64,
    rng: SimRng,
}

impl Adxl345 {
    /// Output data rate used by the boards, Hz.
    pub const RATE_HZ: f64 = 200.0;
    /// One count, m/s² (3.9 mg).
    pub const LSB_M_S2: f64 = 0.0039 * STANDARD_GRAVITY_M_S2;
    /// Full-resolution ±16 g: 13-bit two's complement.
    pub const MIN_COUNT: i32 = -4096;
    /// See [`Self::MIN_COUNT`].
    pub const MAX_COUNT: i32 = 4095;

    /// A unit with errors drawn from `rng` at `level`.
    pub fn new(level: ErrorLevel, mut rng: SimRng) -> Self {
        match level {
            ErrorLevel::Ideal => Self {
                errors: TriaxialErrors::none(),
                noise_sigma_m_s2: 0.0,
                rng,
            },
            ErrorLevel::Realistic => Self {
                // Residual offset after trim ~8 mg, sensitivity tolerance ~1 %, noise ~1.1 LSB
                // rms at 200 Hz.
                errors: TriaxialErrors::draw(&mut rng, 0.008 * STANDARD_GRAVITY_M_S2, 0.01),
                noise_sigma_m_s2: 1.1 * Self::LSB_M_S2,
                rng,
            },
            ErrorLevel::Uncalibrated => {
                // The datasheet's 0 g offset spread (±150 mg x/y, ±250 mg z at the limits;
                // a soldered part typically reads tens of mg, z the most) and its
                // sensitivity tolerance, ±1–2 %.
                let g = STANDARD_GRAVITY_M_S2;
                let bias = Vector3::new(
                    0.035 * g * rng.normal(),
                    0.035 * g * rng.normal(),
                    0.05 * g * rng.normal(),
                );
                Self {
                    errors: TriaxialErrors {
                        bias,
                        scale_error: rng.normal3(0.012),
                    },
                    noise_sigma_m_s2: 1.1 * Self::LSB_M_S2,
                    rng,
                }
            }
        }
    }

    /// Raw counts for a true specific force (m/s², sensor frame).
    pub fn sample_counts(&mut self, specific_force_in_sensor: Vector3<f64>) -> [i16; 3] {
        let measured =
            self.errors.apply(specific_force_in_sensor) + self.rng.normal3(self.noise_sigma_m_s2);
        let q = |v: f64| quantize_clamp(v, Self::LSB_M_S2, Self::MIN_COUNT, Self::MAX_COUNT) as i16;
        [q(measured.x), q(measured.y), q(measured.z)]
    }

    /// The firmware's conversion of counts to m/s² (nominal scale).
    pub fn counts_to_m_s2(counts: [i16; 3]) -> Vector3<f64> {
        Vector3::new(counts[0] as f64, counts[1] as f64, counts[2] as f64) * Self::LSB_M_S2
    }
}

/// The LPY5150AL gyroscope read through the microcontroller's 12-bit ADC.
#[derive(Debug, Clone)]
pub struct Lpy5150al {
    /// This unit's constant errors (rad/s).
    pub errors: TriaxialErrors,
    noise_sigma_rad_s: f64,
    rng: SimRng,
}

impl Lpy5150al {
    /// ADC sampling rate used by the boards, Hz.
    pub const RATE_HZ: f64 = 200.0;
    /// Sensitivity of the 1× outputs, volts per °/s.
    pub const VOLTS_PER_DPS: f64 = 0.000_67;
    /// Zero-rate output level, volts.
    pub const ZERO_RATE_VOLTS: f64 = 1.23;
    /// ADC reference, volts.
    pub const ADC_REF_VOLTS: f64 = 3.3;
    /// ADC full scale (12 bits).
    pub const ADC_MAX_COUNT: i32 = 4095;
    /// Output swing limit of the gyro: ±1500 °/s.
    pub const RANGE_DPS: f64 = 1500.0;

    /// A unit with errors drawn from `rng` at `level`.
    pub fn new(level: ErrorLevel, mut rng: SimRng) -> Self {
        match level {
            ErrorLevel::Ideal => Self {
                errors: TriaxialErrors::none(),
                noise_sigma_rad_s: 0.0,
                rng,
            },
            ErrorLevel::Realistic => Self {
                // Residual zero-rate error after the rest capture ~0.3 °/s, sensitivity ~2 %,
                // rate noise density ~0.035 °/s/√Hz over the ~100 Hz band: ~0.35 °/s rms.
                errors: TriaxialErrors::draw(&mut rng, 0.3_f64.to_radians(), 0.02),
                noise_sigma_rad_s: 0.35_f64.to_radians(),
                rng,
            },
            // Before any zero-rate capture: the 1.23 V zero-rate level's spread and the ADC
            // reference's tolerance together, about 2 °/s rms (a couple of ADC counts).
            ErrorLevel::Uncalibrated => Self {
                errors: TriaxialErrors::draw(&mut rng, 2.0_f64.to_radians(), 0.02),
                noise_sigma_rad_s: 0.35_f64.to_radians(),
                rng,
            },
        }
    }

    fn volts_per_rad_s() -> f64 {
        Self::VOLTS_PER_DPS * 180.0 / core::f64::consts::PI
    }

    /// Raw ADC counts (0…4095) for a true angular rate (rad/s, sensor frame).
    pub fn sample_counts(&mut self, omega_in_sensor: Vector3<f64>) -> [u16; 3] {
        let measured =
            self.errors.apply(omega_in_sensor) + self.rng.normal3(self.noise_sigma_rad_s);
        let range_rad_s = Self::RANGE_DPS.to_radians();
        let lsb_volts = Self::ADC_REF_VOLTS / (Self::ADC_MAX_COUNT as f64 + 1.0);
        let to_counts = |rate: f64| {
            let volts = Self::ZERO_RATE_VOLTS
                + rate.clamp(-range_rad_s, range_rad_s) * Self::volts_per_rad_s();
            quantize_clamp(volts, lsb_volts, 0, Self::ADC_MAX_COUNT) as u16
        };
        [
            to_counts(measured.x),
            to_counts(measured.y),
            to_counts(measured.z),
        ]
    }

    /// The firmware's conversion of ADC counts to rad/s (nominal zero level and sensitivity).
    pub fn counts_to_rad_s(counts: [u16; 3]) -> Vector3<f64> {
        let lsb_volts = Self::ADC_REF_VOLTS / (Self::ADC_MAX_COUNT as f64 + 1.0);
        let rate =
            |c: u16| (c as f64 * lsb_volts - Self::ZERO_RATE_VOLTS) / Self::volts_per_rad_s();
        Vector3::new(rate(counts[0]), rate(counts[1]), rate(counts[2]))
    }

    /// One ADC count expressed in rad/s: the gyro's quantization step (~1.2 °/s).
    pub fn lsb_rad_s() -> f64 {
        Self::ADC_REF_VOLTS / (Self::ADC_MAX_COUNT as f64 + 1.0) / Self::volts_per_rad_s()
    }
}

/// The HMC5843 magnetometer at its ±1.0 Ga gain.
///
/// A reading is `errors.apply(iron.apply(field))` plus noise: [`Hmc5843::iron`] is the
/// board's hard and soft iron before a user calibration ([`ErrorLevel::Uncalibrated`];
/// none otherwise), [`Hmc5843::errors`] the residual a calibration leaves
/// ([`ErrorLevel::Realistic`]; none otherwise).
#[derive(Debug, Clone)]
pub struct Hmc5843 {
    /// This unit's residual errors after a field calibration (gauss): hard-iron bias and
    /// soft-iron scale.
    pub errors: TriaxialErrors,
    /// The board's uncalibrated hard and soft iron.
    pub iron: IronErrors,
    noise_sigma_gauss: f64,
    rng: SimRng,
}

impl Hmc5843 {
    /// Continuous measurement rate used by the boards, Hz (the chip's maximum).
    pub const RATE_HZ: f64 = 50.0;
    /// Counts per gauss at gain setting 1 (±1.0 Ga).
    pub const COUNTS_PER_GAUSS: f64 = 1300.0;
    /// 12-bit signed output.
    pub const MIN_COUNT: i32 = -2048;
    /// See [`Self::MIN_COUNT`].
    pub const MAX_COUNT: i32 = 2047;

    /// A unit with errors drawn from `rng` at `level`.
    pub fn new(level: ErrorLevel, mut rng: SimRng) -> Self {
        match level {
            ErrorLevel::Ideal => Self {
                errors: TriaxialErrors::none(),
                iron: IronErrors::none(),
                noise_sigma_gauss: 0.0,
                rng,
            },
            ErrorLevel::Realistic => Self {
                // Residual hard iron after a field calibration ~5 mGa, soft iron ~2 %,
                // noise ~2 mGa rms.
                errors: TriaxialErrors::draw(&mut rng, 0.005, 0.02),
                iron: IronErrors::none(),
                noise_sigma_gauss: 0.002,
                rng,
            },
            ErrorLevel::Uncalibrated => Self {
                errors: TriaxialErrors::none(),
                iron: IronErrors::draw(&mut rng),
                noise_sigma_gauss: 0.002,
                rng,
            },
        }
    }

    /// Raw counts for a true field (gauss, sensor frame).
    pub fn sample_counts(&mut self, field_in_sensor_gauss: Vector3<f64>) -> [i16; 3] {
        let measured = self.errors.apply(self.iron.apply(field_in_sensor_gauss))
            + self.rng.normal3(self.noise_sigma_gauss);
        let q = |v: f64| {
            quantize_clamp(
                v,
                1.0 / Self::COUNTS_PER_GAUSS,
                Self::MIN_COUNT,
                Self::MAX_COUNT,
            ) as i16
        };
        [q(measured.x), q(measured.y), q(measured.z)]
    }

    /// The firmware's conversion of counts to gauss.
    pub fn counts_to_gauss(counts: [i16; 3]) -> Vector3<f64> {
        Vector3::new(counts[0] as f64, counts[1] as f64, counts[2] as f64) / Self::COUNTS_PER_GAUSS
    }
}

/// The earth's magnetic field in the world frame (ENU), gauss.
///
/// `total_gauss` and `dip_rad` (inclination, positive downward) default to Seoul's:
/// about 0.50 G and 53.5°. Magnetic north is taken as the world's y axis.
pub fn earth_field_in_world(total_gauss: f64, dip_rad: f64) -> Vector3<f64> {
    Vector3::new(
        0.0,
        total_gauss * dip_rad.cos(),
        -total_gauss * dip_rad.sin(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ideal_accelerometer_at_rest_reads_one_g_within_a_count() {
        let mut acc = Adxl345::new(ErrorLevel::Ideal, SimRng::new(1));
        let counts = acc.sample_counts(Vector3::new(0.0, 0.0, STANDARD_GRAVITY_M_S2));
        let back = Adxl345::counts_to_m_s2(counts);
        assert!((back.z - STANDARD_GRAVITY_M_S2).abs() <= Adxl345::LSB_M_S2);
        assert_eq!(counts[0], 0);
    }

    #[test]
    fn accelerometer_clips_at_sixteen_g() {
        let mut acc = Adxl345::new(ErrorLevel::Ideal, SimRng::new(1));
        let counts = acc.sample_counts(Vector3::new(1000.0, -1000.0, 0.0));
        assert_eq!(counts[0] as i32, Adxl345::MAX_COUNT);
        assert_eq!(counts[1] as i32, Adxl345::MIN_COUNT);
    }

    #[test]
    fn ideal_gyro_round_trips_within_one_adc_step() {
        let mut gyro = Lpy5150al::new(ErrorLevel::Ideal, SimRng::new(2));
        let omega = Vector3::new(1.0, -2.0, 0.3);
        let back = Lpy5150al::counts_to_rad_s(gyro.sample_counts(omega));
        assert!((back - omega).amax() <= Lpy5150al::lsb_rad_s());
    }

    #[test]
    fn gyro_clips_at_its_range() {
        let mut gyro = Lpy5150al::new(ErrorLevel::Ideal, SimRng::new(2));
        let back = Lpy5150al::counts_to_rad_s(gyro.sample_counts(Vector3::new(100.0, 0.0, 0.0)));
        assert!(back.x <= 1500_f64.to_radians() + Lpy5150al::lsb_rad_s());
    }

    #[test]
    fn magnetometer_reads_the_earth_field() {
        let mut mag = Hmc5843::new(ErrorLevel::Ideal, SimRng::new(3));
        let field = earth_field_in_world(0.5, 53.5_f64.to_radians());
        let back = Hmc5843::counts_to_gauss(mag.sample_counts(field));
        assert!((back - field).amax() <= 1.0 / Hmc5843::COUNTS_PER_GAUSS);
        assert!(
            field.z < 0.0,
            "the field dips downward in the northern hemisphere"
        );
    }

    #[test]
    fn realistic_noise_is_near_datasheet() {
        let mut acc = Adxl345::new(ErrorLevel::Realistic, SimRng::new(4));
        let n = 4000;
        let zs: Vec<f64> = (0..n)
            .map(|_| Adxl345::counts_to_m_s2(acc.sample_counts(Vector3::zeros())).x)
            .collect();
        let mean = zs.iter().sum::<f64>() / n as f64;
        let sd = (zs.iter().map(|z| (z - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
        assert!(
            sd > 0.5 * Adxl345::LSB_M_S2 && sd < 2.0 * Adxl345::LSB_M_S2,
            "sd {sd}"
        );
    }

    #[test]
    fn uncalibrated_boards_carry_seeded_iron_and_offsets_of_a_real_board() {
        let mag = |seed| Hmc5843::new(ErrorLevel::Uncalibrated, SimRng::new(seed));
        assert_eq!(mag(5).iron, mag(5).iron);
        assert_ne!(mag(5).iron, mag(6).iron);
        let mut largest_hard_gauss: f64 = 0.0;
        for seed in 0..64 {
            let m = mag(seed);
            assert_eq!(m.errors, TriaxialErrors::none());
            let hard = m.iron.hard_iron_gauss;
            assert!(hard.amax() <= 0.1, "{hard}");
            largest_hard_gauss = largest_hard_gauss.max(hard.amax());
            let soft = m.iron.soft_iron;
            assert_eq!(soft, soft.transpose());
            let off_identity = soft - Matrix3::identity();
            assert!(off_identity.amax() < 0.12, "{soft}");
            assert!(off_identity.amax() > 0.003, "{soft}");
            let acc = Adxl345::new(ErrorLevel::Uncalibrated, SimRng::new(seed));
            assert!(acc.errors.bias.amax() < 0.25 * STANDARD_GRAVITY_M_S2);
            assert!(acc.errors.scale_error.amax() < 0.06);
        }
        // Tens of mG up to about 0.1 G.
        assert!(largest_hard_gauss > 0.08, "{largest_hard_gauss}");
        // The residual level keeps no iron.
        assert_eq!(
            Hmc5843::new(ErrorLevel::Realistic, SimRng::new(5)).iron,
            IronErrors::none()
        );
        // Accelerometer offsets of tens of mg, well above the calibrated residual.
        let spread = |level| {
            (0..64)
                .map(|seed| {
                    Adxl345::new(level, SimRng::new(seed))
                        .errors
                        .bias
                        .norm_squared()
                })
                .sum::<f64>()
                .sqrt()
                / 8.0
                / STANDARD_GRAVITY_M_S2
        };
        let (raw, residual) = (
            spread(ErrorLevel::Uncalibrated),
            spread(ErrorLevel::Realistic),
        );
        assert!(raw > 0.04 && raw < 0.1, "{raw} g");
        assert!(raw > 4.0 * residual, "{raw} vs {residual}");
    }

    #[test]
    fn an_uncalibrated_magnetometer_reads_its_iron_distorted_field() {
        let mut mag = Hmc5843::new(ErrorLevel::Uncalibrated, SimRng::new(9));
        let field = Vector3::new(0.2, -0.3, 0.35);
        let expected = mag.iron.apply(field);
        let n = 400;
        let mean = (0..n)
            .map(|_| Hmc5843::counts_to_gauss(mag.sample_counts(field)))
            .sum::<Vector3<f64>>()
            / n as f64;
        assert!((mean - expected).amax() < 0.001, "{mean} vs {expected}");
        assert!(
            (mean - field).amax() > 0.01,
            "the iron shows: {mean} vs {field}"
        );
    }
}
