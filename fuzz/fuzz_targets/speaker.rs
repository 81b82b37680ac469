#![no_main]
//! Fuzzes the speaker reader (see ../src/lib.rs, `check_speaker`).

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    talkinghead_fuzz::check_speaker(data);
});
