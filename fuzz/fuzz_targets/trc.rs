#![no_main]
//! Fuzzes the trc reader (see ../src/lib.rs, `check_trc`).

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    talkinghead_fuzz::check_trc(data);
});
