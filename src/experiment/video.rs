//! Where frames go: an H.264 `.mp4` made by an `ffmpeg` child fed raw RGBA frames through its
//! stdin (one thread, bit-exact flags, fixed encoder settings, so the same frames and sound give
//! the same file), or a directory of numbered PNGs (`frame_00000.png` …) beside `audio.wav`.
//! Also: hashing what a video decodes to, which is how manifests let anyone check a stimulus.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::thread::JoinHandle;

use image::RgbaImage;

use super::{ExperimentError, Fps};

/// The encoder settings, recorded in manifests: changing any of them changes every file.
pub const X264_PARAMS: &str =
    "threads=1:lookahead-threads=1:sliced-threads=0:keyint=50:min-keyint=1:scenecut=0";
pub const X264_PRESET: &str = "medium";
pub const X264_CRF: &str = "18";
pub const AAC_BITRATE: &str = "192k";

/// A running `ffmpeg` that turns RGBA frames (and a WAV) into an mp4.
pub struct Mp4Writer {
    child: Child,
    stdin: Option<ChildStdin>,
    stderr: Option<JoinHandle<String>>,
    path: PathBuf,
    tmp: PathBuf,
    size: (u32, u32),
}

impl Mp4Writer {
    /// Starts ffmpeg writing `path` (through `path` + `.part`, renamed on success, so that a file
    /// named like a stimulus is always complete). `audio` is muxed with its first sample at t = 0;
    /// none gives a video without an audio stream.
    pub fn start(
        path: &Path,
        size: (u32, u32),
        fps: Fps,
        audio: Option<&Path>,
    ) -> Result<Mp4Writer, ExperimentError> {
        let (w, h) = size;
        if w % 2 != 0 || h % 2 != 0 {
            return Err(ExperimentError::Invalid(format!(
                "size {w}x{h}: H.264 in yuv420p needs an even width and height"
            )));
        }
        let tmp = part_path(path);
        let mut cmd = Command::new("ffmpeg");
        cmd.args(["-hide_banner", "-loglevel", "error", "-y", "-threads", "1"]);
        cmd.args([
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgba",
            "-s",
            &format!("{w}x{h}"),
        ]);
        cmd.args([
            "-framerate",
            &format!("{}/{}", fps.num, fps.den),
            "-i",
            "pipe:0",
        ]);
        if let Some(a) = audio {
            cmd.args(["-threads", "1", "-i"]).arg(a);
        }
        cmd.args(["-map", "0:v:0"]);
        if audio.is_some() {
            cmd.args(["-map", "1:a:0"]);
        }
        cmd.args(["-filter_threads", "1", "-vf"]);
        cmd.arg("scale=out_color_matrix=bt709:out_range=tv:flags=bicubic+accurate_rnd+full_chroma_int,format=yuv420p");
        cmd.args(["-c:v", "libx264", "-preset", X264_PRESET, "-crf", X264_CRF]);
        cmd.args(["-threads", "1", "-x264-params", X264_PARAMS]);
        cmd.args(["-colorspace", "bt709", "-color_primaries", "bt709"]);
        cmd.args(["-color_trc", "bt709", "-color_range", "tv"]);
        if audio.is_some() {
            cmd.args(["-c:a", "aac", "-b:a", AAC_BITRATE]);
        }
        cmd.args([
            "-fflags",
            "+bitexact",
            "-flags:v",
            "+bitexact",
            "-flags:a",
            "+bitexact",
        ]);
        cmd.args(["-map_metadata", "-1", "-map_chapters", "-1", "-f", "mp4"]);
        cmd.arg(&tmp);
        cmd.stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped());
        let mut child = cmd.spawn().map_err(|source| ExperimentError::Spawn {
            program: "ffmpeg".into(),
            source,
        })?;
        let stdin = child.stdin.take();
        let stderr = child.stderr.take().map(|mut e| {
            std::thread::spawn(move || {
                let mut s = String::new();
                let _ = e.read_to_string(&mut s);
                s
            })
        });
        Ok(Mp4Writer {
            child,
            stdin,
            stderr,
            path: path.to_path_buf(),
            tmp,
            size,
        })
    }

    /// Sends one frame.
    pub fn write(&mut self, img: &RgbaImage) -> Result<(), ExperimentError> {
        if img.dimensions() != self.size {
            return Err(ExperimentError::Render(format!(
                "the renderer gave a {}x{} frame for a {}x{} video",
                img.width(),
                img.height(),
                self.size.0,
                self.size.1
            )));
        }
        let res = match self.stdin.as_mut() {
            Some(s) => s.write_all(img.as_raw()),
            None => Ok(()),
        };
        if res.is_err() {
            // ffmpeg has stopped: its message says why.
            return Err(self.fail());
        }
        Ok(())
    }

    /// Closes the pipe, waits for ffmpeg and moves the file into place.
    pub fn finish(mut self) -> Result<PathBuf, ExperimentError> {
        drop(self.stdin.take());
        let status = self
            .child
            .wait()
            .map_err(|e| ExperimentError::io(&self.path, e))?;
        let stderr = self
            .stderr
            .take()
            .and_then(|h| h.join().ok())
            .unwrap_or_default();
        if !status.success() {
            let _ = std::fs::remove_file(&self.tmp);
            return Err(ExperimentError::Tool {
                program: "ffmpeg".into(),
                path: self.path.clone(),
                stderr: stderr.trim().to_string(),
            });
        }
        std::fs::rename(&self.tmp, &self.path).map_err(|e| ExperimentError::io(&self.path, e))?;
        Ok(self.path.clone())
    }

    fn fail(&mut self) -> ExperimentError {
        drop(self.stdin.take());
        let _ = self.child.wait();
        let stderr = self
            .stderr
            .take()
            .and_then(|h| h.join().ok())
            .unwrap_or_default();
        let _ = std::fs::remove_file(&self.tmp);
        ExperimentError::Tool {
            program: "ffmpeg".into(),
            path: self.path.clone(),
            stderr: stderr.trim().to_string(),
        }
    }
}

