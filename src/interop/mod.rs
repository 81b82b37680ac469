//! The formats other face-animation tools speak, in and out of the six parameters:
//!
//! - [`arkit`]: Apple ARKit's 52 blendshapes. The generic head's Face Units (MakeHuman, under
//!   ARKit's names) are carried over to every clone through the neutral match
//!   ([`arkit::transfer`], written as `arkit.glb` beside `clone.glb`); per frame, the 52 weights
//!   that best reproduce the six-parameter face are found by bounded least squares, and a Live
//!   Link Face CSV is read back to the six parameters.
//! - [`visemes`]: the 15-viseme set of Oculus/Meta lip sync (sil PP FF TH DD kk CH SS nn RR aa E
//!   ih oh ou), as timed events and per-frame weights from a phoneme script.
//! - [`gltf_anim`]: a clone with its speech as a glTF morph-weight animation, which glTF viewers
//!   (three.js, Blender, …) play as they are.

pub mod arkit;
pub mod gltf_anim;
pub mod visemes;

/// A place in an input file, printed `file:line` (line 0: the file as a whole).
pub use crate::phonetics::script::At;
