//! `fusion-trace FILE.csv`: per sample `w,x,y,z,rest,bx,by,bz` of ubk's 6D estimate.
use std::io::{BufRead, Write};

use ubk_core::fusion::{Fusion, FusionConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args().nth(1).ok_or("usage: fusion-trace FILE.csv")?;
    let rows: Vec<Vec<f64>> = std::io::BufReader::new(std::fs::File::open(&path)?)
        .lines()
        .skip(1)
        .map(|l| Ok(l?.split(',').map(|v| v.parse().unwrap_or(f64::NAN)).collect()))
        .collect::<Result<_, std::io::Error>>()?;
    let n = rows.len();
    let dt = (rows[n - 1][0] - rows[0][0]) / (n - 1) as f64;
    let mut f = Fusion::new(FusionConfig::default(), dt as f32).map_err(|e| e.to_string())?;
    let out = std::io::stdout();
    let mut out = std::io::BufWriter::new(out.lock());
    for r in &rows {
        let g = [r[1] as f32, r[2] as f32, r[3] as f32];
        let a = [r[4] as f32, r[5] as f32, r[6] as f32];
        let _ = f.update_imu(g, a);
        let q = f.world_from_sensor_6d();
        let b = f.gyro_bias_rad_s();
        writeln!(out, "{},{},{},{},{},{},{},{}", q.w, q.x, q.y, q.z, u8::from(f.flags().rest), b[0], b[1], b[2])?;
    }
    Ok(())
}
