//! `talkinghead import-makehuman` on bad input: one clear sentence and exit code 1. (The real
//! wheel is not downloaded in tests; its output is committed under assets/generic.)

use std::io::Write;
use std::path::PathBuf;
use std::process::Command;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("th-import-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn run(wheel: &std::path::Path, out: &std::path::Path) -> (i32, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_talkinghead"))
        .arg("import-makehuman")
        .arg(wheel)
        .arg("-o")
        .arg(out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    (o.status.code().unwrap_or(-1), err)
}

fn one_sentence(err: &str) {
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(err.starts_with("error: "), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn missing_wheel() {
    let dir = scratch("missing");
    let (code, err) = run(&dir.join("nope.whl"), &dir.join("out"));
    assert_eq!(code, 1);
    one_sentence(&err);
    assert!(err.contains("nope.whl"), "{err}");
}

#[test]
fn not_a_zip() {
    let dir = scratch("notzip");
    let f = dir.join("fake.whl");
    std::fs::write(&f, "this is not a zip archive").unwrap();
    let (code, err) = run(&f, &dir.join("out"));
    assert_eq!(code, 1);
    one_sentence(&err);
    assert!(
        err.contains("fake.whl") && err.contains("not a wheel"),
        "{err}"
    );
}

#[test]
fn wheel_without_the_mesh() {
    let dir = scratch("nomesh");
    let f = dir.join("anny-0.6.2-py3-none-any.whl");
    {
        let file = std::fs::File::create(&f).unwrap();
        let mut zip = zip::ZipWriter::new(file);
        let opts = zip::write::SimpleFileOptions::default();
        zip.start_file("anny/__init__.py", opts).unwrap();
        zip.write_all(b"# not the real thing\n").unwrap();
        zip.finish().unwrap();
    }
    let (code, err) = run(&f, &dir.join("out"));
    assert_eq!(code, 1);
    one_sentence(&err);
    assert!(err.contains("anny/data/mpfb2/3dobjs/base.obj"), "{err}");
    assert!(!dir.join("out").join("head.glb").exists());
}
