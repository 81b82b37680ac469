//! The player: a window with sound, where the sound card's clock drives the animation, and
//! text-to-audiovisual speech through espeak-ng.
//!
//! - [`clock`]: the clock trait, the audio clock (frames played, corrected by output latency) and
//!   a monotonic fallback;
//! - [`audio`]: WAV loading, resampling to the device, cpal playback;
//! - [`espeak`] (feature `espeak`): libespeak-ng synthesis with timed phonemes, mapped to SAMPA.

pub mod audio;
pub mod clock;
#[cfg(feature = "espeak")]
pub mod espeak;
pub mod offscreen;
pub mod track;
pub mod window;
