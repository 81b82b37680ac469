//! Animation clocks for the player: the audio clock (the sound card decides what time it is, so the
//! lips stay on the sound over minutes) and a monotonic fallback when there is no sound.
//!
//! The audio clock reads what the output callback published: which timeline frame it wrote first,
//! when it ran, and the output latency the host reported for that buffer (cpal's `playback −
//! callback`). The sample heard now is the one written `now − callback − latency` seconds after the
//! first of that buffer. Time is read from a [`WallClock`] so that tests can drive a fake stream.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// What the window asks of a clock: the animation time, and the user's controls.
pub trait Clock {
    /// Animation time in seconds, in `0..=duration()`.
    fn now(&self) -> f64;
    /// Pauses (`true`) or resumes (`false`); the time shown stays where it was.
    fn set_paused(&mut self, paused: bool);
    fn is_paused(&self) -> bool;
    /// Jumps to `t` seconds (clamped to the timeline).
    fn seek(&mut self, t: f64);
    /// Whether the time wraps to 0 at the end instead of stopping there.
    fn set_looping(&mut self, looping: bool);
    fn is_looping(&self) -> bool;
    /// Length of the timeline in seconds.
    fn duration(&self) -> f64;
    /// One line saying what drives this clock (shown once at start).
    fn describe(&self) -> String;
}

/// A source of wall-clock time in nanoseconds since an arbitrary epoch, shared with the audio
/// thread. The real one is [`SystemWall`]; tests use [`FakeWall`].
pub trait WallClock: Send + Sync {
    fn now_ns(&self) -> u64;
}

/// `std::time::Instant` since the clock was made.
pub struct SystemWall {
    epoch: Instant,
}

impl SystemWall {
    pub fn new() -> Self {
        SystemWall {
            epoch: Instant::now(),
        }
    }
}

impl Default for SystemWall {
    fn default() -> Self {
        Self::new()
    }
}

impl WallClock for SystemWall {
    fn now_ns(&self) -> u64 {
        self.epoch.elapsed().as_nanos() as u64
    }
}

/// A wall clock that moves only when told to (tests).
#[derive(Default)]
pub struct FakeWall(AtomicU64);

impl FakeWall {
    pub fn set_ns(&self, ns: u64) {
        self.0.store(ns, Ordering::SeqCst);
    }
}

impl WallClock for FakeWall {
    fn now_ns(&self) -> u64 {
        self.0.load(Ordering::SeqCst)
    }
}

fn wrap_or_clamp(t: f64, duration: f64, looping: bool) -> f64 {
    if looping && duration > 0.0 {
        t.rem_euclid(duration)
    } else {
        t.clamp(0.0, duration.max(0.0))
    }
}

/// Time from a monotonic wall clock: used when there is no audio or no sound device.
pub struct MonotonicClock {
    wall: Arc<dyn WallClock>,
    /// Wall time (ns) at which the animation time was 0 for the current run.
    origin_ns: i128,
    paused_at: Option<f64>,
    looping: bool,
    duration: f64,
}

impl MonotonicClock {
    pub fn new(wall: Arc<dyn WallClock>, duration: f64) -> Self {
        let origin_ns = wall.now_ns() as i128;
        MonotonicClock {
            wall,
            origin_ns,
            paused_at: None,
            looping: false,
            duration,
        }
    }
}

impl Clock for MonotonicClock {
    fn now(&self) -> f64 {
        if let Some(t) = self.paused_at {
            return t;
        }
        let t = (self.wall.now_ns() as i128 - self.origin_ns) as f64 * 1e-9;
        wrap_or_clamp(t, self.duration, self.looping)
    }

    fn set_paused(&mut self, paused: bool) {
        match (paused, self.paused_at) {
            (true, None) => self.paused_at = Some(self.now()),
            (false, Some(t)) => {
                self.paused_at = None;
                self.seek(t);
            }
            _ => {}
        }
    }

    fn is_paused(&self) -> bool {
        self.paused_at.is_some()
    }

    fn seek(&mut self, t: f64) {
        let t = t.clamp(0.0, self.duration.max(0.0));
        if self.paused_at.is_some() {
            self.paused_at = Some(t);
        } else {
            self.origin_ns = self.wall.now_ns() as i128 - (t * 1e9).round() as i128;
        }
    }

    fn set_looping(&mut self, looping: bool) {
        // Re-anchor at the time shown, so that switching never makes the picture jump.
        let t = self.now();
        self.looping = looping;
        self.seek(t);
    }

