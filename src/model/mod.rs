//! Meshes, speaker clones and the generic head: types and file I/O (no GPU here).

pub mod clone;
pub mod generic;
pub mod glb;
pub mod makehuman;
pub mod mesh;
pub mod mouth;
pub mod raster;
pub mod ron_error;
pub mod seal;
pub mod speaker;
pub mod test_clone;

pub use clone::{
    assets_dir, default_speaker_dir, resolve_speaker, CloneError, CloneTextures, SpeakerClone,
};
pub use glb::{read_glb, write_glb, GlbError};
pub use mesh::{MeshSet, MorphTarget, Part};
