//! One neutral match at Rw = 1 (step 3 of the fit) on a synthetic f1 session generated once into
//! a temp dir (stock marker layout, short corpus, no photos), noise 0.1 mm.

use std::path::{Path, PathBuf};

use criterion::{criterion_group, criterion_main, Criterion};
// Each includer uses a part of the shared scaffolding.
#[allow(dead_code)]
#[path = "../tests/common/synthetic_neutral.rs"]
mod synthetic_neutral;
use synthetic_neutral::SyntheticNeutral;
use talkinghead::fit::matching::{match_mesh, MatchOptions};
use talkinghead::synth::{generate, SynthSpec};

fn session() -> PathBuf {
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let out = std::env::temp_dir().join(format!("th-bench-match-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).unwrap();
    let mut spec = SynthSpec::load(&repo.join("assets/synth/f1.ron")).unwrap();
    spec.corpus = Some(vec!["neutral".into(), "a".into()]);
    spec.appearance.texture_size = 32;
    spec.appearance.photos = false;
    generate(
        &spec,
        Path::new("f1.ron"),
        &repo.join("assets/generic"),
        &out,
        &mut |_, _, _| {},
    )
    .unwrap();
    out
}

fn bench(c: &mut Criterion) {
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let dir = session();
    let data = SyntheticNeutral::load(&dir, &repo.join("assets/generic"), 0.1, 3).unwrap();
    let input = data.input();
    let options = MatchOptions::default();
    let mut group = c.benchmark_group("matching");
    group.sample_size(10);
    group.bench_function("neutral_f1_rw1", |b| {
        b.iter(|| match_mesh(&input, &options, &mut |_| {}).unwrap())
    });
    group.finish();
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(benches, bench);
criterion_main!(benches);
