//! One module per subcommand: its clap arguments and its `run`.

pub mod arkit;
pub mod channels;
pub mod experiment;
pub mod fap;
pub mod fit;
pub mod frame;
pub mod import_makehuman;
pub mod inspect;
pub mod play;
pub mod playback;
pub mod render;
pub mod render_gltf;
pub mod rig;
#[cfg(feature = "espeak")]
pub mod say;
pub mod speakers;
pub mod strip;
pub mod synth;
pub mod trajectory;
pub mod visemes;