    fn is_looping(&self) -> bool {
        self.looping
    }

    fn duration(&self) -> f64 {
        self.duration
    }

    fn describe(&self) -> String {
        "clock: monotonic (no audio playing)".to_string()
    }
}

const NO_SEEK: u64 = u64::MAX;

/// State shared between the output callback (which writes it) and the [`AudioClock`] (which reads
/// it). Everything is atomic: the audio thread never waits for a lock.
pub struct StreamShared {
    /// Output frames per second of the device.
    pub rate: u32,
    /// Length of the timeline in output frames.
    pub total_frames: u64,
    /// Frames the callback has delivered since the stream started, silence included.
    pub frames_played: AtomicU64,
    /// Number of callbacks so far.
    pub callbacks: AtomicU64,
    /// Underruns the host reported: buffers not filled in time, heard as a gap or a click.
    pub underruns: AtomicU64,
    paused: AtomicBool,
    looping: AtomicBool,
    seek_request: AtomicU64,
    // The last buffer, published under a sequence lock (odd while being written).
    seq: AtomicU64,
    anchor_cursor: AtomicU64,
    anchor_len: AtomicU64,
    anchor_wall_ns: AtomicU64,
    anchor_latency_ns: AtomicU64,
    run_start: AtomicU64,
}

/// What the clock knows of the last buffer the callback wrote.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Anchor {
    /// Unwrapped timeline frame of the buffer's first frame.
    cursor: u64,
    /// Timeline frames the buffer carried (0 when it was silence for a pause).
    len: u64,
    wall_ns: u64,
    latency_ns: u64,
    /// The frame playback (re)started from after the last seek: time never shows less.
    run_start: u64,
}

impl StreamShared {
    pub fn new(rate: u32, total_frames: u64) -> Arc<Self> {
        Arc::new(StreamShared {
            rate,
            total_frames,
            frames_played: AtomicU64::new(0),
            callbacks: AtomicU64::new(0),
            underruns: AtomicU64::new(0),
            paused: AtomicBool::new(false),
            looping: AtomicBool::new(false),
            seek_request: AtomicU64::new(NO_SEEK),
            seq: AtomicU64::new(0),
            anchor_cursor: AtomicU64::new(0),
            anchor_len: AtomicU64::new(0),
            anchor_wall_ns: AtomicU64::new(0),
            anchor_latency_ns: AtomicU64::new(0),
            run_start: AtomicU64::new(0),
        })
    }

    /// The output latency the host reported for the last buffer that carried sound, seconds.
    pub fn latency(&self) -> f64 {
        self.read().latency_ns as f64 * 1e-9
    }

    fn publish(&self, a: Anchor) {
        self.seq.fetch_add(1, Ordering::SeqCst);
        self.anchor_cursor.store(a.cursor, Ordering::SeqCst);
        self.anchor_len.store(a.len, Ordering::SeqCst);
        self.anchor_wall_ns.store(a.wall_ns, Ordering::SeqCst);
        self.anchor_latency_ns.store(a.latency_ns, Ordering::SeqCst);
        self.run_start.store(a.run_start, Ordering::SeqCst);
        self.seq.fetch_add(1, Ordering::SeqCst);
    }

    fn read(&self) -> Anchor {
        loop {
            let s1 = self.seq.load(Ordering::SeqCst);
            if s1 % 2 == 1 {
                std::hint::spin_loop();
                continue;
            }
            let a = Anchor {
                cursor: self.anchor_cursor.load(Ordering::SeqCst),
                len: self.anchor_len.load(Ordering::SeqCst),
                wall_ns: self.anchor_wall_ns.load(Ordering::SeqCst),
                latency_ns: self.anchor_latency_ns.load(Ordering::SeqCst),
                run_start: self.run_start.load(Ordering::SeqCst),
            };
            if self.seq.load(Ordering::SeqCst) == s1 {
                return a;
            }
        }
    }
}

/// The audio thread's side: owns the samples (already at the device's rate and channel count,
/// interleaved) and the play cursor; fills each buffer the host asks for.
pub struct Feeder {
    shared: Arc<StreamShared>,
    samples: Arc<[f32]>,
    channels: usize,
    /// Unwrapped timeline frame of the next frame to write.
    cursor: u64,
    run_start: u64,
    /// Wall time of the first callback (for [`Feeder::hold`]).
    started_ns: Option<u64>,
}

