//! The stages of `ubk bench solve`'s `.sto` measurement, one by one: reading the file,
//! parsing it, solving every row per frame on one thread, writing the CSV export; then the
//! whole of it as the bench times it, each frame exported as it is solved
//! ([`ubk_eval::bench_solve::sto_per_frame`]).
//!
//! ```text
//! cargo run --release -p ubk-eval --example solve_stages [frames] [keep_dir]
//! ```
//!
//! The `.sto` is the bench's own ([`ubk_eval::bench_solve::sto_text`]: the simulator's
//! random script 1 through non-trivial mounts, 1° of white noise, nine decimals), so the
//! stages cost here what they cost there; no accuracy part, so that a profiler
//! (`valgrind --tool=callgrind`) can run it on a few thousand frames. With `keep_dir`, the
//! `.sto`, the CSV and `joints.bin` (every frame's eleven joint variables, the bits of each
//! `f64` little-endian) are written there and kept, to compare what two builds solve and
//! write.

use std::path::PathBuf;
use std::time::Instant;
use ubk_core::model::{BodyModel, SegmentMap};
use ubk_eval::bench_solve::{mounts, sto_text};
use ubk_host::export::{export_file, write_csv};
use ubk_host::offline::solve_rows;
use ubk_host::sto::{UpAxis, default_sto_column, read_sto};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let frames: usize = args
        .next()
        .map(|a| a.parse())
        .transpose()?
        .unwrap_or(30_000);
    let keep = args.next().map(PathBuf::from);
    let model = BodyModel::from_height(1.75)?.with_mounts(mounts());
    let dir = keep.clone().unwrap_or_else(|| {
        std::env::temp_dir().join(format!("ubk-solve-stages-{}", std::process::id()))
    });
    std::fs::create_dir_all(&dir)?;
    let sto_path = dir.join("take.sto");
    let csv_path = dir.join("out.csv");
    std::fs::write(&sto_path, sto_text(&model, frames))?;
    let names = SegmentMap::from_fn(|s| default_sto_column(s).to_string());
    let mut best = [f64::INFINITY; 5];
    // The best pass of the frame-by-frame solve and export: what `ubk bench solve` reports.
    let mut best_streamed = f64::INFINITY;
    let mut memory = Vec::new();
    let mut joints = Vec::new();
    for _ in 0..3 {
        // As in the bench: each pass writes a new file, not over the last pass's (see
        // `ubk_eval::bench_solve::fresh_output`).
        ubk_eval::bench_solve::fresh_output(&csv_path)?;
        let t0 = Instant::now();
        let text = std::fs::read_to_string(&sto_path)?;
        let t1 = Instant::now();
        let rows = read_sto(&text, &names, UpAxis::Y)?;
        let t2 = Instant::now();
        let (solved, _) = solve_rows(&rows, &model, None, &mut |_| {});
        let t3 = Instant::now();
        export_file(&csv_path, &solved, &model, &mut |_| {})?;
        let t4 = Instant::now();
        // The same CSV into memory: the export's formatting without the file system's part.
        memory.clear();
        write_csv(&mut memory, &solved, &mut |_| {})?;
        let t5 = Instant::now();
        joints = solved
            .iter()
            .flat_map(|f| f.joints.to_array())
            .flat_map(f64::to_le_bytes)
            .collect();
        let n = solved.len().max(1) as f64;
        let stages = [(t0, t1), (t1, t2), (t2, t3), (t3, t4), (t4, t5)];
        for (b, (a, z)) in best.iter_mut().zip(stages) {
            *b = b.min(1e6 * (z - a).as_secs_f64() / n);
        }
        ubk_eval::bench_solve::fresh_output(&csv_path)?;
        let t6 = Instant::now();
        ubk_eval::bench_solve::sto_per_frame(&sto_path, &csv_path, &model)?;
        best_streamed = best_streamed.min(1e6 * t6.elapsed().as_secs_f64() / n);
    }
    let total: f64 = best[..4].iter().sum();
    println!(
        "µs/frame (best of 3 per stage): read {:.3}  parse {:.3}  solve {:.3}  export {:.3}  sum {:.3}  (CSV into memory {:.3}); solved and exported frame by frame, the whole: {:.3}",
        best[0], best[1], best[2], best[3], total, best[4], best_streamed
    );
    if keep.is_some() {
        std::fs::write(dir.join("joints.bin"), &joints)?;
    } else {
        let _ = std::fs::remove_dir_all(&dir);
    }
    Ok(())
}
