#![no_main]
//! Fuzzes the pho reader (see ../src/lib.rs).

use libfuzzer_sys::fuzz_target;
use talkinghead_fuzz::script::ScriptFormat;

fuzz_target!(|data: &[u8]| {
    talkinghead_fuzz::check(ScriptFormat::Pho, data);
});
