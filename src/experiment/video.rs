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

/// Frames queued for ffmpeg before [`Mp4Writer::write`] waits: enough that the renderer never
/// waits for the encoder unless the encoder is slower on average.
pub const ENCODER_QUEUE: usize = 16;

/// Where an mp4's time went (seconds).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EncodeTimes {
    pub frames: u64,
    /// ffmpeg's own CPU time (user + system, all its threads), when the platform tells it.
    pub ffmpeg_cpu: Option<f64>,
    /// Time the caller waited because the queue to ffmpeg was full.
    pub queue_wait: f64,
    /// Time the feeding thread spent blocked writing to ffmpeg's stdin (ffmpeg busy).
    pub pipe_write: f64,
    /// Time from closing ffmpeg's input to its exit (the encoder's tail).
    pub finish: f64,
}

/// The thread that writes queued frames into ffmpeg's stdin, so that rendering and encoding
/// overlap.
struct Feeder {
    tx: std::sync::mpsc::SyncSender<Vec<u8>>,
    /// Buffers the thread has written, back for reuse.
    spent: std::sync::mpsc::Receiver<Vec<u8>>,
    /// Returns the seconds spent in `write_all`, or the write error.
    handle: JoinHandle<std::io::Result<f64>>,
}

impl Feeder {
    fn start(mut stdin: ChildStdin) -> Feeder {
        let (tx, rx) = std::sync::mpsc::sync_channel::<Vec<u8>>(ENCODER_QUEUE);
        let (spent_tx, spent) = std::sync::mpsc::channel();
        let handle = std::thread::Builder::new()
            .name("ffmpeg feeder".into())
            .spawn(move || {
                let mut busy = 0.0;
                for frame in rx {
                    let t0 = std::time::Instant::now();
                    stdin.write_all(&frame)?;
                    busy += t0.elapsed().as_secs_f64();
                    let _ = spent_tx.send(frame);
                }
                // Dropping stdin here closes the pipe: ffmpeg sees the end of its input.
                Ok(busy)
            })
            .expect("spawn the ffmpeg feeder thread");
        Feeder { tx, spent, handle }
    }
}

