//! End to end: a simulated board with its uncalibrated sensor errors (hard and soft iron,
//! accelerometer offsets and scale) is tumbled for 20 s; the host fits the magnetometer and
//! the accelerometer from the raw counts alone, and the corrected field and gravity
//! directions come out within the sensors' noise, the heading error from degrees to a
//! fraction of one.

use nalgebra::Vector3;
use ubk_host::board_calibration::{accel, mag};
use ubk_sim::motion::Tumble;
use ubk_sim::rng::SimRng;
use ubk_sim::sensors::{
    Adxl345, ErrorLevel, Hmc5843, Lpy5150al, STANDARD_GRAVITY_M_S2, earth_field_in_world,
};
use ubk_sim::subject::tumble_truth_at;

/// Sensor periods per magnetometer reading (200 Hz / 50 Hz).
const MAG_DECIMATION: usize = 4;

fn f64s<T: Into<f64> + Copy>(c: [T; 3]) -> Vector3<f64> {
    Vector3::new(c[0].into(), c[1].into(), c[2].into())
}

/// Heading of a world-frame field, radians from north (+y) towards east (+x).
fn heading_rad(field_in_world: &Vector3<f64>) -> f64 {
    field_in_world.x.atan2(field_in_world.y)
}

fn angle_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.angle(b).to_degrees()
}

fn rms(values: &[f64]) -> f64 {
    (values.iter().map(|v| v * v).sum::<f64>() / values.len() as f64).sqrt()
}

struct Tumbled {
    accel_counts: Vec<Vector3<f64>>,
    gyro_rad_s: Vec<Vector3<f64>>,
    /// True specific force direction, board frame, per sensor period.
    up_in_board: Vec<Vector3<f64>>,
    mag_counts: Vec<Vector3<f64>>,
    /// Per magnetometer reading: the true `world_from_board` and the iron-distorted field
    /// without noise, counts.
    mag_truth: Vec<(nalgebra::UnitQuaternion<f64>, Vector3<f64>)>,
}

fn tumble_board(
    seed: u64,
    accel: &mut Adxl345,
    gyro: &mut Lpy5150al,
    magnetometer: &mut Hmc5843,
) -> Tumbled {
    let tumble = Tumble::new(seed);
    let field_in_world = earth_field_in_world(0.5, 53.5_f64.to_radians());
    let held_at = Vector3::new(0.3, 0.2, 1.1);
    let mut out = Tumbled {
        accel_counts: Vec::new(),
        gyro_rad_s: Vec::new(),
        up_in_board: Vec::new(),
        mag_counts: Vec::new(),
        mag_truth: Vec::new(),
    };
    let ticks = (tumble.duration_secs() * Adxl345::RATE_HZ).ceil() as usize;
    for tick in 0..ticks {
        let t = tick as f64 / Adxl345::RATE_HZ;
        let truth = tumble_truth_at(&tumble, t, held_at);
        let f = truth.specific_force_in_sensor_m_s2;
        out.accel_counts.push(f64s(accel.sample_counts(f)));
        out.up_in_board.push(f.normalize());
        let gyro_counts = gyro.sample_counts(truth.omega_in_sensor_rad_s);
        out.gyro_rad_s.push(Lpy5150al::counts_to_rad_s(gyro_counts));
        if tick % MAG_DECIMATION == 0 {
            let field = truth.world_from_sensor.inverse() * field_in_world;
            out.mag_counts.push(f64s(magnetometer.sample_counts(field)));
            let distorted = magnetometer.iron.apply(field) * Hmc5843::COUNTS_PER_GAUSS;
            out.mag_truth.push((truth.world_from_sensor, distorted));
        }
    }
    out
}

