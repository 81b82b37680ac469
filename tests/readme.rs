//! Every command block of `README.md` runs as written.
//!
//! Each fenced `sh` or `bash` block runs with `bash -euo pipefail` in a fresh temporary directory
//! in which `assets/` and `scripts/` link to the repository's (so a block written for the
//! repository root works there, and what it writes stays in the temporary directory), with this
//! build's `talkinghead` first on the PATH. A block that opens a window (`talkinghead play`, or
//! `talkinghead say` without `-o`) runs under `xvfb-run`; the window stays open until it is
//! closed, so it passes when it has started playing and is still running without an error after
//! `WINDOW_SECONDS`.
//! Blocks fenced `text` are shown, not run: the opening block (whose two commands are the whole
//! suite and the main job; `.ci/run` calls the same test command) and the few that need what CI
//! lacks. The accuracy table is checked against the committed fit reports, the contact table
//! against the committed articulation reports, and every image the README shows must exist.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

const BIN: &str = env!("CARGO_BIN_EXE_talkinghead");
const WINDOW_SECONDS: u32 = 20;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn readme() -> String {
    std::fs::read_to_string(root().join("README.md")).expect("README.md")
}

/// A fenced block: its info string, its first line's number in README.md, and its text.
#[derive(Debug)]
struct Block {
    info: String,
    line: usize,
    text: String,
}

/// The fenced code blocks (``` or ~~~ fences, as CommonMark opens and closes them).
fn blocks(md: &str) -> Vec<Block> {
    let mut out = Vec::new();
    let mut open: Option<(String, String, usize, String)> = None;
    for (i, line) in md.lines().enumerate() {
        let trimmed = line.trim_start();
        match &mut open {
            None => {
                for fence in ["```", "~~~"] {
                    if let Some(rest) = trimmed.strip_prefix(fence) {
                        let ch = fence.chars().next().unwrap();
                        let extra = rest.chars().take_while(|&c| c == ch).count();
                        let marker = format!("{fence}{}", ch.to_string().repeat(extra));
                        let info = rest[extra..].trim().to_string();
                        open = Some((marker, info, i + 2, String::new()));
                        break;
                    }
                }
            }
            Some((marker, info, start, text)) => {
                if trimmed.starts_with(marker.as_str()) && trimmed[marker.len()..].trim().is_empty()
                {
                    out.push(Block {
                        info: info.clone(),
                        line: *start,
                        text: std::mem::take(text),
                    });
                    open = None;
                } else {
                    text.push_str(line);
                    text.push('\n');
                }
            }
        }
    }
    assert!(open.is_none(), "README.md: a fenced block is never closed");
    out
}

fn language(b: &Block) -> &str {
    b.info.split_whitespace().next().unwrap_or("")
}

fn runs(b: &Block) -> bool {
    matches!(language(b), "sh" | "bash" | "shell" | "console")
}

/// Whether a block opens a window: `play`, or `say` without an output.
fn opens_a_window(text: &str) -> bool {
    text.lines().any(|l| {
        let l = l.split('#').next().unwrap_or("").trim();
        l.starts_with("talkinghead play ")
            || (l.starts_with("talkinghead say ") && !l.contains(" -o "))
    })
}

/// Whether the tools the README's blocks use are here: under CI a missing one fails the test,
/// otherwise the test says so in one line and skips.
fn tools_present() -> bool {
    let missing: Vec<&str> = ["bash", "xvfb-run", "timeout", "ffmpeg", "espeak-ng"]
        .into_iter()
        .filter(|t| !common::on_path(t))
        .collect();
    if missing.is_empty() && cfg!(feature = "espeak") {
        return true;
    }
    let what = if missing.is_empty() {
        "the espeak feature (`say`)".to_string()
    } else {
        format!("{} (scripts/setup installs them)", missing.join(", "))
    };
    common::require(false, &format!("the README's blocks need {what}"))
}

