//! `render --gltf` in the field's own tools: the Khronos glTF validator reports no error, and
//! three.js in headless Chromium plays the animation with the mouth open at an open vowel and
//! closed at rest (measured on the pixels of its screenshots).
//!
//! Needs node, npm and Chromium (scripts/setup installs them) and the npm packages of
//! scripts/setup-web, which these tests run first; without them they fail, they never skip.

use std::io::{BufRead, BufReader, Write};
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn target_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .map(|p| if p.is_absolute() { p } else { root().join(p) })
        .unwrap_or_else(|| root().join("target"))
}

/// `node_modules` with three.js and the validator, installed by scripts/setup-web.
fn modules() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        for tool in ["node", "npm", "chromium"] {
            let found = Command::new("sh")
                .args(["-c", &format!("command -v {tool}")])
                .output()
                .is_ok_and(|o| o.status.success());
            assert!(found, "{tool} is not installed: run scripts/setup");
        }
        let out = Command::new(root().join("scripts/setup-web"))
            .output()
            .expect("run scripts/setup-web");
        assert!(
            out.status.success(),
            "scripts/setup-web failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        target_dir().join("web/node_modules")
    })
}

/// A script rendered as an animated glb (50 fps) into a scratch directory, once per run.
fn glb_of(script: &str, name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("th-gltf-web-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let glb = dir.join(format!("{name}.glb"));
    let out = Command::new(env!("CARGO_BIN_EXE_talkinghead"))
        .args(["render", script, "--gltf"])
        .arg(&glb)
        .args(["--fps", "50"])
        .current_dir(root())
        .output()
        .expect("run talkinghead");
    assert!(
        out.status.success(),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!("{}", String::from_utf8_lossy(&out.stdout));
    glb
}

/// The demo's /aba/, with its sound.
fn aba_glb() -> &'static Path {
    static GLB: OnceLock<PathBuf> = OnceLock::new();
    GLB.get_or_init(|| {
        let glb = glb_of("assets/demo/aba.ron", "aba");
        assert!(
            glb.with_extension("wav").is_file(),
            "the sound goes beside the glb"
        );
        glb
    })
}

#[test]
fn the_khronos_validator_finds_no_error() {
    let out = Command::new("node")
        .arg(root().join("tests/web/validate.mjs"))
        .arg(modules())
        .arg(aba_glb())
        .output()
        .expect("run node");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).expect("validator JSON");
    eprintln!("{}", serde_json::to_string_pretty(&report).unwrap());
    assert_eq!(report["numErrors"], 0, "{report}");
    assert_eq!(report["numWarnings"], 0, "{report}");
}

/// Serves `files` (URL path → file) on 127.0.0.1 until the process ends; returns the port.
fn serve(files: Vec<(String, PathBuf)>, prefixes: Vec<(String, PathBuf)>) -> u16 {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    std::thread::spawn(move || {
        for stream in listener.incoming() {
            let Ok(mut stream) = stream else { continue };
            let mut line = String::new();
            let mut reader = BufReader::new(stream.try_clone().unwrap());
            if reader.read_line(&mut line).is_err() {
                continue;
            }
            // Drain the headers.
            let mut h = String::new();
            while reader.read_line(&mut h).is_ok_and(|n| n > 2) {
                h.clear();
            }
            let path = line.split_whitespace().nth(1).unwrap_or("/");
            let path = path.split('?').next().unwrap_or("/");
            let file = files
                .iter()
                .find(|(p, _)| p == path)
                .map(|(_, f)| f.clone())
                .or_else(|| {
                    prefixes.iter().find_map(|(p, dir)| {
                        path.strip_prefix(p.as_str())
                            .filter(|rest| !rest.contains(".."))
                            .map(|rest| dir.join(rest))
                    })
                });
            let body = file.as_ref().and_then(|f| std::fs::read(f).ok());
            let kind = match file
                .as_ref()
                .and_then(|f| f.extension())
                .and_then(|e| e.to_str())
            {
                Some("html") => "text/html",
                Some("js") => "text/javascript",
                Some("glb") => "model/gltf-binary",
                _ => "application/octet-stream",
            };
            let _ = match body {
                Some(b) => stream
                    .write_all(
                        format!(
                            "HTTP/1.1 200 OK\r\nContent-Type: {kind}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
                            b.len()
                        )
                        .as_bytes(),
                    )
                    .and_then(|_| stream.write_all(&b)),
                None => stream.write_all(
                    b"HTTP/1.1 404 Not Found\r\nContent-Length: 0\r\nConnection: close\r\n\r\n",
                ),
            };
        }
    });
    port
}