#[test]
fn a_tumble_calibrates_the_magnetometer_and_the_accelerometer_from_raw_counts() {
    let g = STANDARD_GRAVITY_M_S2;
    for seed in 1..=4 {
        let root = SimRng::new(seed);
        let mut acc = Adxl345::new(ErrorLevel::Uncalibrated, root.fork(1));
        let mut gyro = Lpy5150al::new(ErrorLevel::Uncalibrated, root.fork(2));
        let mut magnetometer = Hmc5843::new(ErrorLevel::Uncalibrated, root.fork(3));
        let data = tumble_board(seed, &mut acc, &mut gyro, &mut magnetometer);

        // The magnetometer: hard iron recovered within a count, soft iron within noise.
        let mag_fit = match mag::fit(&data.mag_counts) {
            Ok(fit) => fit,
            Err(e) => panic!("seed {seed}: {e}"),
        };
        let iron = magnetometer.iron;
        let true_offset = iron.hard_iron_gauss * Hmc5843::COUNTS_PER_GAUSS;
        let offset_error = (mag_fit.offset_counts - true_offset).amax();
        let product = mag_fit.soft_iron * iron.soft_iron;
        let shape_error =
            (product / (product.trace() / 3.0) - nalgebra::Matrix3::identity()).amax();
        assert!(
            offset_error < 1.5,
            "seed {seed}: offset off by {offset_error} counts"
        );
        assert!(
            shape_error < 0.006,
            "seed {seed}: soft iron off by {shape_error}"
        );

        // Corrected field directions against the truth: within the noise (2.6 counts of
        // ~650, about 0.25° per reading), where the raw ones are degrees off.
        let field_in_world = earth_field_in_world(0.5, 53.5_f64.to_radians());
        let mut raw_deg = Vec::new();
        let mut corrected_deg = Vec::new();
        let mut heading_before_deg = Vec::new();
        let mut heading_after_deg = Vec::new();
        let true_heading = heading_rad(&field_in_world);
        for (counts, (world_from_board, distorted)) in data.mag_counts.iter().zip(&data.mag_truth) {
            let truth = world_from_board.inverse() * field_in_world;
            raw_deg.push(angle_deg(counts, &truth));
            corrected_deg.push(angle_deg(&mag_fit.correct(counts), &truth));
            // The heading a fusion would take, with the true tilt and without the noise:
            // the calibration's own error.
            let wrap = |a: f64| {
                (a + core::f64::consts::PI).rem_euclid(core::f64::consts::TAU)
                    - core::f64::consts::PI
            };
            let before = heading_rad(&(world_from_board * distorted));
            let after = heading_rad(&(world_from_board * mag_fit.correct(distorted)));
            heading_before_deg.push(wrap(before - true_heading).to_degrees());
            heading_after_deg.push(wrap(after - true_heading).to_degrees());
        }
        let (raw, corrected) = (rms(&raw_deg), rms(&corrected_deg));
        let (before, after) = (rms(&heading_before_deg), rms(&heading_after_deg));
        let after_max = heading_after_deg
            .iter()
            .fold(0.0_f64, |m, h| m.max(h.abs()));

        // The accelerometer, from the tumble's still moments alone.
        let acc_fit = match accel::fit_stream(
            &data.accel_counts,
            &data.gyro_rad_s,
            Adxl345::RATE_HZ,
            Adxl345::LSB_M_S2,
            g,
        ) {
            Ok(fit) => fit,
            Err(e) => panic!("seed {seed}: {e}"),
        };
        let true_offset = acc.errors.bias / Adxl345::LSB_M_S2;
        let true_scale = acc.errors.scale_error.map(|e| 1.0 / (1.0 + e));
        assert!(
            (acc_fit.offset_counts - true_offset).amax() < 1.5,
            "seed {seed}: accel offset {} vs {true_offset}",
            acc_fit.offset_counts
        );
        assert!(
            (acc_fit.scale - true_scale).amax() < 0.003,
            "seed {seed}: accel scale {} vs {true_scale}",
            acc_fit.scale
        );
        // Gravity's direction at the still moments, before and after.
        let periods = accel::still_periods(
            &data.accel_counts,
            &data.gyro_rad_s,
            Adxl345::RATE_HZ,
            Adxl345::LSB_M_S2,
            &accel::StillLimits::default(),
        )
        .unwrap();
        let mut gravity_before = Vec::new();
        let mut gravity_after = Vec::new();
        for p in &periods {
            let up = data.up_in_board[(p.samples.start + p.samples.end) / 2];
            gravity_before.push(angle_deg(&p.mean_counts, &up));
            gravity_after.push(angle_deg(
                &acc_fit.correct_m_s2(&p.mean_counts, Adxl345::LSB_M_S2),
                &up,
            ));
        }
        let (g_before, g_after) = (rms(&gravity_before), rms(&gravity_after));

        eprintln!(
            "seed {seed}: mag {} of 26 directions, residual {:.2} %, norm spread {:.1} % → {:.2} %; \
             field direction {raw:.2}° → {corrected:.2}° rms; heading {before:.2}° → {after:.3}° rms ({after_max:.3}° max); \
             accel {} still moments, gravity direction {g_before:.2}° → {g_after:.3}° rms",
            mag_fit.quality.directions_covered,
            mag_fit.quality.residual_pct,
            mag_fit.quality.norm_spread_before_pct,
            mag_fit.quality.norm_spread_after_pct,
            acc_fit.still_moments,
        );
        assert!(raw > 2.0, "seed {seed}: the iron bends the field by {raw}°");
        assert!(corrected < 0.4, "seed {seed}: {corrected}° left");
        assert!(
            before > 1.0,
            "seed {seed}: uncalibrated heading error {before}°"
        );
        assert!(
            after < 0.3 && after_max < 0.6,
            "seed {seed}: heading {after}° rms, {after_max}° max"
        );
        assert!(
            g_before > 0.5,
            "seed {seed}: offsets tilt gravity by {g_before}°"
        );
        assert!(g_after < 0.1, "seed {seed}: {g_after}° left");
    }
}