/// A running `ffmpeg` that turns RGBA frames (and a WAV) into an mp4. Frames are queued to a
/// thread that feeds ffmpeg, so [`Mp4Writer::write`] returns at once unless
/// [`ENCODER_QUEUE`] frames are already waiting.
pub struct Mp4Writer {
    child: Child,
    feeder: Option<Feeder>,
    stderr: Option<JoinHandle<String>>,
    path: PathBuf,
    tmp: PathBuf,
    size: (u32, u32),
    times: EncodeTimes,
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
        let feeder = child.stdin.take().map(Feeder::start);
        let stderr = child.stderr.take().map(|mut e| {
            std::thread::spawn(move || {
                let mut s = String::new();
                let _ = e.read_to_string(&mut s);
                s
            })
        });
        Ok(Mp4Writer {
            child,
            feeder,
            stderr,
            path: path.to_path_buf(),
            tmp,
            size,
            times: EncodeTimes::default(),
        })
    }

    fn check_size(&self, img: &RgbaImage) -> Result<(), ExperimentError> {
        if img.dimensions() != self.size {
            return Err(ExperimentError::Render(format!(
                "the renderer gave a {}x{} frame for a {}x{} video",
                img.width(),
                img.height(),
                self.size.0,
                self.size.1
            )));
        }
        Ok(())
    }

    /// Sends one frame (copied into a buffer of the queue).
    pub fn write(&mut self, img: &RgbaImage) -> Result<(), ExperimentError> {
        self.check_size(img)?;
        let mut buf = self
            .feeder
            .as_ref()
            .and_then(|f| f.spent.try_recv().ok())
            .unwrap_or_default();
        buf.clear();
        buf.extend_from_slice(img.as_raw());
        self.send(buf)
    }

    /// Sends one frame, handing its pixels over without a copy.
    pub fn write_image(&mut self, img: RgbaImage) -> Result<(), ExperimentError> {
        self.check_size(&img)?;
        self.send(img.into_raw())
    }

    fn send(&mut self, frame: Vec<u8>) -> Result<(), ExperimentError> {
        let Some(feeder) = self.feeder.as_ref() else {
            return Ok(());
        };
        let t0 = std::time::Instant::now();
        let sent = match feeder.tx.try_send(frame) {
            Ok(()) => Ok(()),
            Err(std::sync::mpsc::TrySendError::Full(frame)) => {
                let r = feeder.tx.send(frame).map_err(|_| ());
                self.times.queue_wait += t0.elapsed().as_secs_f64();
                r
            }
            Err(std::sync::mpsc::TrySendError::Disconnected(_)) => Err(()),
        };
        if sent.is_err() {
            // The feeder stopped: ffmpeg has stopped reading, and its message says why.
            return Err(self.fail());
        }
        self.times.frames += 1;
        Ok(())
    }

    /// Closes the pipe, waits for ffmpeg and moves the file into place.
    pub fn finish(self) -> Result<PathBuf, ExperimentError> {
        self.finish_timed().map(|(p, _)| p)
    }

    /// As [`Mp4Writer::finish`], also returning where the time went.
    pub fn finish_timed(mut self) -> Result<(PathBuf, EncodeTimes), ExperimentError> {
        let fed = self.feeder.take().map(|f| {
            drop(f.tx);
            f.handle.join()
        });
        let t0 = std::time::Instant::now();
        let (status, cpu) = wait_with_cpu(&mut self.child);
        let status = status.map_err(|e| ExperimentError::io(&self.path, e))?;
        self.times.finish = t0.elapsed().as_secs_f64();
        self.times.ffmpeg_cpu = cpu;
        let stderr = self
            .stderr
            .take()
            .and_then(|h| h.join().ok())
            .unwrap_or_default();
        let fed_ok = match fed {
            Some(Ok(Ok(busy))) => {
                self.times.pipe_write = busy;
                true
            }
            Some(_) => false,
            None => true,
        };
        if !status.success() || !fed_ok {
            let _ = std::fs::remove_file(&self.tmp);
            return Err(ExperimentError::Tool {
                program: "ffmpeg".into(),
                path: self.path.clone(),
                stderr: stderr.trim().to_string(),
            });
        }
        std::fs::rename(&self.tmp, &self.path).map_err(|e| ExperimentError::io(&self.path, e))?;
        Ok((self.path.clone(), self.times))
    }

    fn fail(&mut self) -> ExperimentError {
        if let Some(f) = self.feeder.take() {
            drop(f.tx);
            let _ = f.handle.join();
        }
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
        if let Some(f) = self.feeder.take() {
            let _ = self.child.kill();
            drop(f.tx);
            let _ = f.handle.join();
            let _ = self.child.wait();
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Waits for `child` and, on Linux, reads its CPU time (user + system, all threads) just before
/// reaping it: once it has exited its `/proc` entry stays until it is waited for.
fn wait_with_cpu(child: &mut Child) -> (std::io::Result<std::process::ExitStatus>, Option<f64>) {
    #[cfg(target_os = "linux")]
    {
        let stat = format!("/proc/{}/stat", child.id());
        // Field 3 is the state (Z once it has exited); 14 and 15 are utime and stime in clock
        // ticks of USER_HZ, which is 100 on Linux.
        let read = || -> Option<(char, f64)> {
            let s = std::fs::read_to_string(&stat).ok()?;
            let rest = &s[s.rfind(')')? + 2..];
            let f: Vec<&str> = rest.split_whitespace().collect();
            let state = f.first()?.chars().next()?;
            let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
            Some((state, ticks / 100.0))
        };
        let mut cpu = None;
        loop {
            match read() {
                Some(('Z', t)) | Some(('X', t)) => {
                    cpu = Some(t);
                    break;
                }
                Some(_) => std::thread::sleep(std::time::Duration::from_millis(2)),
                None => break,
            }
        }
        (child.wait(), cpu)
    }
    #[cfg(not(target_os = "linux"))]
    {
        (child.wait(), None)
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

/// What one decoding pass over a file found: the first video frame's presentation time and the
/// SHA-256 of the decoded frames, and the decoded sound, as [`decoded_hashes`] and
/// [`super::sync::first_frame_pts`] give them in separate runs.
#[derive(Clone, Debug, PartialEq)]
pub struct Decoded {
    /// Presentation time of the first decoded video frame, seconds.
    pub video_first_pts: f64,
    /// SHA-256 of the video stream decoded to raw yuv420p frames.
    pub video_sha256: String,
    /// The first audio stream, when one was asked for.
    pub audio: Option<DecodedAudio>,
}

/// The first audio stream of a file, decoded.
#[derive(Clone, Debug, PartialEq)]
pub struct DecodedAudio {
    /// Presentation time of the first decoded audio frame (after the encoder's priming), seconds.
    pub first_pts: f64,
    /// As decoded: its own rate, channels and interleaved 32-bit float samples.
    pub sound: crate::sound::Sound,
    /// SHA-256 of those samples' little-endian bytes.
    pub sha256: String,
}

/// Decodes `path` once, as one file of [`decode_files`].
pub fn decode_once(path: &Path, audio: bool) -> Result<Decoded, ExperimentError> {
    let mut all = decode_files(&[(path, audio)])?;
    all.pop().ok_or_else(|| ExperimentError::Tool {
        program: "ffmpeg".into(),
        path: path.to_path_buf(),
        stderr: "nothing was decoded".into(),
    })
}

/// Decodes files, all in one ffmpeg process (where separate runs for each hash and each first
/// frame would start ffmpeg or ffprobe six times a file): each one's video to a SHA-256 of its
/// raw yuv420p frames and, where its flag is set, its first audio stream to 32-bit float samples.
/// Timestamps are the files' own (`-copyts`); each stream's first frame is read from the log line
/// of its own `showinfo` filter. A flag set for a file without an audio stream fails the run, as
/// does a file without video; the error does not say which file (decode that one alone).
pub fn decode_files(files: &[(&Path, bool)]) -> Result<Vec<Decoded>, ExperimentError> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static RUN: AtomicU64 = AtomicU64::new(0);
    let Some(&(first, _)) = files.first() else {
        return Ok(Vec::new());
    };
    let dir = std::env::temp_dir().join(format!(
        "talkinghead-decode-{}-{}",
        std::process::id(),
        RUN.fetch_add(1, Ordering::Relaxed)
    ));
    std::fs::create_dir_all(&dir).map_err(|e| ExperimentError::io(&dir, e))?;
    let mut cmd = Command::new("ffmpeg");
    cmd.args([
        "-hide_banner",
        "-nostdin",
        "-nostats",
        "-loglevel",
        "info",
        "-y",
        "-copyts",
    ]);
    for (path, _) in files {
        cmd.args(["-threads", "1", "-i"]).arg(path);
    }
    for (k, (_, audio)) in files.iter().enumerate() {
        cmd.args(["-map", &format!("{k}:v:0"), "-vf"])
            .arg(format!("showinfo@v{k}=checksum=0"))
            .args(["-pix_fmt", "yuv420p", "-c:v", "rawvideo", "-threads", "1"])
            .args(["-f", "hash", "-hash", "sha256"])
            .arg(dir.join(format!("{k}.sha256")));
        if *audio {
            cmd.args(["-map", &format!("{k}:a:0"), "-af"])
                .arg(format!("ashowinfo@a{k}"))
                .args(["-c:a", "pcm_f32le", "-f", "f32le"])
                .arg(dir.join(format!("{k}.f32")));
        }
    }
    let run = tool_output_and_log(cmd, "ffmpeg", first).and_then(|(_, log)| {
        files
            .iter()
            .enumerate()
            .map(|(k, &(path, audio))| read_decoded(&dir, k, path, audio, &log))
            .collect()
    });
    let _ = std::fs::remove_dir_all(&dir);
    run
}

/// File `k` of a [`decode_files`] run, from what it left in `dir` and its `log`.
fn read_decoded(
    dir: &Path,
    k: usize,
    path: &Path,
    audio: bool,
    log: &str,
) -> Result<Decoded, ExperimentError> {
    use sha2::{Digest, Sha256};
    let fail = |what: String| ExperimentError::Tool {
        program: "ffmpeg".into(),
        path: path.to_path_buf(),
        stderr: what,
    };
    let video_sha256 = std::fs::read_to_string(dir.join(format!("{k}.sha256")))
        .ok()
        .and_then(|l| l.trim().strip_prefix("SHA256=").map(str::to_string))
        .ok_or_else(|| fail("the hash of the decoded video was not written".into()))?;
    let video = first_frame_info(log, &format!("[showinfo@v{k} "))
        .ok_or_else(|| fail("the file has no video frame".into()))?;
    let video_first_pts =
        info_pts(&video).ok_or_else(|| fail(format!("no timestamp in `{video}`")))?;
    let audio = if audio {
        let line = first_frame_info(log, &format!("[ashowinfo@a{k} "))
            .ok_or_else(|| fail("the file's audio stream has no frame".into()))?;
        let field = |name: &str| {
            line.split_whitespace()
                .find_map(|w| w.strip_prefix(name))
                .and_then(|v| v.parse::<u16>().ok())
        };
        let rate = line
            .split_whitespace()
            .find_map(|w| w.strip_prefix("rate:"))
            .and_then(|v| v.parse::<u32>().ok());
        let (Some(first_pts), Some(rate), Some(channels)) =
            (info_pts(&line), rate, field("channels:"))
        else {
            return Err(fail(format!("no timestamp, rate or channels in `{line}`")));
        };
        let f32_path = dir.join(format!("{k}.f32"));
        let bytes = std::fs::read(&f32_path).map_err(|e| ExperimentError::io(&f32_path, e))?;
        let samples = bytes
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        Some(DecodedAudio {
            first_pts,
            sha256: super::hex(&Sha256::digest(&bytes)),
            sound: crate::sound::Sound {
                rate,
                channels,
                samples,
                bits: 32,
                float: true,
            },
        })
    } else {
        None
    };
    Ok(Decoded {
        video_first_pts,
        video_sha256,
        audio,
    })
}

/// The `showinfo` (or `ashowinfo`) log line of frame 0, from the filter whose lines start with
/// `filter`.
fn first_frame_info(log: &str, filter: &str) -> Option<String> {
    log.lines()
        .filter(|l| l.starts_with(filter))
        .find(|l| {
            l.split_once("] n:")
                .and_then(|(_, rest)| rest.split_whitespace().next())
                == Some("0")
        })
        .map(str::to_string)
}

/// The `pts_time:` of a `showinfo` line; `None` for `NOPTS`.
fn info_pts(line: &str) -> Option<f64> {
    line.split_whitespace()
        .find_map(|w| w.strip_prefix("pts_time:"))
        .and_then(|v| v.parse().ok())
}

/// Whether the file has an audio stream (ffprobe).
pub fn has_audio(path: &Path) -> Result<bool, ExperimentError> {
    let mut cmd = Command::new("ffprobe");
    cmd.args([
        "-v",
        "error",
        "-select_streams",
        "a",
        "-show_entries",
        "stream=index",
    ])
    .args(["-of", "csv=p=0"])
    .arg(path);
    let out = tool_output(cmd, "ffprobe", path)?;
    Ok(!String::from_utf8_lossy(&out).trim().is_empty())
}

/// Runs `cmd` (the program `program`, reading `path`) to its end: its standard output, or an
/// error that carries what it printed on standard error.
pub(crate) fn tool_output(
    cmd: Command,
    program: &str,
    path: &Path,
) -> Result<Vec<u8>, ExperimentError> {
    tool_output_and_log(cmd, program, path).map(|(out, _)| out)
}

/// As [`tool_output`], also returning what it printed on standard error.
fn tool_output_and_log(
    mut cmd: Command,
    program: &str,
    path: &Path,
) -> Result<(Vec<u8>, String), ExperimentError> {
    let out = cmd
        .stdin(Stdio::null())
        .output()
        .map_err(|source| ExperimentError::Spawn {
            program: program.into(),
            source,
        })?;
    let log = String::from_utf8_lossy(&out.stderr).into_owned();
    if !out.status.success() {
        // The end of the log says why; with `-loglevel info` the start is the streams' list.
        let tail: Vec<&str> = log.trim().lines().rev().take(8).collect();
        return Err(ExperimentError::Tool {
            program: program.into(),
            path: path.to_path_buf(),
            stderr: tail.into_iter().rev().collect::<Vec<_>>().join("\n"),
        });
    }
    Ok((out.stdout, log))
}

/// Decodes the first audio stream to interleaved f32 samples at its own rate (for checks).
pub fn decode_audio(path: &Path) -> Result<Vec<f32>, ExperimentError> {
    decode_f32(path, &[])
}

/// The first audio stream decoded by ffmpeg to f32 samples, `options` (e.g. `-ac 1 -ar 8000`)
/// given before the output format.
pub fn decode_f32(path: &Path, options: &[&str]) -> Result<Vec<f32>, ExperimentError> {
    let mut cmd = Command::new("ffmpeg");
    cmd.args(["-hide_banner", "-loglevel", "error", "-nostdin", "-i"])
        .arg(path)
        .args(["-map", "0:a:0"])
        .args(options)
        .args(["-f", "f32le", "-c:a", "pcm_f32le", "pipe:1"]);
    Ok(tool_output(cmd, "ffmpeg", path)?
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect())
}

/// `ffmpeg -version`'s version, with those of the libraries that make the bytes (libavcodec,
/// libavformat), e.g. `5.1.9-0+deb12u1 (libavcodec 59.37.100, libavformat 59.27.100)`. Asked
/// once per process.
pub fn ffmpeg_version() -> Result<String, ExperimentError> {
    static VERSION: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    if let Some(v) = VERSION.get() {
        return Ok(v.clone());
    }
    let out = Command::new("ffmpeg")
        .arg("-version")
        .stdin(Stdio::null())
        .output()
        .map_err(|source| ExperimentError::Spawn {
            program: "ffmpeg".into(),
            source,
        })?;
    let text = String::from_utf8_lossy(&out.stdout);
    let version = text
        .lines()
        .next()
        .and_then(|l| l.strip_prefix("ffmpeg version "))
        .and_then(|l| l.split_whitespace().next())
        .filter(|_| out.status.success())
        .ok_or_else(|| ExperimentError::Tool {
            program: "ffmpeg".into(),
            path: "-version".into(),
            stderr: format!(
                "no version in its output: {}",
                text.lines().next().unwrap_or_default()
            ),
        })?;
    // Lines like `libavcodec     59. 37.100 / 59. 37.100`: the version it runs with.
    let lib = |name: &str| {
        text.lines()
            .find_map(|l| l.trim().strip_prefix(name))
            .and_then(|rest| rest.split('/').next_back())
            .map(|v| v.split_whitespace().collect::<String>())
    };
    let libs: Vec<String> = ["libavcodec", "libavformat"]
        .iter()
        .filter_map(|n| lib(n).map(|v| format!("{n} {v}")))
        .collect();
    let full = if libs.is_empty() {
        version.to_string()
    } else {
        format!("{version} ({})", libs.join(", "))
    };
    Ok(VERSION.get_or_init(|| full).clone())
}