/// A temporary directory that looks like the repository root to a block.
fn sandbox(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("th-readme-{}-{name}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    std::fs::create_dir_all(&dir).unwrap();
    for link in ["assets", "scripts"] {
        std::os::unix::fs::symlink(root().join(link), dir.join(link)).unwrap();
    }
    dir
}

/// Runs one block; `Err` says what went wrong.
fn run_block(b: &Block, dir: &Path) -> Result<String, String> {
    let script = dir.join("block.sh");
    std::fs::write(&script, &b.text).unwrap();
    let bin_dir = Path::new(BIN).parent().unwrap();
    let path = format!(
        "{}:{}",
        bin_dir.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let window = opens_a_window(&b.text);
    let mut cmd = if window {
        let mut c = Command::new("timeout");
        c.args(["-k", "5", &WINDOW_SECONDS.to_string(), "xvfb-run", "-a"])
            .args(["-s", "-screen 0 1024x768x24", "bash", "-euo", "pipefail"]);
        c
    } else {
        let mut c = Command::new("bash");
        c.args(["-euo", "pipefail"]);
        c
    };
    let t0 = Instant::now();
    let out = cmd
        .arg(&script)
        .current_dir(dir)
        .env("PATH", path)
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .map_err(|e| format!("cannot run bash: {e}"))?;
    let secs = t0.elapsed().as_secs_f64();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let log = format!("--- stdout\n{stdout}--- stderr\n{stderr}");
    let code = out.status.code();
    let ok = match code {
        Some(0) => true,
        // Still open after WINDOW_SECONDS, playing (the player names its clock when it starts),
        // and nothing went wrong.
        Some(124) if window => {
            stdout.contains("clock: ") && !stderr.contains("error") && !stderr.contains("panicked")
        }
        _ => false,
    };
    if ok {
        Ok(format!(
            "{secs:.1} s{}",
            if window {
                ", in a window under xvfb"
            } else {
                ""
            }
        ))
    } else {
        Err(format!("exit status {code:?} after {secs:.1} s\n{log}"))
    }
}

#[test]
fn the_opening_block_is_the_two_setup_commands() {
    let md = readme();
    let all = blocks(&md);
    let first = all.first().expect("README.md has no code block");
    assert_eq!(
        language(first),
        "text",
        "the opening block is shown, not run"
    );
    let commands: Vec<&str> = first
        .text
        .lines()
        .map(|l| l.split('#').next().unwrap_or("").trim())
        .filter(|l| !l.is_empty())
        .collect();
    assert_eq!(commands, ["scripts/demo", "scripts/test"], "{}", first.text);
    let heading = md
        .find("\n## ")
        .expect("README.md has no second-level heading");
    let opening = md.find("scripts/demo").unwrap();
    assert!(
        opening < heading,
        "the set-up commands come before the first heading"
    );
    let ci = std::fs::read_to_string(root().join(".ci/run")).expect(".ci/run");
    assert!(
        ci.lines().any(|l| l.trim() == "exec scripts/test"),
        ".ci/run does not run scripts/test:\n{ci}"
    );
    for script in ["scripts/demo", "scripts/test"] {
        assert!(root().join(script).is_file(), "{script} is missing");
    }
    // The blocks that are not run are few.
    let shown = all.iter().filter(|b| !runs(b)).count();
    assert!(shown <= 4, "{shown} blocks are not run; keep those few");
}

#[test]
fn every_command_block_runs() {
    if !tools_present() {
        return;
    }
    let md = readme();
    let to_run: Vec<Block> = blocks(&md).into_iter().filter(runs).collect();
    assert!(to_run.len() >= 6, "only {} command blocks", to_run.len());
    let mut failures = Vec::new();
    for b in &to_run {
        let dir = sandbox(&format!("line{}", b.line));
        match run_block(b, &dir) {
            Ok(what) => {
                eprintln!("README.md:{}: ran ({what})", b.line);
                std::fs::remove_dir_all(&dir).ok();
            }
            Err(why) => failures.push(format!(
                "README.md:{} (kept in {}):\n{}\n{why}",
                b.line,
                dir.display(),
                b.text
            )),
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} README blocks failed:\n\n{}",
        failures.len(),
        to_run.len(),
        failures.join("\n\n")
    );
}

#[test]
fn the_blocks_are_found_as_written() {
    let md = "intro\n```sh\necho a\n```\n\n````bash title\n```\nnested\n````\n~~~text\nx\n~~~\n";
    let b = blocks(md);
    assert_eq!(b.len(), 3, "{b:?}");
    assert_eq!(
        (language(&b[0]), b[0].text.as_str(), b[0].line),
        ("sh", "echo a\n", 3)
    );
    assert_eq!(
        (language(&b[1]), b[1].text.as_str()),
        ("bash", "```\nnested\n")
    );
    assert!(runs(&b[1]) && !runs(&b[2]));
    assert!(opens_a_window(
        "talkinghead play a.TextGrid --audio a.wav\n"
    ));
    assert!(opens_a_window("talkinghead say \"Bonjour\"   # a window\n"));
    assert!(!opens_a_window("talkinghead say \"Bonjour\" -o b.mp4\n"));
    assert!(!opens_a_window(
        "talkinghead render a.ron -o a.mp4   # not play\n"
    ));
}

#[test]
fn every_image_the_readme_shows_exists() {
    let md = readme();
    let mut n = 0;
    for (i, line) in md.lines().enumerate() {
        for part in line.split("](").skip(1).chain(line.split("src=\"").skip(1)) {
            let target = part.split([')', '"']).next().unwrap_or("");
            if target.ends_with(".png") && !target.contains("://") {
                n += 1;
                assert!(
                    root().join(target).is_file(),
                    "README.md:{}: {target} does not exist",
                    i + 1
                );
            }
        }
    }
    assert!(n >= 3, "the README shows {n} images");
}

/// Rows `| NAME (SESSION) | … |` of the accuracy table, recomputed from the fit reports.
#[test]
fn the_accuracy_table_is_the_committed_fit_reports() {
    let md = readme();
    for name in ["default", "f2", "m1", "m2"] {
        let path = root().join(format!("assets/speakers/{name}/fit-report.json"));
        let text = std::fs::read_to_string(&path).unwrap();
        let r: serde_json::Value = serde_json::from_str(&text).unwrap();
        let t = &r["truth"];
        let mm = |k: &str| {
            format!(
                "{:.2} / {:.2}",
                t[k]["mean_mm"].as_f64().unwrap(),
                t[k]["max_mm"].as_f64().unwrap()
            )
        };
        let articulated = format!(
            "{:.2} / {:.2} / {:.2}",
            t["articulated_skin"]["mean_mm"].as_f64().unwrap(),
            t["articulated_skin"]["p99_mm"].as_f64().unwrap(),
            t["articulated_skin"]["max_mm"].as_f64().unwrap()
        );
        let r2 = t["parameters"]["r2"]
            .as_object()
            .unwrap()
            .values()
            .map(|v| v.as_f64().unwrap())
            .fold(f64::INFINITY, f64::min);
        let row = format!(
            "| {name} ({}) | {} | {:.2} | {} | {} | {:.3} | {:.1} % | {:.1} % |",
            r["speaker"].as_str().unwrap(),
            mm("neutral_skin"),
            t["neutral_all_feature_points"]["mean_mm"].as_f64().unwrap(),
            articulated,
            mm("articulated_fleshpoints"),
            r2,
            100.0 * t["fitted_variance_explained"].as_f64().unwrap(),
            100.0 * t["true_variance_explained_markers"].as_f64().unwrap(),
        );
        assert!(
            md.contains(&row),
            "README.md has no accuracy row matching {}:\n{row}",
            path.display()
        );
    }
}

/// Rows of the contact table, from `docs/images/NAME-articulation.txt` (what `inspect NAME
/// --articulation` prints, which tests/docs_images.rs keeps current).
#[test]
fn the_contact_table_is_the_committed_articulation_reports() {
    let md = readme();
    for name in ["default", "f2", "m1", "m2"] {
        let path = root().join(format!("docs/images/{name}-articulation.txt"));
        let text = std::fs::read_to_string(&path).unwrap();
        let row = |ph: &str| -> Vec<String> {
            text.lines()
                .find(|l| l.split_whitespace().next() == Some(ph))
                .unwrap_or_else(|| panic!("{}: no row for {ph}", path.display()))
                .split_whitespace()
                .map(str::to_string)
                .collect()
        };
        // Columns: phoneme, inner gap, pair min, pair max, width, protrusion, lip-incisor, jaw,
        // source.
        let (p, b, m, f, v, a, i, u) = (
            row("p"),
            row("b"),
            row("m"),
            row("f"),
            row("v"),
            row("a"),
            row("i"),
            row("u"),
        );
        let want = format!(
            "| {name} | {} / {} / {} | {} / {} / {} | {} / {} | {} | {} | {} / {} |",
            p[1], b[1], m[1], p[3], b[3], m[3], f[6], v[6], a[7], i[4], u[4], u[5]
        );
        assert!(
            md.contains(&want),
            "README.md has no contact row matching {}:\n{want}",
            path.display()
        );
    }
}
