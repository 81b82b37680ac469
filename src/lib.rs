//! talkinghead: a generic talking head after "Towards a generic talking head" (Bérar, Bailly et
//! al., ICP Grenoble). Six articulatory parameters drive a speaker clone `P = M + A·a`.

pub mod channels;
pub mod csv;
pub mod experiment;
pub mod fit;
pub mod interop;
pub mod linalg;
pub mod model;
pub mod mpeg4;
pub mod params;
pub mod phonetics;
pub mod player;
pub mod render;
pub mod rig;
pub mod rng;
pub mod session;
pub mod sound;
pub mod synth;
pub mod utterance;

pub use params::{Param, Params, N_PARAMS};
