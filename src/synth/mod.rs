//! Synthetic speakers and motion-capture sessions with ground truth: a spec names an
//! anatomy, a gesture recruitment, a corpus and a marker layout; [`generate()`] writes the session
//! the clone builder reads (session.ron, C3D/TRC markers, photos) and `truth/`, what it is
//! measured against.

// Small fixed-size vector algebra reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

pub mod appearance;
pub mod contact;
pub mod generate;
pub mod markers;
pub mod photos;
pub mod spec;
pub mod truth;

pub use generate::{generate, Summary, SynthError};
pub use spec::{default_corpus, SynthSpec};
