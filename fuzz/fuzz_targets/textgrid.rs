#![no_main]
//! Fuzzes the textgrid reader (see ../src/lib.rs).

use libfuzzer_sys::fuzz_target;
use talkinghead_fuzz::script::ScriptFormat;

fuzz_target!(|data: &[u8]| {
    talkinghead_fuzz::check(ScriptFormat::TextGrid, data);
});
