#![no_main]
//! Fuzzes the trajectory csv reader (see ../src/lib.rs, `check_trajectory_csv`).

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    talkinghead_fuzz::check_trajectory_csv(data);
});
