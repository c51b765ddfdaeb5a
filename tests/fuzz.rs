//! Fuzz tests of the three entry points that read what a user or a process feeds in: the CSV
//! loader, the model-file parser and the plant protocol's line parsers. Inputs are the seed
//! corpora of `fuzz/` (the repo's data, a model file, plant transcripts) mutated at random, or
//! random bytes; whatever they are, the entry point returns a value or a one-line error, never
//! panics. Bounded to a few seconds (`cargo +nightly fuzz run TARGET` in `fuzz/` runs the same
//! targets under libFuzzer for longer).

use std::path::Path;

use mmnarx::identify::data::Dataset;
use mmnarx::model_file;
use mmnarx::plants::protocol::{parse_header, parse_measurements, serve};
use proptest::prelude::*;

const CSV_SEEDS: [&[u8]; 4] = [
    include_bytes!("../fuzz/corpus/csv_loader/tanks-train.csv"),
    include_bytes!("../fuzz/corpus/csv_loader/tanks-crlf.csv"),
    include_bytes!("../fuzz/corpus/csv_loader/tank-reference.csv"),
    include_bytes!("../fuzz/corpus/csv_loader/quoted.csv"),
];
const MODEL_SEEDS: [&[u8]; 2] = [
    include_bytes!("../fuzz/corpus/model_file/tanks-single.json"),
    include_bytes!("../fuzz/corpus/model_file/tanks-multiple.json"),
];
const PROTOCOL_SEEDS: [&[u8]; 3] = [
    include_bytes!("../fuzz/corpus/protocol_line/engine.txt"),
    include_bytes!("../fuzz/corpus/protocol_line/tanks.txt"),
    include_bytes!("../fuzz/corpus/protocol_line/nan.txt"),
];

/// Bytes that change how a line is read: separators, line ends, quotes, signs, exponents,
/// words for non-finite numbers, a byte that is not UTF-8.
const TOKENS: [&[u8]; 16] = [
    b",", b"\n", b"\r", b"\r\n", b"\"", b"-", b"e", b"e999", b"inf", b"NaN", b"\xff", b" ", b"0",
    b"1e-320", b"@", b"{}",
];

/// One edit of a seed: overwrite a byte, insert a token, or cut a range, at a position given as
/// a fraction of the length.
#[derive(Debug, Clone)]
enum Edit {
    Set(f64, u8),
    Insert(f64, usize),
    Cut(f64, usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (0.0..1.0, any::<u8>()).prop_map(|(at, b)| Edit::Set(at, b)),
        (0.0..1.0, 0..TOKENS.len()).prop_map(|(at, t)| Edit::Insert(at, t)),
        (0.0..1.0, 1usize..200).prop_map(|(at, n)| Edit::Cut(at, n)),
    ]
}

/// A seed with up to 7 edits applied (three cases in four), or random bytes.
fn input(seeds: &'static [&'static [u8]]) -> impl Strategy<Value = Vec<u8>> {
    prop_oneof![
        3 => (0..seeds.len(), prop::collection::vec(edit(), 1..8)).prop_map(move |(s, edits)| {
            let mut bytes = seeds[s].to_vec();
            for e in edits {
                let at = |f: f64, len: usize| ((f * len as f64) as usize).min(len);
                match e {
                    Edit::Set(f, b) => {
                        let i = at(f, bytes.len());
                        if let Some(slot) = bytes.get_mut(i) {
                            *slot = b;
                        }
                    }
                    Edit::Insert(f, t) => {
                        let i = at(f, bytes.len());
                        bytes.splice(i..i, TOKENS[t].iter().copied());
                    }
                    Edit::Cut(f, n) => {
                        let i = at(f, bytes.len());
                        bytes.drain(i..(i + n).min(bytes.len()));
                    }
                }
            }
            bytes
        }),
        1 => prop::collection::vec(any::<u8>(), 0..400),
    ]
}

/// An error message fit for one stderr line.
fn one_line(message: &str) -> Result<(), TestCaseError> {
    prop_assert!(!message.contains('\n'), "{message:?}");
    prop_assert!(message.len() < 1000, "{} bytes: {message}", message.len());
    Ok(())
}

proptest! {
    // a failure prints its minimal input; an integration test has no lib.rs to persist it beside
    #![proptest_config(ProptestConfig {
        cases: 2000,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn csv_loader_never_panics(bytes in input(&CSV_SEEDS)) {
        for columns in [None, Some(&["u", "y"][..])] {
            match Dataset::from_csv_reader(&bytes[..], Path::new("fuzz.csv"), columns) {
                Ok(d) => {
                    prop_assert!(!d.is_empty());
                    for name in d.names() {
                        let column = d.column(name).unwrap();
                        prop_assert_eq!(column.len(), d.len());
                        prop_assert!(column.iter().all(|v| v.is_finite()));
                    }
                }
                Err(e) => one_line(&e.to_string())?,
            }
        }
    }

    #[test]
    fn model_file_parser_never_panics(bytes in input(&MODEL_SEEDS)) {
        let text = String::from_utf8_lossy(&bytes);
        match model_file::parse(&text) {
            Ok(body) => prop_assert!(body.validate().is_ok()),
            Err(e) => one_line(&e.to_string())?,
        }
    }

    #[test]
    fn protocol_parsers_never_panic(bytes in input(&PROTOCOL_SEEDS)) {
        let text = String::from_utf8_lossy(&bytes);
        let mut lines = text.split('\n');
        match lines.next().map(parse_header) {
            Some(Ok(names)) => {
                let mut out = vec![0.0; names.len()];
                for (step, line) in lines.enumerate() {
                    if let Err(e) = parse_measurements(line, &mut out, step) {
                        one_line(&e.to_string())?;
                    }
                }
            }
            Some(Err(e)) => one_line(&e.to_string())?,
            None => {}
        }
        let mut plant = mmnarx::plants::builtin("tanks", 1).unwrap();
        let mut answers = Vec::new();
        let served = serve(plant.as_mut(), &bytes[..], &mut answers);
        let answered = answers.iter().filter(|&&b| b == b'\n').count();
        match served {
            // the header, k = 0, one line per control
            Ok(()) => prop_assert_eq!(answered, 2 + bytes.split_inclusive(|&b| b == b'\n').count()),
            Err(e) => one_line(&e.to_string())?,
        }
    }
}

/// Names serde quotes from a model file (a signal's role, the format, the writing version) keep
/// the message one line, whatever they hold: the fuzz test's first finding, fixed.
#[test]
fn names_quoted_from_a_model_file_stay_on_one_line() {
    let good = String::from_utf8_lossy(MODEL_SEEDS[0]).into_owned();
    for (from, to) in [
        ("\"role\": \"control\"", "\"role\": \"c\\ntrol\""),
        ("\"format\": \"mmnarx-model\"", "\"format\": \"mm\\nnarx\""),
    ] {
        assert!(good.contains(from), "{from}");
        let bad = good.replacen(from, to, 1);
        let e = model_file::parse(&bad).unwrap_err().to_string();
        assert!(!e.contains('\n') && e.contains("\\n"), "{e:?}");
    }
}
