//! A [`FrameSource`] whose failures are errors, never panics: the GPU renderer stops the thread
//! when its device is lost (wgpu reports a lost device, or a validation error, by panicking in
//! the call that meets it), and a batch must instead record the stimulus as failed, keep what it
//! finished, and go on with a new renderer. [`Guarded`] catches such a panic, turns it into
//! [`ExperimentError::Render`] with its message, and refuses every later call (the renderer's
//! state is unknown after it), so the batch drops it. While a guarded call runs, the panic's
//! message is kept for the error rather than printed.

use std::cell::RefCell;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::Once;

use image::RgbaImage;

use super::{ExperimentError, FrameSource};
use crate::channels::{ChannelOptions, Pose};
use crate::params::Params;

thread_local! {
    /// `Some` while this thread runs a guarded call: the message of a panic in it.
    static CAUGHT: RefCell<Option<String>> = const { RefCell::new(None) };
}

/// Installs (once) a panic hook that keeps quiet about panics inside guarded calls and hands
/// every other panic to the hook that was there before.
fn install_hook() {
    static HOOK: Once = Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            let guarded = CAUGHT.with(|c| {
                let mut c = c.borrow_mut();
                match c.as_mut() {
                    Some(slot) => {
                        let msg = info
                            .payload()
                            .downcast_ref::<&str>()
                            .map(|s| s.to_string())
                            .or_else(|| info.payload().downcast_ref::<String>().cloned())
                            .unwrap_or_else(|| "a panic without a message".into());
                        *slot = match info.location() {
                            Some(l) => format!("{msg} (at {}:{})", l.file(), l.line()),
                            None => msg,
                        };
                        true
                    }
                    None => false,
                }
            });
            if !guarded {
                previous(info);
            }
        }));
    });
}

/// Runs `f`, turning a panic in it into [`ExperimentError::Render`].
pub(crate) fn guarded<T>(
    f: impl FnOnce() -> Result<T, ExperimentError>,
) -> Result<T, ExperimentError> {
    install_hook();
    let outer = CAUGHT.with(|c| c.borrow_mut().replace(String::new()));
    let r = catch_unwind(AssertUnwindSafe(f));
    let msg = CAUGHT.with(|c| std::mem::replace(&mut *c.borrow_mut(), outer));
    match r {
        Ok(v) => v,
        Err(_) => Err(ExperimentError::Render(format!(
            "the renderer failed (a lost or failing GPU device): {}",
            msg.unwrap_or_default()
        ))),
    }
}

/// A frame source whose panics become errors; after one, it refuses all calls.
pub struct Guarded<S> {
    inner: S,
    failed: bool,
}

impl<S: FrameSource> Guarded<S> {
    pub fn new(inner: S) -> Guarded<S> {
        Guarded {
            inner,
            failed: false,
        }
    }

    /// The wrapped source.
    pub fn inner(&mut self) -> &mut S {
        &mut self.inner
    }

    fn run<T>(
        &mut self,
        f: impl FnOnce(&mut S) -> Result<T, ExperimentError>,
    ) -> Result<T, ExperimentError> {
        if self.failed {
            return Err(ExperimentError::Render(
                "the renderer failed earlier and is not used again".into(),
            ));
        }
        let inner = &mut self.inner;
        let r = guarded(|| f(inner));
        if matches!(r, Err(ExperimentError::Render(_))) {
            self.failed = true;
        }
        r
    }
}

impl<S: FrameSource> FrameSource for Guarded<S> {
    fn size(&self) -> (u32, u32) {
        self.inner.size()
    }

    fn frame(&mut self, params: &Params) -> Result<RgbaImage, ExperimentError> {
        self.run(|s| s.frame(params))
    }

    fn feature_points(&mut self, params: &Params) -> Option<Vec<(String, [f32; 2])>> {
        self.run(|s| Ok(s.feature_points(params))).ok().flatten()
    }

    fn check_channels(&self, options: &ChannelOptions) -> Result<(), ExperimentError> {
        self.inner.check_channels(options)
    }

    fn frame_posed(&mut self, params: &Params, pose: &Pose) -> Result<RgbaImage, ExperimentError> {
        self.run(|s| s.frame_posed(params, pose))
    }

    fn frames(
        &mut self,
        frames: &mut dyn Iterator<Item = (Params, Pose)>,
        sink: &mut dyn FnMut(RgbaImage) -> Result<(), ExperimentError>,
    ) -> Result<(), ExperimentError> {
        self.run(|s| s.frames(frames, sink))
    }

    fn stage_times(&self) -> Option<crate::render::StageTimes> {
        if self.failed {
            return None;
        }
        self.inner.stage_times()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Draws `good` frames, then panics as wgpu does when the device is lost.
    struct Dies {
        good: usize,
    }

    impl FrameSource for Dies {
        fn size(&self) -> (u32, u32) {
            (2, 2)
        }
        fn frame(&mut self, _: &Params) -> Result<RgbaImage, ExperimentError> {
            if self.good == 0 {
                panic!("the GPU device was lost while waiting for a readback");
            }
            self.good -= 1;
            Ok(RgbaImage::new(2, 2))
        }
    }

    #[test]
    fn a_panic_becomes_an_error_and_the_source_is_retired() {
        let mut g = Guarded::new(Dies { good: 2 });
        let p = crate::params::NEUTRAL;
        assert!(g.frame(&p).is_ok());
        let mut n = 0;
        let r = g.frames(
            &mut std::iter::repeat_n((p, Pose::default()), 5),
            &mut |_| {
                n += 1;
                Ok(())
            },
        );
        assert_eq!(n, 1);
        let e = r.unwrap_err().to_string();
        assert!(e.contains("device was lost"), "{e}");
        assert!(e.contains("guard.rs"), "{e}");
        let again = g.frame(&p).unwrap_err().to_string();
        assert!(again.contains("failed earlier"), "{again}");
        // Outside a guarded call, panics are panics.
        assert!(catch_unwind(|| Dies { good: 0 }.frame(&p)).is_err());
    }
}