/// How far (seconds of sound) a host may take frames ahead of the wall clock before
/// [`Feeder::hold`] holds its callback back: more than any real device's buffer, so only a host
/// that does not play in real time is ever held.
pub const MAX_AHEAD_S: f64 = 0.5;

impl Feeder {
    /// `samples` holds `channels`-interleaved frames; frames past its end (up to the timeline's
    /// length) are silence.
    pub fn new(shared: Arc<StreamShared>, samples: Arc<[f32]>, channels: usize) -> Self {
        Feeder {
            shared,
            samples,
            channels: channels.max(1),
            cursor: 0,
            run_start: 0,
            started_ns: None,
        }
    }

    /// How long the callback should wait, when called at `wall_ns` after a buffer, before it
    /// returns: the time by which the frames handed out so far run more than [`MAX_AHEAD_S`]
    /// ahead of the wall clock since the first callback. A real device takes frames as it plays
    /// them, so this is None for it; ALSA's null output (headless renders and CI) takes them
    /// as fast as they come, which without the wait spins a core and plays the whole sound, and
    /// so the animation's clock, at once.
    pub fn hold(&self, wall_ns: u64) -> Option<std::time::Duration> {
        let started = self.started_ns?;
        let handed_out = self.shared.frames_played.load(Ordering::SeqCst);
        let sound = handed_out as f64 / self.shared.rate.max(1) as f64;
        let elapsed = wall_ns.saturating_sub(started) as f64 * 1e-9;
        let ahead = sound - elapsed - MAX_AHEAD_S;
        (ahead > 0.0).then(|| std::time::Duration::from_secs_f64(ahead))
    }

    /// Fills one output buffer. `wall_ns` is when the host called us, `latency_ns` how long until
    /// the buffer's first frame reaches the speaker (cpal: `playback − callback`).
    pub fn fill<T>(
        &mut self,
        out: &mut [T],
        wall_ns: u64,
        latency_ns: u64,
        convert: impl Fn(f32) -> T,
    ) where
        T: Copy,
    {
        let sh = &*self.shared;
        let frames = out.len() / self.channels;
        self.started_ns.get_or_insert(wall_ns);
        // Read `paused` before the seek request: resuming posts the seek first, so a callback that
        // sees the stream unpaused also sees where to resume from.
        let paused = sh.paused.load(Ordering::SeqCst);
        let seek = sh.seek_request.swap(NO_SEEK, Ordering::SeqCst);
        if seek != NO_SEEK {
            self.cursor = seek.min(sh.total_frames);
            self.run_start = self.cursor;
        }
        let looping = sh.looping.load(Ordering::SeqCst);
        let total = sh.total_frames;
        let start = self.cursor;
        let mut advanced = 0u64;
        let silence = convert(0.0);
        for f in 0..frames {
            let frame_out = &mut out[f * self.channels..(f + 1) * self.channels];
            if paused || (!looping && start + f as u64 >= total) || total == 0 {
                frame_out.fill(silence);
                continue;
            }
            let pos = start + f as u64;
            let src = if looping { pos % total } else { pos } as usize;
            let base = src * self.channels;
            for (c, o) in frame_out.iter_mut().enumerate() {
                *o = convert(self.samples.get(base + c).copied().unwrap_or(0.0));
            }
            advanced += 1;
        }
        // Leftover samples that do not fill a whole frame (a host should never ask for those).
        for o in out[frames * self.channels..].iter_mut() {
            *o = silence;
        }
        self.cursor = start + advanced;
        // A buffer of silence (paused, or past the end) says nothing about what is heard: keep the
        // last buffer that carried the timeline, from which the time extrapolates exactly while
        // the device plays on. A seek is always published, so the clock jumps with it.
        if advanced > 0 || seek != NO_SEEK {
            sh.publish(Anchor {
                cursor: start,
                len: advanced,
                wall_ns,
                latency_ns,
                run_start: self.run_start,
            });
        }
        sh.frames_played.fetch_add(frames as u64, Ordering::SeqCst);
        sh.callbacks.fetch_add(1, Ordering::SeqCst);
    }
}

/// Animation time read from the audio stream: the time of the sample being heard now.
pub struct AudioClock {
    shared: Arc<StreamShared>,
    wall: Arc<dyn WallClock>,
    paused_at: Option<f64>,
    looping: bool,
    description: String,
}

