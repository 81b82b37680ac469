//! `talkinghead fit`: build a speaker clone from a motion-capture session.

use std::path::PathBuf;

use anyhow::{Context, Result};
use talkinghead::fit::check::{check, Severity};
use talkinghead::fit::pipeline::{fit, FitOptions, Progress};
use talkinghead::model::assets_dir;
use talkinghead::params::NAMES;

/// Build a speaker clone from a motion-capture session (the paper's pipeline).
///
/// Reads SESSION_DIR/session.ron and its markers (C3D or TRC): removes head motion with the skull
/// markers, runs the guided PCA (the six parameters in their usual order), matches the generic head
/// onto the neutral fleshpoints (octree splines, for each --rw; the last is kept), follows every
/// configuration, regresses the high-definition vertices on the parameters and builds the
/// shape-free textures from the photos. Writes SPEAKER_DIR/clone.glb, textures/, speaker.ron, and
/// with --report a JSON report. It uses only what a recording has; --truth only scores the result.
///
/// Example: talkinghead synth assets/synth/f1.ron -o sessions/f1
///          talkinghead fit --check sessions/f1
///          talkinghead fit sessions/f1 -o speakers/f1 --report f1.json --truth sessions/f1/truth
#[derive(clap::Args)]
pub struct Args {
    /// The session directory (or its session.ron).
    pub session: PathBuf,
    /// The clone directory to write (created; existing files are replaced).
    #[arg(short, long, required_unless_present = "check")]
    pub output: Option<PathBuf>,
    /// Only check the session: list what is missing or ambiguous (gaps, too few skull markers,
    /// no lower-teeth markers, unknown feature points, unlabelled trajectories) and exit, with
    /// status 1 if the fit could not run.
    #[arg(long)]
    pub check: bool,
    /// The generic head's directory (head.glb, head.ron).
    #[arg(long)]
    pub generic: Option<PathBuf>,
    /// Write the fit report (JSON) here.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// A synthetic session's truth/ folder: score the fit against it (never used to fit).
    #[arg(long)]
    pub truth: Option<PathBuf>,
    /// Weights of the paired feature points in the neutral matches, in order; the last match is
    /// the one the clone uses (the report gives all of them: the paper's Table 1).
    #[arg(long, value_delimiter = ',', default_value = "0,10,1")]
    pub rw: Vec<f64>,
    /// Side of the shape-free textures, texels.
    #[arg(long, default_value_t = 1024)]
    pub texture_size: u32,
    /// Keep the lab's lighting in the textures. By default it is taken out: a shading fitted on
    /// the neutral photo (spherical harmonics of the normal up to degree 3, per channel) divides
    /// every photo, so that the textures hold the skin's own colour and the renderer's light is
    /// not added to the photo's; a configuration keeps its own colour only where its skin
    /// stretches or compresses, and the unseen inside of the mouth takes the mucosa's colour.
    #[arg(long)]
    pub keep_shading: bool,
    /// Match the generic head as it is, without first shaping it by its anatomy targets. By
    /// default the fit shapes it by MakeHuman's chin, jaw, neck, lip, nose and head targets
    /// (`anatomy.glb`), weighted with the head's pose to meet the neutral markers, the lip
    /// contour left out: the prior carries shape between sparse beads and the places of feature
    /// points no marker names (eyes, brows, hairline), whose error it halves on the stock
    /// sessions. The report's `shape_prior` gives the weights. Turn it off for a speaker whose
    /// shape the targets cannot span, or a generic head without `anatomy.glb`.
    #[arg(long)]
    pub no_shape_prior: bool,
}

