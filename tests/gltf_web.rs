//! `render --gltf` in the field's own tools: the Khronos glTF validator reports no error, and
//! three.js in headless Chromium plays the animation with the mouth open at the open vowel and
//! closed at the bilabial (measured on the pixels of its screenshots).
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

/// /a/ /b/ /a/ of the demo as an animated glb (50 fps) with its sound, once per run.
fn aba_glb() -> &'static Path {
    static GLB: OnceLock<PathBuf> = OnceLock::new();
    GLB.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("th-gltf-web-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let glb = dir.join("aba.glb");
        let out = Command::new(env!("CARGO_BIN_EXE_talkinghead"))
            .args(["render", "assets/demo/aba.ron", "--gltf"])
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

/// A screenshot by headless Chromium of `url`, `w`×`h`.
fn screenshot(url: &str, png: &Path, w: u32, h: u32) -> image::RgbaImage {
    let profile = png.with_extension("profile");
    let mut child = Command::new("chromium")
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            "--hide-scrollbars",
            "--virtual-time-budget=60000",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg(format!("--window-size={w},{h}"))
        .arg(format!("--screenshot={}", png.display()))
        .arg(url)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start chromium");
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            assert!(status.success(), "chromium exited with {status}");
            break;
        }
        if start.elapsed() > Duration::from_secs(180) {
            let _ = child.kill();
            panic!("chromium did not finish within 180 s");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    image::open(png).expect("the screenshot").to_rgba8()
}

/// Pixels of the central column band (the middle third of the width, the middle half of the
/// height) that are not the face's lit skin: the dark or see-through opening between the lips,
/// or the teeth inside it.
fn opening(img: &image::RgbaImage) -> usize {
    let (w, h) = img.dimensions();
    let mut n = 0;
    for y in h / 4..3 * h / 4 {
        for x in w / 3..2 * w / 3 {
            let p = img.get_pixel(x, y);
            let (r, g, b) = (p[0] as i32, p[1] as i32, p[2] as i32);
            let background = g > 200 && r < 60 && b < 60;
            let dark = r + g + b < 150;
            let teeth = r > 170 && g > 160 && b > 140 && (r - b) < 45;
            if background || dark || teeth {
                n += 1;
            }
        }
    }
    n
}

#[test]
fn three_js_plays_it_with_the_mouth_opening_at_the_vowel() {
    let three = modules().join("three");
    let glb = aba_glb();
    let port = serve(
        vec![
            ("/".into(), root().join("tests/web/player.html")),
            ("/model.glb".into(), glb.to_path_buf()),
        ],
        vec![("/three/".into(), three)],
    );
    let dir = glb.parent().unwrap();
    // aba.ron: /a/ 0–0.081 s, /b/ 0.081–0.156 s, /a/ 0.156–0.318 s.
    let mut counts = Vec::new();
    for (name, t, clip) in [
        ("closed", 0.118, "speech"),
        ("open", 0.24, "speech"),
        ("closed-arkit", 0.118, "speech-arkit"),
        ("open-arkit", 0.24, "speech-arkit"),
    ] {
        let png = dir.join(format!("three-{name}.png"));
        let img = screenshot(
            &format!("http://127.0.0.1:{port}/?t={t}&clip={clip}"),
            &png,
            240,
            240,
        );
        let n = opening(&img);
        eprintln!("{name}: t = {t} s, {n} opening pixels ({})", png.display());
        counts.push(n);
    }
    let (closed, open) = (counts[0], counts[1]);
    assert!(
        open > closed + 200 && open > 3 * closed.max(30),
        "three.js: the mouth at /a/ shows {open} opening pixels, at /b/ {closed}"
    );
    let (closed, open) = (counts[2], counts[3]);
    assert!(
        open > closed + 200,
        "three.js, ARKit animation: at /a/ {open} opening pixels, at /b/ {closed}"
    );
}
