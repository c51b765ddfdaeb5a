//! The plant protocol's parsers on any bytes: the first line as a plant's header and the others
//! as its measurement lines (controller side), and the whole input as the control lines a
//! served plant reads (plant side).
#![no_main]

use libfuzzer_sys::fuzz_target;
use mmnarx::plants::protocol::{parse_header, parse_measurements, serve};

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let mut lines = text.split('\n');
    if let Some(Ok(names)) = lines.next().map(parse_header) {
        let mut out = vec![0.0; names.len()];
        for (step, line) in lines.enumerate() {
            let _ = parse_measurements(line, &mut out, step);
        }
    }
    if let Ok(mut plant) = mmnarx::plants::builtin("tanks", 1) {
        let _ = serve(plant.as_mut(), data, std::io::sink());
    }
});