pub fn run(args: Args) -> Result<()> {
    let generic = args.generic.unwrap_or_else(|| assets_dir().join("generic"));
    if args.check {
        let findings = check(&args.session, &generic);
        for f in &findings {
            println!("{f}");
        }
        let errors = findings
            .iter()
            .filter(|f| f.severity == Severity::Error)
            .count();
        if errors > 0 {
            anyhow::bail!(
                "{}: {errors} error{} — the fit cannot run",
                args.session.display(),
                if errors == 1 { "" } else { "s" }
            );
        }
        println!("{}: ready to fit", args.session.display());
        return Ok(());
    }
    let Some(output) = args.output else {
        anyhow::bail!("--output is required (unless --check)");
    };
    let opts = FitOptions {
        generic,
        rw: args.rw,
        texture_size: args.texture_size,
        remove_lighting: !args.keep_shading,
        shape_prior: !args.no_shape_prior,
        truth: args.truth,
        report_path: args.report.clone(),
        ..FitOptions::default()
    };
    let bar = indicatif::ProgressBar::new_spinner();
    bar.set_style(
        indicatif::ProgressStyle::with_template("{elapsed_precise} {spinner} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
    );
    let mut stage = String::new();
    let fitted = fit(&args.session, &output, &opts, &mut |p| match p {
        Progress::Stage(s) => {
            stage = s.to_string();
            bar.set_message(stage.clone());
            bar.tick();
        }
        Progress::Match(it) => {
            bar.set_message(format!(
                "{stage}: iteration {}, fleshpoints {:.2} mm mean, feature points {:.2} mm",
                it.iteration, it.all_mean_mm, it.feature_mean_mm
            ));
            bar.tick();
        }
        Progress::Image(i, n) => {
            bar.set_message(format!("{stage}: image {i}/{n}"));
            bar.tick();
        }
    })?;
    bar.finish_and_clear();
    let r = &fitted.report;
    if let Some(path) = &args.report {
        let text = serde_json::to_string_pretty(r)?;
        std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))?;
    }
    println!(
        "{}: {} markers × {} configurations fitted in {:.1} s → {}",
        r.speaker,
        r.markers,
        r.configuration_count,
        r.total_seconds,
        fitted.clone_dir.display()
    );
    let per: Vec<String> = NAMES
        .iter()
        .zip(r.variance_per_component)
        .map(|(n, v)| format!("{n} {:.1}", 100.0 * v))
        .collect();
    println!(
        "  guided PCA: the six parameters explain {:.1} % of the marker variance ({})",
        100.0 * r.variance_explained[5],
        per.join(", ")
    );
    for m in &r.table1 {
        println!(
            "  neutral match rw = {:<4} fleshpoints {:.2} mm mean ({:.2} max), feature points {:.2} mm ({:.2}); {} iterations, {} levels, {} cubes, {:.2} s",
            m.rw, m.all_mean_mm, m.all_max_mm, m.feature_mean_mm, m.feature_max_mm, m.iteration, m.levels, m.cubes, m.seconds
        );
    }
    let (worst, rms) = r
        .configurations
        .iter()
        .map(|(l, c)| (l.as_str(), c.rms_mm))
        .fold(("", 0.0), |a, b| if b.1 > a.1 { b } else { a });
    let mean = r.configurations.values().map(|c| c.rms_mm).sum::<f64>()
        / r.configurations.len().max(1) as f64;
    println!("  configurations: markers {mean:.2} mm RMS from the clone on average (worst `{worst}`, {rms:.2} mm)");
    if let Some(a) = r.appearance.as_object() {
        let num = |k: &str| a.get(k).and_then(|v| v.as_f64());
        if let (Some(l), Some(b)) = (num("linear_rms"), num("blend_rms")) {
            println!("  appearance: texture RMS error {l:.1} (7-texture linear model), {b:.1} (3-texture blend), 8-bit units");
        } else if let Some(n) = a.get("none").and_then(|v| v.as_str()) {
            println!("  appearance: none ({n})");
        }
    }
    if let Some(t) = &r.truth {
        println!(
            "  truth: neutral {:.2} mm mean ({:.2} max) on skin near beads, fleshpoints {:.2} ({:.2}), feature points {:.2} ({:.2}) with a marker, {:.2} ({:.2}) all; articulated {:.2} ({:.2} p99, {:.2} max) on skin, fleshpoints {:.2} ({:.2}); variance explained {:.1} % (true model {:.1} %)",
            t.neutral_skin.mean_mm, t.neutral_skin.max_mm,
            t.neutral_fleshpoints.mean_mm, t.neutral_fleshpoints.max_mm,
            t.neutral_feature_points.mean_mm, t.neutral_feature_points.max_mm,
            t.neutral_all_feature_points.mean_mm, t.neutral_all_feature_points.max_mm,
            t.articulated_skin.mean_mm, t.articulated_skin.p99_mm, t.articulated_skin.max_mm,
            t.articulated_fleshpoints.mean_mm, t.articulated_fleshpoints.max_mm,
            100.0 * t.fitted_variance_explained, 100.0 * t.true_variance_explained_markers
        );
        let place = |w: &talkinghead::fit::report::Worst| {
            let place = if w.on_border {
                "on the skin's border".to_string()
            } else {
                format!(
                    "{:.1} mm from feature point {}",
                    w.feature_point_distance_mm, w.nearest_feature_point
                )
            };
            let conf = w
                .configuration
                .as_ref()
                .map_or(String::new(), |c| format!(" in `{c}`"));
            format!(
                "{:.2} mm at skin vertex {}{conf}, {place}",
                w.error_mm, w.vertex
            )
        };
        if let (Some(n), Some(a)) = (&t.neutral_skin_worst, &t.articulated_skin_worst) {
            println!(
                "  truth: the skin's worst: neutral {}; articulated {}",
                place(n),
                place(a)
            );
        }
        let p = &t.parameters;
        let r2: Vec<String> = NAMES
            .iter()
            .map(|n| format!("{n} {:.3}", p.r2[*n]))
            .collect();
        println!(
            "  truth: parameters over {} configurations, R² of the best linear map: {}; correlation jaw_open {:.3}, lip_protrusion {:.3}",
            p.configurations,
            r2.join(", "),
            p.correlation["jaw_open"],
            p.correlation["lip_protrusion"]
        );
    }
    if let Some(path) = &args.report {
        println!("  report: {}", path.display());
    }
    Ok(())
}
