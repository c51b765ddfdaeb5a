//! The CSV loader on any bytes: every column, and two named ones (a file may carry others).
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use mmnarx::identify::data::Dataset;

fuzz_target!(|data: &[u8]| {
    let path = Path::new("fuzz.csv");
    let _ = Dataset::from_csv_reader(data, path, None);
    let _ = Dataset::from_csv_reader(data, path, Some(&["u", "y"]));
});
