#![no_main]
//! Fuzzes the session reader (see ../src/lib.rs, `check_session`).

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    talkinghead_fuzz::check_session(data);
});
