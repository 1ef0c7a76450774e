//! `swing OUT_DIR [TAKES [SECS]]`: simulated swings (issue 19) in the IMU CSV layout: a board on a
//! lever 0.3 m below a horizontal pivot, swinging 0.67 Hz with a 5.4° amplitude (median rate
//! about 16°/s), moving from the first sample, 22 s per take (or SECS), in a random mount and heading
//! per take. ubk-sim's sensor models (realistic errors, the boards' counts); the gyro sampled
//! at 50 Hz and the accelerometer at 26 Hz, held in a 100 Hz stream (magnetometer with the
//! gyro). Reference orientation and `movement` = 1 on every row.
use std::io::Write;

use nalgebra::{UnitQuaternion, Vector3};
use ubk_sim::rng::SimRng;
use ubk_sim::sensors::{
    Adxl345, ErrorLevel, Hmc5843, Lpy5150al, STANDARD_GRAVITY_M_S2, earth_field_in_world,
};

const OUT_HZ: f64 = 100.0;
const GYRO_HZ: f64 = 50.0;
const ACCEL_HZ: f64 = 26.0;
const SWING_HZ: f64 = 0.67;
const AMPLITUDE_DEG: f64 = 5.4;
const LEVER_M: f64 = 0.3;

struct State {
    world_from_sensor: UnitQuaternion<f64>,
    omega_sensor: Vector3<f64>,
    specific_force_sensor: Vector3<f64>,
}

fn state(t: f64, axis: &nalgebra::Unit<Vector3<f64>>, base: &UnitQuaternion<f64>, phase: f64) -> State {
    let w = 2.0 * std::f64::consts::PI * SWING_HZ;
    let a = AMPLITUDE_DEG.to_radians();
    let theta = a * (w * t + phase).sin();
    let theta_d = a * w * (w * t + phase).cos();
    let theta_dd = -a * w * w * (w * t + phase).sin();
    let swing = UnitQuaternion::from_axis_angle(axis, theta);
    let q = swing * base;
    let d = swing * Vector3::new(0.0, 0.0, -LEVER_M);
    let u = axis.into_inner();
    let acc = theta_dd * u.cross(&d) + theta_d * theta_d * u.cross(&u.cross(&d));
    let f_world = acc + Vector3::new(0.0, 0.0, STANDARD_GRAVITY_M_S2);
    State {
        world_from_sensor: q,
        omega_sensor: q.inverse() * (u * theta_d),
        specific_force_sensor: q.inverse() * f_world,
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::path::PathBuf::from(std::env::args().nth(1).ok_or("usage: swing OUT [TAKES]")?);
    let takes: u64 = std::env::args().nth(2).map_or(Ok(30), |s| s.parse())?;
    let take_secs: f64 = std::env::args().nth(3).map_or(Ok(22.0), |s| s.parse())?;
    std::fs::create_dir_all(&out)?;
    let field = earth_field_in_world(0.5, 60f64.to_radians());
    for take in 0..takes {
        let mut rng = SimRng::new(1900 + take);
        let mut gyro = Lpy5150al::new(ErrorLevel::Realistic, rng.fork(1));
        let mut accel = Adxl345::new(ErrorLevel::Realistic, rng.fork(2));
        let mut mag = Hmc5843::new(ErrorLevel::Realistic, rng.fork(3));
        let heading = rng.range(0.0, 2.0 * std::f64::consts::PI);
        let axis = nalgebra::Unit::new_normalize(Vector3::new(heading.cos(), heading.sin(), 0.0));
        let base = UnitQuaternion::from_scaled_axis(rng.normal3(1.5));
        let phase = rng.range(0.0, 2.0 * std::f64::consts::PI);
        let path = out.join(format!("swing_{take:02}.csv"));
        let mut f = std::io::BufWriter::new(std::fs::File::create(&path)?);
        writeln!(f, "t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z,opt_w,opt_x,opt_y,opt_z,movement")?;
        let (mut g_last, mut m_last, mut a_last) = (None, None, None);
        let (mut next_g, mut next_a) = (0usize, 0usize);
        let n = (take_secs * OUT_HZ) as usize;
        for i in 0..n {
            let t = i as f64 / OUT_HZ;
            // Sensor samples due by now, each taken at its own instant.
            while next_g as f64 / GYRO_HZ <= t + 1e-9 {
                let ts = next_g as f64 / GYRO_HZ;
                let s = state(ts, &axis, &base, phase);
                g_last = Some(Lpy5150al::counts_to_rad_s(gyro.sample_counts(s.omega_sensor)));
                let b = s.world_from_sensor.inverse() * field;
                m_last = Some(Hmc5843::counts_to_gauss(mag.sample_counts(b)) * 100.0);
                next_g += 1;
            }
            while next_a as f64 / ACCEL_HZ <= t + 1e-9 {
                let ts = next_a as f64 / ACCEL_HZ;
                let s = state(ts, &axis, &base, phase);
                a_last = Some(Adxl345::counts_to_m_s2(accel.sample_counts(s.specific_force_sensor)));
                next_a += 1;
            }
            let (Some(g), Some(a), Some(m)) = (g_last, a_last, m_last) else { continue };
            let q = state(t, &axis, &base, phase).world_from_sensor;
            writeln!(
                f,
                "{t:.4},{},{},{},{},{},{},{},{},{},{},{},{},{},1",
                g.x, g.y, g.z, a.x, a.y, a.z, m.x, m.y, m.z, q.w, q.i, q.j, q.k
            )?;
        }
        println!("{}", path.display());
    }
    Ok(())
}
