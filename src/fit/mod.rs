//! `talkinghead fit`: from a motion-capture session to a speaker clone, the pipeline of the
//! paper — import and head-motion removal, guided PCA, matching the generic mesh onto the
//! neutral and onto every configuration, regression of the high-definition vertices on the
//! parameters, and the appearance model. It sees only what a real recording has (markers,
//! labels, images, the camera) and the generic head (`head.glb`, `head.ron`).

pub mod align;
pub mod appearance;
pub mod articulate;
pub mod check;
pub mod gpca;
pub mod matching;
pub mod pipeline;
pub mod report;
pub mod sparse;
pub mod speakers;
pub mod truth;
