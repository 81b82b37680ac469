//! A synthetic session's neutral, ready to match and to score: the input is
//! `truth/markers.trc` at the neutral's frame (no head motion; optional Gaussian noise), the
//! truth `truth/configurations.glb`'s base mesh. Development scaffolding shared by the matching
//! tests, bench and example (each includes this file with `#[path]`); the clone builder itself
//! never reads the truth.

use talkinghead::fit::matching::score::{score, session_fleshpoints, Score};
use talkinghead::fit::matching::{Fleshpoint, MatchError, MatchInput, Pair};
use talkinghead::model::generic::GenericHead;
use talkinghead::session::Session;

/// A synthetic session's neutral and its truth.
pub struct SyntheticNeutral {
    pub generic: GenericHead,
    pub fleshpoints: Vec<Fleshpoint>,
    pub pairs: Vec<Pair>,
    pub labels: Vec<String>,
    /// The noise-free true marker positions (same order as `fleshpoints`).
    pub true_markers: Vec<Fleshpoint>,
    /// The true neutral mesh, per generic part (matched by name).
    pub truth: Vec<Vec<[f64; 3]>>,
    /// Whether each fleshpoint is one of the session's `beads`.
    pub beads: Vec<bool>,
}

impl SyntheticNeutral {
    /// Loads `session_dir` (written by `talkinghead synth`) and the generic head.
    pub fn load(
        session_dir: &std::path::Path,
        generic_dir: &std::path::Path,
        noise_mm: f64,
        seed: u64,
    ) -> Result<SyntheticNeutral, MatchError> {
        let miss = |e: String| MatchError::Missing(e);
        let generic = GenericHead::load(generic_dir).map_err(|e| miss(e.to_string()))?;
        let session =
            Session::load(&session_dir.join("session.ron")).map_err(|e| miss(e.to_string()))?;
        let markers = talkinghead::session::read_trc(&session_dir.join("truth/markers.trc"))
            .map_err(|e| miss(e.to_string()))?;
        let neutral = session
            .configurations
            .iter()
            .find(|c| c.label == "neutral")
            .ok_or_else(|| {
                miss(format!(
                    "{}: no `neutral` configuration",
                    session_dir.display()
                ))
            })?;
        let frame = markers
            .frames
            .get(neutral.frame)
            .ok_or_else(|| miss(format!("truth/markers.trc has no frame {}", neutral.frame)))?;
        let (true_markers, _, _) = session_fleshpoints(&generic, &session, &markers.labels, frame)?;
        let mut rng = talkinghead::rng::Rng::new(seed);
        let noisy: Vec<[f64; 3]> = frame
            .iter()
            .map(|p| p.map(|x| x + noise_mm * rng.gauss()))
            .collect();
        let (fleshpoints, pairs, labels) =
            session_fleshpoints(&generic, &session, &markers.labels, &noisy)?;
        let glb = session_dir.join("truth/configurations.glb");
        let mesh = talkinghead::model::read_glb(&glb).map_err(|e| miss(e.to_string()))?;
        let truth = generic
            .mesh
            .parts
            .iter()
            .map(|gp| {
                let tp = mesh
                    .part(&gp.name)
                    .filter(|tp| tp.positions.len() == gp.positions.len())
                    .ok_or_else(|| {
                        miss(format!(
                            "{}: no part `{}` with the generic topology",
                            glb.display(),
                            gp.name
                        ))
                    })?;
                Ok(tp.positions.iter().map(|p| p.map(|x| x as f64)).collect())
            })
            .collect::<Result<Vec<_>, MatchError>>()?;
        let beads = labels.iter().map(|l| session.beads.contains(l)).collect();
        Ok(SyntheticNeutral {
            beads,
            generic,
            fleshpoints,
            pairs,
            labels,
            true_markers,
            truth,
        })
    }

    /// The input of `match_mesh`.
    pub fn input(&self) -> MatchInput<'_> {
        MatchInput {
            mesh: &self.generic.mesh,
            fleshpoints: self.fleshpoints.clone(),
            pairs: self.pairs.clone(),
        }
    }

    /// Scores matched positions against the truth; the skin within 10 mm of a true skin
    /// marker (`beads_only`: of a true bead, which leaves out the inside
    /// of the lips that only the lip markers come near).
    pub fn score(&self, matched: &[Vec<[f64; 3]>], beads_only: bool) -> Score {
        let parts = &self.generic.mesh.parts;
        let indices: Vec<&[u32]> = parts.iter().map(|p| p.indices.as_slice()).collect();
        let skin = parts.iter().position(|p| p.name == "skin").unwrap_or(0);
        let features: Vec<(usize, u32)> = self.pairs.iter().map(|p| (p.part, p.vertex)).collect();
        let near: Vec<[f64; 3]> = self
            .true_markers
            .iter()
            .zip(&self.beads)
            .filter(|(m, &b)| m.part == skin && (b || !beads_only))
            .map(|(m, _)| m.position)
            .collect();
        score(
            matched,
            &self.truth,
            &indices,
            &self.true_markers,
            skin,
            &near,
            &features,
            10.0,
        )
    }
}