impl AudioClock {
    pub fn new(shared: Arc<StreamShared>, wall: Arc<dyn WallClock>, description: String) -> Self {
        AudioClock {
            shared,
            wall,
            paused_at: None,
            looping: false,
            description,
        }
    }

    /// The output latency the host reported for the last buffer, in seconds.
    pub fn latency(&self) -> f64 {
        self.shared.latency()
    }

    fn rate(&self) -> f64 {
        self.shared.rate.max(1) as f64
    }

    /// Unwrapped timeline frame heard now (fractional).
    fn heard_frame(&self) -> f64 {
        let sh = &*self.shared;
        let pending = sh.seek_request.load(Ordering::SeqCst);
        if pending != NO_SEEK {
            return pending as f64;
        }
        if sh.callbacks.load(Ordering::SeqCst) == 0 {
            return 0.0;
        }
        let a = sh.read();
        let since = self.wall.now_ns() as f64 - a.wall_ns as f64 - a.latency_ns as f64;
        let f = a.cursor as f64 + since * 1e-9 * self.rate();
        // Not past what has been written (an underrun stops the sound, so it stops the clock), and
        // not before the frame playback last started from (the previous buffer is still sounding
        // for `latency` after a seek).
        f.min((a.cursor + a.len) as f64).max(a.run_start as f64)
    }
}

impl Clock for AudioClock {
    fn now(&self) -> f64 {
        if let Some(t) = self.paused_at {
            return t;
        }
        wrap_or_clamp(
            self.heard_frame() / self.rate(),
            self.duration(),
            self.looping,
        )
    }

    fn set_paused(&mut self, paused: bool) {
        match (paused, self.paused_at) {
            (true, None) => {
                self.paused_at = Some(self.now());
                self.shared.paused.store(true, Ordering::SeqCst);
            }
            (false, Some(t)) => {
                // Resume the sound exactly where the picture stopped, not where the callback had
                // got to (it runs `latency` ahead of what is heard).
                let frame = (t * self.rate()).round() as u64;
                self.shared.seek_request.store(frame, Ordering::SeqCst);
                self.paused_at = None;
                self.shared.paused.store(false, Ordering::SeqCst);
            }
            _ => {}
        }
    }

    fn is_paused(&self) -> bool {
        self.paused_at.is_some()
    }

    fn seek(&mut self, t: f64) {
        let t = t.clamp(0.0, self.duration());
        if self.paused_at.is_some() {
            self.paused_at = Some(t);
        } else {
            let frame = (t * self.rate()).round() as u64;
            self.shared.seek_request.store(frame, Ordering::SeqCst);
        }
    }

    fn set_looping(&mut self, looping: bool) {
        let t = self.now();
        self.looping = looping;
        self.shared.looping.store(looping, Ordering::SeqCst);
        // Re-anchor at the time shown: the unwrapped cursor would otherwise jump.
        self.seek(t);
    }

    fn is_looping(&self) -> bool {
        self.looping
    }

    fn duration(&self) -> f64 {
        self.shared.total_frames as f64 / self.rate()
    }

