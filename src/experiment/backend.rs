//! The real [`Backend`]: speakers, scripts and trajectories through the library's one utterance
//! path ([`crate::utterance`]: a phoneme script (RON, TextGrid, .pho, .lab) becomes a trajectory
//! with the speaker's targets and coarticulation model; a trajectory CSV is read as it is), and
//! frames from the wgpu `render::FrameRenderer` (one GPU context per job), with the speaker's
//! Face Units for blinks and gaze when it has them. The renderer is guarded: a panic in wgpu (a
//! lost device) becomes an error of the stimulus.

use std::path::Path;

use glam::{Vec3, Vec4};
use image::RgbaImage;

use super::batch::{Backend, Loaded, Speaker};
use super::{ExperimentError, FrameSource};
use crate::channels::{ChannelOptions, Pose};
use crate::model::clone::SpeakerClone;
use crate::params::{Params, N_PARAMS};
use crate::render::offscreen::srgb_to_linear;
use crate::render::{Antialias, FaceUnits, FrameRenderer, GpuContext, View};
use crate::utterance::{self, Utterance};

/// Speakers, scripts and renderers of the program itself.
#[derive(Clone, Debug, Default)]
pub struct GpuBackend {
    /// Phonemes the speaker has no target for take one of the same class (with a warning)
    /// instead of failing the stimulus.
    pub lenient: bool,
    /// How frames are antialiased.
    pub antialias: Antialias,
}

impl Backend for GpuBackend {
    fn antialias(&self) -> &'static str {
        self.antialias.name()
    }

    fn speaker(&self, name: Option<&str>) -> Result<Speaker, String> {
        let dir = utterance::speaker_dir(name).map_err(|e| e.to_string())?;
        Ok(Speaker { dir })
    }

    fn check_view(&self, view: &str) -> Result<(), String> {
        parse_view(view).map(|_| ())
    }

    fn load(&self, script: &Path, speaker: &Speaker) -> Result<Loaded, String> {
        let u = Utterance::load(script, utterance::Speaker::Dir(&speaker.dir), self.lenient)
            .map_err(|e| e.to_string())?;
        for w in &u.warnings {
            log::warn!("{}: {w}", script.display());
        }
        Ok(Loaded {
            track: u.track,
            audio: u.audio,
        })
    }

    fn renderer(
        &self,
        speaker: &Speaker,
        view: &str,
        size: (u32, u32),
        background: [u8; 3],
    ) -> Result<Box<dyn FrameSource>, String> {
        let view = parse_view(view)?;
        let clone = SpeakerClone::load(&speaker.dir).map_err(|e| e.to_string())?;
        // A GPU that fails (a lost device) gives an error for this stimulus, never a panic.
        let source = super::guard::guarded(|| {
            let mut source = GpuSource::new(clone, view, size, background)?;
            source.renderer.set_antialias(self.antialias);
            Ok(source)
        })
        .map_err(|e| e.to_string())?;
        Ok(Box::new(super::guard::Guarded::new(source)))
    }
}

fn parse_view(s: &str) -> Result<View, String> {
    View::from_name(s).ok_or_else(|| format!("view `{s}` is not front, profile or three-quarter"))
}

/// A [`FrameRenderer`] with the clone it draws, so feature points can be projected.
pub struct GpuSource {
    pub renderer: FrameRenderer,
    pub clone: SpeakerClone,
    size: (u32, u32),
    /// Why the clone has no Face Units for blinks and gaze, when it has none.
    no_units: Option<String>,
}

impl GpuSource {
    /// Opens a renderer for a loaded clone, with its Face Units for blinks and gaze when it has
    /// them (the frames at rest are the same either way).
    pub fn new(
        clone: SpeakerClone,
        view: View,
        size: (u32, u32),
        background: [u8; 3],
    ) -> Result<GpuSource, ExperimentError> {
        let (units, no_units) = match utterance::face_units(&clone) {
            Ok(u) => (Some(u), None),
            Err(e) => (None, Some(e.to_string())),
        };
        let ctx = GpuContext::new_headless().map_err(|e| ExperimentError::Render(e.to_string()))?;
        let renderer = FrameRenderer::with_units(
            ctx,
            &clone,
            units.as_ref(),
            view,
            size,
            srgb_to_linear(background),
        )
        .map_err(|e| ExperimentError::Render(e.to_string()))?;
        Ok(GpuSource {
            renderer,
            clone,
            size,
            no_units,
        })
    }

    fn units(&self) -> Option<&FaceUnits> {
        self.renderer.units()
    }
}

impl FrameSource for GpuSource {
    fn size(&self) -> (u32, u32) {
        self.size
    }

    fn frame(&mut self, params: &Params) -> Result<RgbaImage, ExperimentError> {
        Ok(self.renderer.frame(params))
    }

    fn check_channels(&self, options: &ChannelOptions) -> Result<(), ExperimentError> {
        if !options.needs_units() {
            return Ok(());
        }
        match self.units() {
            None => Err(ExperimentError::Invalid(
                self.no_units
                    .clone()
                    .unwrap_or_else(|| "the speaker has no Face Units for blinks and gaze".into()),
            )),
            Some(u) if options.gaze && !u.has_gaze() => Err(ExperimentError::Invalid(format!(
                "speaker {}: its rig has no eyeLook units on an `eyes` part, so no gaze",
                self.clone.dir.display()
            ))),
            Some(_) => Ok(()),
        }
    }

    /// Pipelined: frame k+1 is drawn while frame k is read back and handed on.
    fn frame_posed(&mut self, params: &Params, pose: &Pose) -> Result<RgbaImage, ExperimentError> {
        Ok(self.renderer.frame_posed(params, pose))
    }

    fn frames(
        &mut self,
        frames: &mut dyn Iterator<Item = (Params, Pose)>,
        sink: &mut dyn FnMut(RgbaImage) -> Result<(), ExperimentError>,
    ) -> Result<(), ExperimentError> {
        for (p, pose) in frames {
            if let Some(img) = self.renderer.push_posed(&p, &pose) {
                if let Err(e) = sink(img) {
                    while self.renderer.pop().is_some() {}
                    return Err(e);
                }
            }
        }
        while let Some(img) = self.renderer.pop() {
            if let Err(e) = sink(img) {
                while self.renderer.pop().is_some() {}
                return Err(e);
            }
        }
        Ok(())
    }

    fn stage_times(&self) -> Option<crate::render::StageTimes> {
        Some(self.renderer.stage_times())
    }

    /// The speaker's FDP vertices, deformed by `params` on the CPU (M + A·a on the skin) and
    /// projected with the renderer's camera.
    fn feature_points(&mut self, params: &Params) -> Option<Vec<(String, [f32; 2])>> {
        let skin = self.clone.skin();
        let (w, h) = (self.size.0 as f32, self.size.1 as f32);
        let vp = self.renderer.camera.view_proj(w / h);
        let mut out = Vec::new();
        for (name, &v) in &self.clone.file.feature_points {
            let v = v as usize;
            let mut p = Vec3::from(*skin.positions.get(v)?);
            for (k, t) in skin.targets.iter().enumerate().take(N_PARAMS) {
                p += Vec3::from(*t.deltas.get(v)?) * params[k] as f32;
            }
            let c = vp * Vec4::new(p.x, p.y, p.z, 1.0);
            if c.w <= 0.0 {
                continue;
            }
            let (x, y) = (c.x / c.w, c.y / c.w);
            out.push((name.clone(), [(x + 1.0) * 0.5 * w, (1.0 - y) * 0.5 * h]));
        }
        Some(out)
    }
}
