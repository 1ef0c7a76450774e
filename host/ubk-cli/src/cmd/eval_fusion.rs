//! `ubk eval fusion`: scores the orientation filter on BROAD trials with BROAD's metric.
//!
//! Runs [`ubk_core::fusion`] with its default parameters (one set for every trial) in 9D and
//! 6D over every `*.csv.gz` trial in the folder, prints a per-trial table and, as the last
//! line, one JSON object with the means and the per-trial figures.

use std::path::PathBuf;

use anyhow::Context as _;
use ubk_core::fusion::FusionConfig;
use ubk_host::broad::{self, TrialScore};

/// Arguments of this subcommand.
#[derive(clap::Args)]
pub struct Args {
    /// Folder with the BROAD trials as gzip CSV (`<trial>.csv.gz`).
    #[arg(long, default_value = "../shared/data/broad")]
    pub dir: PathBuf,
    /// Worker threads (each loads and runs one trial at a time).
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
}

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    let paths = broad::trial_paths(&args.dir)
        .with_context(|| format!("listing BROAD trials in {}", args.dir.display()))?;
    anyhow::ensure!(
        !paths.is_empty(),
        "no *.csv.gz trials in {}",
        args.dir.display()
    );
    let config = FusionConfig::default();
    let threads = args.threads.clamp(1, 64);
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut results: Vec<Option<anyhow::Result<TrialScore>>> = Vec::new();
    results.resize_with(paths.len(), || None);
    let results = std::sync::Mutex::new(results);
    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(path) = paths.get(i) else { break };
                    let score = broad::read_trial(path)
                        .and_then(|trial| broad::score_trial(&trial, config))
                        .with_context(|| format!("trial {}", path.display()));
                    if let Ok(mut r) = results.lock() {
                        r[i] = Some(score);
                    }
                }
            });
        }
    });
    let results = results
        .into_inner()
        .map_err(|_| anyhow::anyhow!("a worker thread panicked"))?;
    let mut scores = Vec::with_capacity(results.len());
    for r in results {
        scores.push(r.context("a trial was not processed")??);
    }

    println!(
        "{:<48} {:>9} {:>11} {:>10} {:>10}",
        "trial", "total 9D", "heading 9D", "incl 9D", "incl 6D"
    );
    for s in &scores {
        println!(
            "{:<48} {:>9.2} {:>11.2} {:>10.2} {:>10.2}",
            s.name,
            s.errors_9d.total_deg,
            s.errors_9d.heading_deg,
            s.errors_9d.inclination_deg,
            s.errors_6d.inclination_deg
        );
    }
    let n = scores.len() as f64;
    let mean = |f: &dyn Fn(&TrialScore) -> f64| scores.iter().map(f).sum::<f64>() / n;
    let total = mean(&|s| s.errors_9d.total_deg);
    let heading = mean(&|s| s.errors_9d.heading_deg);
    let incl_9d = mean(&|s| s.errors_9d.inclination_deg);
    let incl_6d = mean(&|s| s.errors_6d.inclination_deg);
    println!(
        "{:<48} {:>9.2} {:>11.2} {:>10.2} {:>10.2}",
        format!("mean of {} trials (degrees, RMS over motion)", scores.len()),
        total,
        heading,
        incl_9d,
        incl_6d
    );
    let per_trial: Vec<_> = scores
        .iter()
        .map(|s| {
            serde_json::json!({
                "trial": s.name,
                "total_deg_9d": s.errors_9d.total_deg,
                "heading_deg_9d": s.errors_9d.heading_deg,
                "inclination_deg_9d": s.errors_9d.inclination_deg,
                "inclination_deg_6d": s.errors_6d.inclination_deg,
                "rejected_samples": s.rejected_samples,
            })
        })
        .collect();
    let summary = serde_json::json!({
        "trials": scores.len(),
        "mean_total_deg_9d": total,
        "mean_heading_deg_9d": heading,
        "mean_inclination_deg_9d": incl_9d,
        "mean_inclination_deg_6d": incl_6d,
        "per_trial": per_trial,
    });
    println!("{summary}");
    Ok(())
}
