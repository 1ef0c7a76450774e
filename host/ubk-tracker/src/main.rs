//! `ubk-tracker`: opens the tracker window (on the simulator unless told otherwise).

use anyhow::Context as _;
use clap::Parser;
use ubk_tracker::SETTINGS_KEY;
use ubk_tracker::app::{RunOptions, TrackerApp};
use ubk_tracker::settings::{Settings, SourceKind};
use ubk_tracker::test_pose::TestPose;

/// ubk's desktop tracker: live 3D body, sensors, calibration, plots, record and replay.
#[derive(Parser, Debug)]
#[command(version)]
struct Args {
    /// Run N frames on the simulator with continuous repaint, print frame times and quit.
    /// Last line JSON: frame_ms_median/p99 (eframe's frame time: everything but the buffer
    /// swap) and frame_interval_ms_median/p99 (wall clock frame to frame, with the swap,
    /// where a software rasteriser such as llvmpipe does its pixel work).
    #[arg(long, value_name = "N")]
    bench_frames: Option<u32>,
    /// Start on the simulator with this motion script (a–e, or random-N).
    #[arg(long)]
    script: Option<String>,
    /// Start replaying this recording.
    #[arg(long, conflicts_with = "script")]
    replay: Option<std::path::PathBuf>,
    /// Ignore the saved settings (they are still saved on exit unless --bench-frames).
    #[arg(long)]
    fresh: bool,
    /// Print the 3D view's rectangle to stdout once the body is drawn (screenshot check).
    #[arg(long)]
    print_view_rect: bool,
    /// Show a fixed pose instead of a source (screenshot check): `arms-crossed`.
    #[arg(long, hide = true, value_name = "NAME", conflicts_with_all = ["script", "replay", "bench_frames"])]
    test_pose: Option<String>,
    /// With --test-pose: write the 3D view's expected part at each pixel to this PGM once
    /// the view is drawn (screenshot check).
    #[arg(long, hide = true, value_name = "PGM", requires = "test_pose")]
    view_reference: Option<std::path::PathBuf>,
    /// Compare a screenshot of the 3D view (binary PPM, cropped to the view) against a
    /// reference written by --view-reference, print the result and exit (no window).
    #[arg(long, hide = true, num_args = 2, value_names = ["SHOT_PPM", "REFERENCE_PGM"])]
    compare_view: Option<Vec<std::path::PathBuf>>,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    if let Some(paths) = &args.compare_view {
        return compare_view(paths);
    }
    let test_pose = match &args.test_pose {
        Some(name) => Some(TestPose::parse(name).ok_or_else(|| {
            anyhow::anyhow!("unknown --test-pose `{name}` (there is: arms-crossed)")
        })?),
        None => None,
    };
    let options = RunOptions {
        bench_frames: args.bench_frames,
        print_view_rect: args.print_view_rect,
        test_pose,
        view_reference: args.view_reference.clone(),
        // Set once the window's renderer is known.
        live_repaint_hz: None,
    };
    let native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("ubk tracker")
            .with_inner_size([1280.0, 800.0])
            .with_position([0.0, 0.0]),
        // The 3D view's depth test (egui itself needs none).
        depth_buffer: 24,
        ..Default::default()
    };
    let fresh = args.fresh || args.bench_frames.is_some() || test_pose.is_some();
    eframe::run_native(
        "ubk-tracker",
        native,
        Box::new(move |cc| {
            let mut options = options;
            let renderer = cc.gl.as_ref().map(|gl| {
                use eframe::glow::HasContext;
                // SAFETY: a plain string query on the context eframe made current for
                // this callback.
                unsafe { gl.get_parameter_string(eframe::glow::RENDERER) }
            });
            options.live_repaint_hz =
                Some(ubk_tracker::repaint::live_repaint_hz(renderer.as_deref()));
            let mut settings: Settings = if fresh {
                Settings::default()
            } else {
                cc.storage
                    .and_then(|s| eframe::get_value(s, SETTINGS_KEY))
                    .unwrap_or_default()
            };
            if args.bench_frames.is_some() {
                settings.source = SourceKind::Simulator;
            }
            if let Some(script) = args.script {
                settings.source = SourceKind::Simulator;
                settings.script = script;
            }
            if let Some(path) = args.replay {
                settings.source = SourceKind::Replay;
                settings.replay_path = path.display().to_string();
            }
            Ok(Box::new(TrackerApp::new(&cc.egui_ctx, settings, options)?))
        }),
    )
    .map_err(|e| anyhow::anyhow!("{e}"))
    .context("running the tracker window")
}

/// `--compare-view SHOT REFERENCE`: the screenshot check of the 3D view's overlaps.
fn compare_view(paths: &[std::path::PathBuf]) -> anyhow::Result<()> {
    let [shot, reference] = paths else {
        anyhow::bail!("--compare-view takes two files: the screenshot PPM and the reference PGM");
    };
    let report = ubk_tracker::view_check::compare_files(shot, reference)?;
    println!(
        "3D view against its depth-buffered reference: {}",
        report.summary()
    );
    let failures = report.failures();
    if failures.is_empty() {
        return Ok(());
    }
    for f in &failures {
        eprintln!("  {f}");
    }
    anyhow::bail!(
        "{} shows overlap artefacts ({} of the checks failed; compare it with {})",
        shot.display(),
        failures.len(),
        reference.display()
    )
}
