#![no_main]
//! Fuzzes the C3D reader (see ../src/lib.rs).

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    talkinghead_fuzz::check_c3d(data);
});
