//! `fusion-trace FILE.csv [MAG_LAG_SECS [SX,SY,SZ]]`: per sample
//! `w,x,y,z,rest,bx,by,bz,w9,x9,y9,z9,mag_disturbed,heading_initialized` of ubk's 6D and 9D
//! estimates (the gyro scaled by `1 + S` per axis, as `ubk eval fusion` applies its
//! estimated scale correction).
use std::io::{BufRead, Write};

use ubk_core::fusion::{Fusion, FusionConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = args.next().ok_or("usage: fusion-trace FILE.csv [MAG_LAG_SECS [SX,SY,SZ]]")?;
    let mag_lag_secs: f32 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(0.0);
    let scale: Vec<f64> = args
        .next()
        .map(|s| s.split(',').map(str::parse).collect::<Result<_, _>>())
        .transpose()?
        .unwrap_or_else(|| vec![0.0; 3]);
    let rows: Vec<Vec<f64>> = std::io::BufReader::new(std::fs::File::open(&path)?)
        .lines()
        .skip(1)
        .map(|l| Ok(l?.split(',').map(|v| v.parse().unwrap_or(f64::NAN)).collect()))
        .collect::<Result<_, std::io::Error>>()?;
    let n = rows.len();
    let dt = (rows[n - 1][0] - rows[0][0]) / (n - 1) as f64;
    let config = FusionConfig { mag_lag_secs, ..FusionConfig::default() };
    let mut f = Fusion::new(config, dt as f32).map_err(|e| e.to_string())?;
    let out = std::io::stdout();
    let mut out = std::io::BufWriter::new(out.lock());
    for r in &rows {
        let g = [
            (f64::from(r[1] as f32) * (1.0 + scale[0])) as f32,
            (f64::from(r[2] as f32) * (1.0 + scale[1])) as f32,
            (f64::from(r[3] as f32) * (1.0 + scale[2])) as f32,
        ];
        let a = [r[4] as f32, r[5] as f32, r[6] as f32];
        let _ = f.update_imu(g, a);
        if r.len() >= 10 {
            let _ = f.update_mag([r[7] as f32, r[8] as f32, r[9] as f32]);
        }
        let q = f.world_from_sensor_6d();
        let q9 = f.world_from_sensor();
        let b = f.gyro_bias_rad_s();
        let fl = f.flags();
        writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            q.w, q.x, q.y, q.z, u8::from(fl.rest), b[0], b[1], b[2],
            q9.w, q9.x, q9.y, q9.z, u8::from(fl.mag_disturbed), u8::from(fl.heading_initialized)
        )?;
    }
    Ok(())
}
