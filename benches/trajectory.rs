//! One hour of phonemes to a 100 fps trajectory: building the segments, and sampling all
//! 360 000 frames (what `talkinghead trajectory` does), plus a single `at(t)` as the player
//! calls it per frame.
//! Run: `cargo bench --bench trajectory -- --quick`.

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use talkinghead::phonetics::{
    Alphabet, BuildOptions, CoarticulationModel, ParamSource, Phone, PhonemeScript, TargetTable,
    Trajectory,
};

/// A French-like script of `seconds` length: phones cycled from a mix of vowels and consonants
/// with durations 50–150 ms (a deterministic sequence), a pause every 20 phones.
fn script(seconds: f64) -> PhonemeScript {
    let symbols = [
        "b", "o~", "Z", "u", "R", "m", "a", "i", "s", "t", "y", "p", "e", "l", "f", "E", "v", "O",
        "k", "2", "n", "S", "a~", "d", "9", "z", "j", "w", "g", "@",
    ];
    let mut phones = Vec::new();
    let mut t = 0.0;
    let mut k: u64 = 0;
    while t < seconds {
        let d = 0.05 + 0.1 * ((k.wrapping_mul(2654435761) % 1000) as f64 / 1000.0);
        let phone = if k % 20 == 19 {
            "_"
        } else {
            symbols[(k % symbols.len() as u64) as usize]
        };
        phones.push(Phone {
            phone: phone.into(),
            start: t,
            end: t + d,
        });
        t += d;
        k += 1;
    }
    PhonemeScript {
        language: "fr".into(),
        alphabet: Alphabet::Sampa,
        audio: None,
        phones,
    }
}

fn bench(c: &mut Criterion) {
    let s = script(3600.0);
    let table = TargetTable::default_speaker();
    let model = CoarticulationModel::default();
    let opts = BuildOptions::default();
    eprintln!("{} phones, {:.0} s", s.phones.len(), s.duration());
    let mut g = c.benchmark_group("one_hour");
    g.sample_size(10);
    g.bench_function("build", |b| {
        b.iter(|| Trajectory::new(black_box(&s), &table, &model, &opts).unwrap())
    });
    let traj = Trajectory::new(&s, &table, &model, &opts).unwrap();
    g.bench_function("build_and_sample_100fps", |b| {
        b.iter(|| {
            let t = Trajectory::new(black_box(&s), &table, &model, &opts).unwrap();
            t.sample(100.0)
        })
    });
    g.finish();
    c.bench_function("at_one_frame", |b| {
        let mut t = 0.0;
        b.iter(|| {
            t = (t + 0.0137) % 3600.0;
            traj.at(black_box(t))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