impl Drop for Mp4Writer {
    fn drop(&mut self) {
        // An unfinished writer (an error on our side) must not leave ffmpeg running.
        if self.stdin.is_some() {
            drop(self.stdin.take());
            let _ = self.child.kill();
            let _ = self.child.wait();
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

fn part_path(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_os_string();
    s.push(".part");
    PathBuf::from(s)
}

/// The name of frame `k` in a directory output.
pub fn frame_file_name(k: u64) -> String {
    format!("frame_{k:05}.png")
}

/// Writes frame `k` as a PNG into `dir`.
pub fn write_png_frame(dir: &Path, k: u64, img: &RgbaImage) -> Result<PathBuf, ExperimentError> {
    let p = dir.join(frame_file_name(k));
    img.save_with_format(&p, image::ImageFormat::Png)
        .map_err(|source| ExperimentError::Png {
            path: p.clone(),
            source,
        })?;
    Ok(p)
}

/// SHA-256 of what ffmpeg decodes from a file: the video stream as raw yuv420p frames, and the
/// first audio stream (if any) as 32-bit float samples. `None` where the stream is absent.
pub fn decoded_hashes(path: &Path) -> Result<(Option<String>, Option<String>), ExperimentError> {
    let video = decode_hash(
        path,
        &["-map", "0:v:0", "-f", "rawvideo", "-pix_fmt", "yuv420p"],
    )?;
    let audio = if has_audio(path)? {
        decode_hash(path, &["-map", "0:a:0", "-f", "f32le", "-c:a", "pcm_f32le"])?
    } else {
        None
    };
    Ok((video, audio))
}

fn decode_hash(path: &Path, args: &[&str]) -> Result<Option<String>, ExperimentError> {
    use sha2::{Digest, Sha256};
    let mut child = Command::new("ffmpeg")
        .args([
            "-hide_banner",
            "-loglevel",
            "error",
            "-nostdin",
            "-threads",
            "1",
            "-i",
        ])
        .arg(path)
        .args(args)
        .args(["-threads", "1", "pipe:1"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|source| ExperimentError::Spawn {
            program: "ffmpeg".into(),
            source,
        })?;
    let stderr = child.stderr.take().map(|mut e| {
        std::thread::spawn(move || {
            let mut s = String::new();
            let _ = e.read_to_string(&mut s);
            s
        })
    });
    let mut h = Sha256::new();
    let mut n = 0usize;
    if let Some(mut out) = child.stdout.take() {
        let mut buf = vec![0u8; 1 << 16];
        loop {
            let k = out
                .read(&mut buf)
                .map_err(|e| ExperimentError::io(path, e))?;
            if k == 0 {
                break;
            }
            n += k;
            h.update(&buf[..k]);
        }
    }
    let status = child.wait().map_err(|e| ExperimentError::io(path, e))?;
    let err = stderr.and_then(|t| t.join().ok()).unwrap_or_default();
    if !status.success() {
        return Err(ExperimentError::Tool {
            program: "ffmpeg".into(),
            path: path.to_path_buf(),
            stderr: err.trim().to_string(),
        });
    }
    Ok((n > 0).then(|| super::hex(&h.finalize())))
}

/// Whether the file has an audio stream (ffprobe).
pub fn has_audio(path: &Path) -> Result<bool, ExperimentError> {
    let out = Command::new("ffprobe")
        .args([
            "-v",
            "error",
            "-select_streams",
            "a",
            "-show_entries",
            "stream=index",
        ])
        .args(["-of", "csv=p=0"])
        .arg(path)
        .output()
        .map_err(|source| ExperimentError::Spawn {
            program: "ffprobe".into(),
            source,
        })?;
    if !out.status.success() {
        return Err(ExperimentError::Tool {
            program: "ffprobe".into(),
            path: path.to_path_buf(),
            stderr: String::from_utf8_lossy(&out.stderr).trim().to_string(),
        });
    }
    Ok(!String::from_utf8_lossy(&out.stdout).trim().is_empty())
}

/// Decodes the first audio stream to interleaved f32 samples at its own rate (for checks).
pub fn decode_audio(path: &Path) -> Result<Vec<f32>, ExperimentError> {
    let out = Command::new("ffmpeg")
        .args(["-hide_banner", "-loglevel", "error", "-nostdin", "-i"])
        .arg(path)
        .args([
            "-map",
            "0:a:0",
            "-f",
            "f32le",
            "-c:a",
            "pcm_f32le",
            "pipe:1",
        ])
        .output()
        .map_err(|source| ExperimentError::Spawn {
            program: "ffmpeg".into(),
            source,
        })?;
    if !out.status.success() {
        return Err(ExperimentError::Tool {
            program: "ffmpeg".into(),
            path: path.to_path_buf(),
            stderr: String::from_utf8_lossy(&out.stderr).trim().to_string(),
        });
    }
    Ok(out
        .stdout
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect())
}