    fn describe(&self) -> String {
        self.description.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_host_faster_than_real_time_is_held_to_it() {
        let shared = StreamShared::new(48_000, 48_000 * 10);
        let mut feeder = Feeder::new(shared, vec![0.0; 48_000 * 10].into(), 1);
        let mut out = vec![0.0f32; 480];
        // A real device: one 10 ms buffer every 10 ms, with 40 ms taken at the start.
        for k in 0..4 {
            feeder.fill(&mut out, 0, 0, |x| x);
            assert_eq!(feeder.hold(k), None);
        }
        for k in 1..500u64 {
            feeder.fill(&mut out, k * 10_000_000, 0, |x| x);
            assert_eq!(feeder.hold(k * 10_000_000), None, "buffer {k}");
        }
        // A host that takes 100 buffers (1 s) at once, 5 s in: held for what runs past the bound.
        let now = 5_000_000_000;
        for _ in 0..100 {
            feeder.fill(&mut out, now, 0, |x| x);
        }
        let handed = (4 + 499 + 100) as f64 * 0.01;
        let want = handed - 5.0 - MAX_AHEAD_S;
        let got = feeder
            .hold(now)
            .expect("a host 1 s ahead is held")
            .as_secs_f64();
        assert!((got - want).abs() < 1e-6, "held {got} s, expected {want} s");
    }

    const RATE: u32 = 48_000;
    const VIDEO_FRAME: f64 = 1.0 / 60.0;

    /// A fake output device: its DAC plays timeline frames continuously from `dac_start_ns`; the
    /// host calls back `latency` before each buffer is due, with a latency that varies.
    struct FakeDevice {
        wall: Arc<FakeWall>,
        shared: Arc<StreamShared>,
        feeder: Feeder,
        buffer: usize,
        /// Device frames delivered so far (the DAC plays device frame k at dac_start + k/rate).
        device_frames: u64,
        dac_start_ns: u64,
        /// (device frame, timeline frame or None for silence) of each buffer start, in order.
        log: Vec<(u64, Vec<f32>)>,
        callback_no: u64,
    }

    impl FakeDevice {
        fn new(total_frames: u64) -> Self {
            let wall = Arc::new(FakeWall::default());
            let shared = StreamShared::new(RATE, total_frames);
            // Mono samples whose value is their own frame index: what is heard tells the time.
            let samples: Arc<[f32]> = (0..total_frames).map(|k| k as f32).collect();
            let feeder = Feeder::new(shared.clone(), samples, 1);
            FakeDevice {
                wall,
                shared,
                feeder,
                buffer: 512,
                device_frames: 0,
                dac_start_ns: 50_000_000,
                log: Vec::new(),
                callback_no: 0,
            }
        }

        fn dac_ns(&self, device_frame: u64) -> u64 {
            self.dac_start_ns + device_frame * 1_000_000_000 / RATE as u64
        }

        fn latency_ns(&self) -> u64 {
            // 20–35 ms, changing from buffer to buffer: more than a video frame, so a clock that
            // ignored it would fail.
            20_000_000 + (self.callback_no * 7_919 % 15) * 1_000_000
        }

        fn next_callback_ns(&self) -> u64 {
            self.dac_ns(self.device_frames)
                .saturating_sub(self.latency_ns())
        }

        /// Runs the callback that is due now.
        fn callback(&mut self) {
            let lat = self.latency_ns();
            let at = self.next_callback_ns();
            self.wall.set_ns(at);
            let mut out = vec![-1.0f32; self.buffer];
            self.feeder.fill(&mut out, at, lat, |x| x);
            // Zeros are silence (frame 0 too, which is fine: it is never checked as a time).
            self.log.push((self.device_frames, out));
            self.device_frames += self.buffer as u64;
            self.callback_no += 1;
        }

        /// Advances wall time to `t_ns`, running every callback due before it.
        fn advance_to(&mut self, t_ns: u64) {
            while self.next_callback_ns() <= t_ns {
                self.callback();
            }
            self.wall.set_ns(t_ns);
        }

        /// The sample the DAC is playing at wall time `t_ns` (None before the first buffer).
        fn heard_at(&self, t_ns: u64) -> Option<f32> {
            if t_ns < self.dac_start_ns {
                return None;
            }
            let device_frame =
                ((t_ns - self.dac_start_ns) as u128 * RATE as u128 / 1_000_000_000) as u64;
            let (start, buf) = self.log.iter().rev().find(|(s, _)| *s <= device_frame)?;
            buf.get((device_frame - start) as usize).copied()
        }
    }

    fn clock_for(dev: &FakeDevice) -> AudioClock {
        AudioClock::new(dev.shared.clone(), dev.wall.clone(), "fake".into())
    }

    #[test]
    fn time_shown_when_a_sample_is_heard_is_that_samples_time() {
        let total = 5 * RATE as u64;
        let mut dev = FakeDevice::new(total);
        let clock = clock_for(&dev);
        let mut worst = 0.0f64;
        let mut checked = 0;
        // Query at 60 Hz video frames, offset so queries fall anywhere within buffers.
        for k in 0..280u64 {
            let t_ns = dev.dac_start_ns + 3_000_000 + k * 16_666_667;
            dev.advance_to(t_ns);
            let Some(heard) = dev.heard_at(t_ns) else {
                continue;
            };
            if heard <= 0.0 {
                continue;
            }
            let sample_time = heard as f64 / RATE as f64;
            let err = (clock.now() - sample_time).abs();
            worst = worst.max(err);
            checked += 1;
        }
        assert!(checked > 250, "only {checked} frames checked");
        assert!(
            worst < VIDEO_FRAME,
            "animation time is {worst:.4} s off the sound (more than one frame)"
        );
        // The reconstruction is exact up to rounding to a sample.
        assert!(worst < 2.0 / RATE as f64, "worst error {worst} s");
    }

    #[test]
    fn ignoring_latency_would_be_off_by_more_than_a_frame() {
        // The negative control of the test above: the sample written last is not the one heard.
        let mut dev = FakeDevice::new(2 * RATE as u64);
        let t_ns = dev.dac_start_ns + 500_000_000;
        dev.advance_to(t_ns);
        let written = dev.shared.read().cursor as f64 / RATE as f64;
        let heard = dev.heard_at(t_ns).unwrap() as f64 / RATE as f64;
        assert!(written - heard > VIDEO_FRAME, "{written} vs {heard}");
        assert!((clock_for(&dev).now() - heard).abs() < 2.0 / RATE as f64);
    }

    #[test]
    fn pause_holds_the_picture_and_resume_restarts_the_sound_there() {
        let mut dev = FakeDevice::new(4 * RATE as u64);
        let mut clock = clock_for(&dev);
        let t0 = dev.dac_start_ns + 1_000_000_000;
        dev.advance_to(t0);
        clock.set_paused(true);
        let shown = clock.now();
        dev.advance_to(t0 + 500_000_000);
        assert_eq!(clock.now(), shown);
        // While paused, the callbacks write silence once the in-flight buffers are played.
        assert_eq!(dev.heard_at(t0 + 450_000_000), Some(0.0));
        clock.set_paused(false);
        assert!((clock.now() - shown).abs() < 1e-3, "resume jumped");
        let t1 = t0 + 800_000_000;
        dev.advance_to(t1);
        let heard = dev.heard_at(t1).unwrap() as f64 / RATE as f64;
        assert!((clock.now() - heard).abs() < 2.0 / RATE as f64);
        // The first sound heard after resuming is where the picture stopped.
        let resumed_frame = (shown * RATE as f64).round() as f32;
        let first_after = dev
            .log
            .iter()
            .flat_map(|(_, b)| b.iter())
            .skip(1)
            .skip_while(|&&x| x != 0.0)
            .find(|&&x| x != 0.0)
            .copied()
            .unwrap();
        assert!(
            (first_after - resumed_frame).abs() <= 1.0,
            "{first_after} vs {resumed_frame}"
        );
    }

    #[test]
    fn seek_never_shows_an_earlier_time_and_loop_wraps() {
        let mut dev = FakeDevice::new(2 * RATE as u64);
        let mut clock = clock_for(&dev);
        let t0 = dev.dac_start_ns + 300_000_000;
        dev.advance_to(t0);
        clock.seek(1.5);
        assert_eq!(clock.now(), 1.5);
        let mut last = 1.5;
        for k in 1..20 {
            dev.advance_to(t0 + k * 5_000_000);
            let t = clock.now();
            assert!(t >= last - 1e-9, "went back from {last} to {t}");
            last = t;
        }
        // Without loop the clock stops at the end.
        dev.advance_to(t0 + 1_000_000_000);
        assert_eq!(clock.now(), 2.0);
        clock.set_looping(true);
        clock.seek(1.9);
        dev.advance_to(t0 + 1_300_000_000);
        let t = clock.now();
        assert!(t < 0.5, "loop did not wrap: {t}");
        let heard = dev.heard_at(t0 + 1_300_000_000).unwrap() as f64 / RATE as f64;
        assert!((t - heard).abs() < 2.0 / RATE as f64, "{t} vs {heard}");
    }

    #[test]
    fn monotonic_clock_pauses_seeks_and_loops() {
        let wall = Arc::new(FakeWall::default());
        let mut c = MonotonicClock::new(wall.clone(), 2.0);
        wall.set_ns(500_000_000);
        assert!((c.now() - 0.5).abs() < 1e-9);
        c.set_paused(true);
        wall.set_ns(900_000_000);
        assert!((c.now() - 0.5).abs() < 1e-9);
        c.set_paused(false);
        wall.set_ns(1_000_000_000);
        assert!((c.now() - 0.6).abs() < 1e-9);
        c.seek(1.9);
        wall.set_ns(1_200_000_000);
        assert_eq!(c.now(), 2.0);
        c.set_looping(true);
        c.seek(1.9);
        wall.set_ns(1_400_000_000);
        assert!((c.now() - 0.1).abs() < 1e-9);
    }
}
