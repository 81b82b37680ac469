#![no_main]
//! Fuzzes the fap reader (see ../src/lib.rs, `check_fap`).

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    talkinghead_fuzz::check_fap(data);
});
