//! The layering of docs/ARCHITECTURE.md, checked on the source: a module of the library names
//! (`crate::…`, `super::…` leaves its own module) only modules of lower layers, or the ones of
//! its own layer that the document allows.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Each top-level module and its layer, as docs/ARCHITECTURE.md's table gives them.
const LAYERS: &[(&str, u32)] = &[
    ("params", 0),
    ("linalg", 0),
    ("rng", 0),
    ("csv", 0),
    ("sound", 0),
    ("model", 1),
    ("phonetics", 2),
    ("mpeg4", 2),
    ("channels", 2),
    ("session", 3),
    ("render", 3),
    ("interop", 4),
    ("player", 5),
    ("utterance", 6),
    ("experiment", 7),
    ("fit", 8),
    ("rig", 8),
    ("synth", 8),
];

/// Same-layer uses the document allows: (user, used).
const SAME_LAYER: &[(&str, &str)] = &[("session", "phonetics"), ("render", "phonetics")];

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

#[test]
fn no_module_imports_a_module_above_it() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let layer: BTreeMap<&str, u32> = LAYERS.iter().copied().collect();
    let doc =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/ARCHITECTURE.md"))
            .unwrap();
    for (m, l) in LAYERS {
        assert!(
            doc.contains(&format!("| {l} | `{m}`"))
                || doc.contains(&format!("`{m}`,"))
                || doc.contains(&format!(", `{m}`")),
            "docs/ARCHITECTURE.md does not list `{m}` in layer {l}"
        );
    }
    let mut bad = Vec::new();
    for (module, l) in LAYERS {
        let dir = src.join(module);
        let mut files = Vec::new();
        if dir.is_dir() {
            rust_files(&dir, &mut files);
        } else {
            files.push(src.join(format!("{module}.rs")));
        }
        for f in files {
            let text = std::fs::read_to_string(&f).unwrap();
            for (n, line) in text.lines().enumerate() {
                let code = line.split("//").next().unwrap_or("");
                for (i, _) in code.match_indices("crate::") {
                    let rest = &code[i + "crate::".len()..];
                    let used: String = rest
                        .chars()
                        .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                        .collect();
                    let Some(&ul) = layer.get(used.as_str()) else {
                        continue;
                    };
                    if used == *module {
                        continue;
                    }
                    let allowed =
                        ul < *l || (ul == *l && SAME_LAYER.contains(&(module, used.as_str())));
                    if !allowed {
                        bad.push(format!(
                            "{}:{}: `{module}` (layer {l}) uses `{used}` (layer {ul})",
                            f.display(),
                            n + 1
                        ));
                    }
                }
            }
        }
    }
    assert!(
        bad.is_empty(),
        "imports against the layering:\n{}",
        bad.join("\n")
    );
}
