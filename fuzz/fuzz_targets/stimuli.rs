#![no_main]
//! Fuzzes the stimuli reader (see ../src/lib.rs, `check_stimuli`).

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    talkinghead_fuzz::check_stimuli(data);
});
