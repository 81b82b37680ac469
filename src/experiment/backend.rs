//! The real [`Backend`]: speakers from `model::resolve_speaker`, frames from the wgpu
//! `render::FrameRenderer` (one GPU context per job), and motion from trajectory CSVs (phoneme
//! scripts through `phonetics` once it is there).

use std::path::Path;

use glam::{Vec3, Vec4};
use image::RgbaImage;

use super::batch::{Backend, Loaded, Speaker};
use super::{csv, ExperimentError, FrameSource, ParamTrack};
use crate::model::clone::SpeakerClone;
use crate::model::resolve_speaker;
use crate::params::{Params, NAMES, N_PARAMS};
use crate::render::offscreen::srgb_to_linear;
use crate::render::{FrameRenderer, View};

/// Speakers, scripts and renderers of the program itself.
#[derive(Clone, Debug, Default)]
pub struct GpuBackend;

impl Backend for GpuBackend {
    fn speaker(&self, name: Option<&str>) -> Result<Speaker, String> {
        let dir = resolve_speaker(name).map_err(|e| e.to_string())?;
        if !dir.is_dir() {
            return Err(format!(
                "speaker directory {} does not exist",
                dir.display()
            ));
        }
        Ok(Speaker { dir })
    }

    fn check_view(&self, view: &str) -> Result<(), String> {
        parse_view(view).map(|_| ())
    }

    fn load(&self, script: &Path, _speaker: &Speaker) -> Result<Loaded, String> {
        let is_csv = script
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case("csv"));
        if is_csv {
            let t = CsvTrack::read(script).map_err(|e| e.to_string())?;
            return Ok(Loaded {
                track: Box::new(t),
                audio: None,
            });
        }
        Err(format!(
            "{}: phoneme scripts are read by the phonetics module, not in this build yet; give a trajectory CSV",
            script.display()
        ))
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
        let source = GpuSource::new(clone, view, size, background).map_err(|e| e.to_string())?;
        Ok(Box::new(source))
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
}

impl GpuSource {
    /// Opens a renderer for a loaded clone.
    pub fn new(
        clone: SpeakerClone,
        view: View,
        size: (u32, u32),
        background: [u8; 3],
    ) -> Result<GpuSource, ExperimentError> {
        let renderer = FrameRenderer::new(&clone, view, size, srgb_to_linear(background))
            .map_err(|e| ExperimentError::Render(e.to_string()))?;
        Ok(GpuSource {
            renderer,
            clone,
            size,
        })
    }
}

impl FrameSource for GpuSource {
    fn size(&self) -> (u32, u32) {
        self.size
    }

    fn frame(&mut self, params: &Params) -> Result<RgbaImage, ExperimentError> {
        Ok(self.renderer.frame(params))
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

/// A trajectory CSV (`time,jaw_open,…,larynx`, rows at increasing times), linearly interpolated
/// and held at its ends. Its duration is one frame period past the last row: rows k = 0…n−1 at
/// k/fps describe n frames.
pub struct CsvTrack {
    pub times: Vec<f64>,
    pub values: Vec<Params>,
}

impl CsvTrack {
    pub fn read(path: &Path) -> Result<CsvTrack, ExperimentError> {
        let text = std::fs::read_to_string(path).map_err(|e| ExperimentError::io(path, e))?;
        let err = |line, reason: String| ExperimentError::Csv {
            path: path.into(),
            line,
            reason,
        };
        let recs = csv::parse(&text).map_err(|(l, r)| err(l, r))?;
        let Some((head, rows)) = recs.split_first() else {
            return Err(err(
                1,
                "empty file: expected a header `time,jaw_open,...`".into(),
            ));
        };
        let expected: Vec<&str> = std::iter::once("time").chain(NAMES).collect();
        if head.cells != expected {
            return Err(err(
                head.line,
                format!(
                    "the header is `{}`; expected `{}`",
                    head.cells.join(","),
                    expected.join(",")
                ),
            ));
        }
        let mut times = Vec::new();
        let mut values = Vec::new();
        for r in rows {
            if r.cells.len() != 7 {
                return Err(err(r.line, format!("{} cells, expected 7", r.cells.len())));
            }
            let mut v = [0.0; 7];
            for (i, c) in r.cells.iter().enumerate() {
                v[i] = c
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| err(r.line, format!("`{c}` is not a number")))?;
            }
            if times.last().is_some_and(|&t| v[0] <= t) {
                return Err(err(r.line, format!("time {} does not increase", v[0])));
            }
            times.push(v[0]);
            values.push([v[1], v[2], v[3], v[4], v[5], v[6]]);
        }
        if times.is_empty() {
            return Err(err(head.line, "no rows after the header".into()));
        }
        Ok(CsvTrack { times, values })
    }
}

impl ParamTrack for CsvTrack {
    fn at(&self, t: f64) -> Params {
        let i = self.times.partition_point(|&x| x <= t);
        if i == 0 {
            return self.values[0];
        }
        if i == self.times.len() {
            return self.values[i - 1];
        }
        let (t0, t1) = (self.times[i - 1], self.times[i]);
        let f = (t - t0) / (t1 - t0);
        let (a, b) = (self.values[i - 1], self.values[i]);
        std::array::from_fn(|k| a[k] + f * (b[k] - a[k]))
    }

    fn duration(&self) -> f64 {
        let n = self.times.len();
        let step = if n >= 2 {
            (self.times[n - 1] - self.times[0]) / (n - 1) as f64
        } else {
            0.0
        };
        self.times[n - 1] + step
    }
}