/// Screenshots (`w`×`h`) by headless Chromium of each URL into its PNG, each once its page has
/// rendered; the pages' titles.
fn screenshots(shots: &[(String, PathBuf)], w: u32, h: u32) -> Vec<String> {
    let chromium = Command::new("sh")
        .args(["-c", "command -v chromium"])
        .output()
        .expect("sh");
    let chromium = String::from_utf8_lossy(&chromium.stdout).trim().to_string();
    let profile = shots[0].1.with_extension("profile");
    let mut cmd = Command::new("node");
    cmd.arg(root().join("tests/web/shoot.mjs"))
        .arg(modules())
        .arg(&chromium)
        .arg(w.to_string())
        .arg(h.to_string())
        .arg(&profile);
    for (url, png) in shots {
        cmd.arg(format!("{url}={}", png.display()));
    }
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run node");
    let start = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if start.elapsed() > Duration::from_secs(300) {
            let _ = child.kill();
            panic!("the screenshots did not finish within 300 s");
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let out = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        status.success(),
        "shoot.mjs: {stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).expect("a JSON line");
            v["title"].as_str().unwrap_or_default().to_string()
        })
        .collect()
}

/// The lit skin of the face in the player's light: light, a little redder than it is green;
/// the lips and the tongue are redder, the teeth grey, the inside of the mouth darker.
fn is_skin(p: &image::Rgba<u8>) -> bool {
    let (r, g) = (p[0] as i32, p[1] as i32);
    r > 150 && (15..=50).contains(&(r - g))
}

/// The height in pixels of the mouth (the lips and what shows between them) at the middle of the
/// picture: over the 21 central columns, the median of the longest vertical run of pixels that
/// are not skin.
fn mouth_height(img: &image::RgbaImage) -> u32 {
    let (w, h) = img.dimensions();
    let mut runs: Vec<u32> = (w / 2 - 10..=w / 2 + 10)
        .map(|x| {
            let (mut best, mut run) = (0, 0);
            for y in h / 6..5 * h / 6 {
                if is_skin(img.get_pixel(x, y)) {
                    run = 0;
                } else {
                    run += 1;
                    best = best.max(run);
                }
            }
            best
        })
        .collect();
    runs.sort_unstable();
    runs[runs.len() / 2]
}

#[test]
fn three_js_plays_it_with_the_mouth_open_at_the_vowel_and_closed_at_rest() {
    let three = modules().join("three");
    // papa.pho: a pause 0–0.15 s (the face at rest), /p a p a/, the second /a/ 0.393–0.524 s.
    let glb = glb_of("tests/data/phonetics/papa.pho", "papa");
    let port = serve(
        vec![
            ("/".into(), root().join("tests/web/player.html")),
            ("/model.glb".into(), glb.clone()),
        ],
        vec![("/three/".into(), three)],
    );
    let dir = glb.parent().unwrap();
    let cases = [
        ("rest", 0.02, "speech"),
        ("open", 0.46, "speech"),
        ("rest-arkit", 0.02, "speech-arkit"),
        ("open-arkit", 0.46, "speech-arkit"),
    ];
    let shots: Vec<(String, PathBuf)> = cases
        .iter()
        .map(|(name, t, clip)| {
            (
                format!("http://127.0.0.1:{port}/?t={t}&clip={clip}"),
                dir.join(format!("three-{name}.png")),
            )
        })
        .collect();
    let titles = screenshots(&shots, 240, 240);
    let mut counts = Vec::new();
    for ((name, t, _), ((_, png), title)) in cases.iter().zip(shots.iter().zip(&titles)) {
        let img = image::open(png).expect("the screenshot").to_rgba8();
        let n = mouth_height(&img);
        eprintln!(
            "{name}: t = {t} s, mouth {n} px high ({}; {title})",
            png.display()
        );
        counts.push(n);
    }
    for (clip, rest, open) in [
        ("speech", counts[0], counts[1]),
        ("speech-arkit", counts[2], counts[3]),
    ] {
        assert!(
            // At rest the lips are now closed but the measured band includes them: 68 px at
            // rest against 91 px at /a/ (1.34×) on the refitted default speaker.
            rest > 10 && 100 * open >= 125 * rest,
            "three.js, {clip}: the mouth is {open} px high at /a/ and {rest} px at rest"
        );
    }
}
