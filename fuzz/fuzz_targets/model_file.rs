//! The model-file parser on any text.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mmnarx::model_file::parse;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = parse(text);
    }
});
