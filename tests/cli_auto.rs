//! `mmnarx fit --auto`: the leaderboard, the model it writes (the chosen setting's own fit), and
//! its refusals.

mod common;

use common::cli::{fails_with, fails_with_all, fit, json_ok, tmp, write};

const TANKS: &str = "tests/data/cascaded_tanks/train.csv";

/// Runs `--auto` on `data` and `fit` with the leaderboard's shared range and the chosen
/// setting's flags; both model files must be the same bytes. Returns the leaderboard.
fn auto_equals_fit_with_its_flags(data: &str, name: &str) -> serde_json::Value {
    let data = std::path::Path::new(data);
    let auto_model = tmp(&format!("auto_{name}.json"));
    let out = fit(data, &auto_model, &["--auto", "--json"]);
    let board = json_ok(&out)["auto"].clone();
    let settings = board["settings"].as_array().unwrap();
    let chosen = board["chosen"].as_u64().unwrap() as usize;
    let best = settings
        .iter()
        .filter_map(|s| s["cv_J"].as_f64())
        .fold(f64::INFINITY, f64::min);
    let chosen_j = settings[chosen]["cv_J"].as_f64().unwrap();
    assert!(chosen_j <= best * 1.01, "{chosen_j} vs best {best}");
    let flags = format!(
        "{} {}",
        board["range"].as_str().unwrap(),
        board["flags"].as_str().unwrap()
    );
    let by_hand = tmp(&format!("auto_{name}_by_hand.json"));
    let words: Vec<&str> = flags.split_whitespace().collect();
    assert!(fit(data, &by_hand, &words).status.success(), "{flags}");
    assert_eq!(
        std::fs::read(&auto_model).unwrap(),
        std::fs::read(&by_hand).unwrap(),
        "{flags}"
    );
    board
}

/// The model `--auto` writes is the one `fit` writes when given the chosen setting's flags.
#[test]
fn auto_writes_what_fit_writes_with_the_chosen_flags() {
    let board = auto_equals_fit_with_its_flags(TANKS, "tanks");
    assert_eq!(board["blocks"], 5);
    let settings = board["settings"].as_array().unwrap();
    // stage 1: 6 settings (no inputs), then greedy, the control's powers, wider orders (the
    // best ARX model's p = 4 is the top of the range) and output error
    let stages: Vec<&str> = settings
        .iter()
        .map(|s| s["stage"].as_str().unwrap())
        .collect();
    assert_eq!(
        stages[6..],
        ["greedy", "control powers", "wider orders", "output error"]
    );
    assert_eq!(
        settings[8]["flags"],
        "--n 1..8 --p 0..8 --nk 3 --smax 1 --intercept --least-squares"
    );
}

/// A winner of the wider-orders stage reading the control's copy: its own orders after the
/// shared range (the later flag wins) and `u@1` among the inputs give `fit` the same model.
#[test]
fn a_winner_with_its_own_orders_and_the_control_copy_is_reproduced_by_its_flags() {
    let board = auto_equals_fit_with_its_flags("tests/data/heat_exchanger/train.csv", "heat");
    let flags = board["flags"].as_str().unwrap();
    assert!(flags.starts_with("--n 1..8 --p 0..8 --nk "), "{flags}");
    assert!(flags.contains("--inputs y,u@1"), "{flags}");
}

/// The report names the chosen command in full; run as printed by a shell (in a directory
/// whose name needs quoting), it writes the same model file.
#[test]
fn the_text_report_shows_every_setting_and_the_chosen_command() {
    let dir = tmp("auto text dir");
    std::fs::create_dir_all(&dir).unwrap();
    let model = dir.join("auto's model.json");
    let out = fit(std::path::Path::new(TANKS), &model, &["--auto"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("settings search: "), "{text}");
    assert_eq!(text.matches("← chosen").count(), 1, "{text}");
    assert!(text.contains("model written to"));
    let line = text
        .lines()
        .find_map(|l| l.strip_prefix("chosen: "))
        .and_then(|l| l.strip_suffix("; fitted on the whole record:"))
        .unwrap_or_else(|| panic!("no chosen line: {text}"));
    let prefix = format!("mmnarx fit --data {TANKS} --y y --u u --n 1..4 --p 0..4 --nk 0..3");
    assert!(line.starts_with(&prefix), "{line}");
    let auto_model = std::fs::read(&model).unwrap();
    std::fs::remove_file(&model).unwrap();
    let command = line.replacen("mmnarx", &format!("'{}'", env!("CARGO_BIN_EXE_mmnarx")), 1);
    let by_shell = std::process::Command::new("sh")
        .arg("-c")
        .arg(&command)
        .output()
        .unwrap();
    assert!(by_shell.status.success(), "{command}: {by_shell:?}");
    assert_eq!(std::fs::read(&model).unwrap(), auto_model, "{command}");
}

#[test]
fn flags_that_auto_chooses_are_refused_with_it() {
    let data = std::path::Path::new(TANKS);
    for flag in [
        &["--smax", "3"][..],
        &["--intercept"],
        &["--output-error"],
        &["--search", "greedy"],
        &["--validation-fraction", "0.2"],
        &["--local", "hard"],
    ] {
        let mut args = vec!["--auto"];
        args.extend_from_slice(flag);
        let out = fit(data, &tmp("auto_conflict.json"), &args);
        fails_with_all(&out, &["--auto", "cannot be used with", flag[0]]);
    }
    fails_with(
        &fit(data, &tmp("auto_budget.json"), &["--budget", "10"]),
        "--auto",
    );
}

#[test]
fn a_budget_too_small_says_how_long_the_first_setting_took() {
    let model = tmp("auto_small_budget.json");
    let out = fit(
        std::path::Path::new(TANKS),
        &model,
        &["--auto", "--budget", "1e-9"],
    );
    fails_with_all(&out, &["budget of", "too small", "the first setting took"]);
    assert!(!model.exists());
    for bad in ["0", "-1", "nan", "inf"] {
        let out = fit(
            std::path::Path::new(TANKS),
            &model,
            &["--auto", "--budget", bad],
        );
        fails_with(&out, "--budget");
    }
}

#[test]
fn a_record_too_short_names_the_rows_it_needs() {
    let mut text = String::from("u,y\n");
    let mut y = 0.0;
    for k in 0..400 {
        let u = ((k * 7919 % 17) as f64 - 8.0) / 8.0;
        text.push_str(&format!("{u},{y}\n"));
        y = 0.7 * y + 0.5 * u;
    }
    let data = write("auto_short.csv", &text);
    let out = fit(&data, &tmp("auto_short.json"), &["--auto"]);
    fails_with_all(&out, &["400 rows are too few", "needs 612 rows"]);
    // a narrower range reads back fewer rows (the orders given: no wider stage; the copy u@1
    // one row more), but 400 rows never hold 3 blocks of 200
    let out = fit(
        &data,
        &tmp("auto_short2.json"),
        &["--auto", "--n", "1", "--p", "0", "--nk", "1"],
    );
    fails_with(&out, "needs 602 rows");
}
