//! The flags that switch the non-articulatory channels (blinks, gaze, head motion), shared by
//! `say`, `play`, `render` and `experiment`.

use talkinghead::channels::ChannelOptions;

/// Blinks, gaze and head motion: on by default in `say` and `play`, off in `render` and
/// `experiment`; `--still` turns all three off.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct ChannelArgs {
    /// Blink (eyelid Face Units) at a talking person's rate, never on a [p b m] closure.
    #[arg(long, overrides_with = "no_blink")]
    pub blink: bool,
    /// No blinks.
    #[arg(long, overrides_with = "blink")]
    pub no_blink: bool,
    /// Move the eyes: fixations on the camera with small saccades, now and then a glance away.
    #[arg(long, overrides_with = "no_gaze")]
    pub gaze: bool,
    /// Eyes fixed straight ahead.
    #[arg(long, overrides_with = "gaze")]
    pub no_gaze: bool,
    /// Small head rotations (a few degrees at most) that follow the speech's loudness.
    #[arg(long, overrides_with = "no_head_motion")]
    pub head_motion: bool,
    /// The head still.
    #[arg(long, overrides_with = "head_motion")]
    pub no_head_motion: bool,
    /// Seed of the blinks, gaze and head motion: the same seed gives the same face.
    #[arg(long)]
    pub seed: Option<u64>,
    /// No blinks, gaze or head motion: only the six articulatory parameters move the face.
    #[arg(long, conflicts_with_all = ["blink", "gaze", "head_motion"])]
    pub still: bool,
}

impl ChannelArgs {
    /// The channels asked for, each `on_by_default` unless a flag says otherwise; the seed is 1
    /// unless given.
    pub fn options(&self, on_by_default: bool) -> ChannelOptions {
        let pick = |on: bool, off: bool| {
            if self.still || off {
                false
            } else {
                on || on_by_default
            }
        };
        ChannelOptions {
            blink: pick(self.blink, self.no_blink),
            gaze: pick(self.gaze, self.no_gaze),
            head_motion: pick(self.head_motion, self.no_head_motion),
            seed: self.seed.unwrap_or(1),
        }
    }
}
