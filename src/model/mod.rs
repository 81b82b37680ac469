//! Meshes, speaker clones and the generic head: types and file I/O (no GPU here).

pub mod generic;
pub mod glb;
pub mod makehuman;
pub mod mesh;
pub mod raster;
pub mod rig;
pub mod speaker;

pub use glb::{read_glb, write_glb, GlbError};
pub use mesh::{MeshSet, MorphTarget, Part};
