//! Data in absurd units: a column so large or so small that the least-squares sums of some
//! regressor leave the range of doubles is refused up front, naming the column, its magnitude
//! and the regressor, instead of being reported as collinear; data scaled by powers of two
//! within the range fit exactly as the unscaled data.

mod common;

use common::cli::{fails_with_all, json_ok, run, tmp, write};

/// `y(k) = 0.7 y(k-1) + 0.5 u(k-1)` plus a little noise, `u` scaled by `su`, `y` by `sy`, and a
/// third column `x = 3 u` scaled by `sx`.
fn csv(name: &str, su: f64, sy: f64, sx: f64) -> String {
    let mut text = String::from("u,y,x\n");
    let mut y = 0.0;
    for k in 0..300 {
        let u = ((k * 7919 % 17) as f64 - 8.0) / 8.0;
        let noise = 1e-3 * ((k * 104_729 % 13) as f64 - 6.0) / 6.0;
        text.push_str(&format!(
            "{},{},{}\n",
            u * su,
            (y + noise) * sy,
            3.0 * u * sx
        ));
        y = 0.7 * y + 0.5 * u;
    }
    write(name, &text).to_str().unwrap().to_owned()
}

fn fit(data: &str, model: &str, extra: &[&str]) -> std::process::Output {
    let base = [
        "fit", "--data", data, "--y", "y", "--u", "u", "--out", model,
    ];
    run(&[&base[..], extra].concat())
}

#[test]
fn huge_and_tiny_columns_are_named_not_called_collinear() {
    let model = tmp("magnitudes.json");
    let m = model.to_str().unwrap();
    for (scale, what, shown) in [(1e160, "overflow", "e159"), (1e-200, "underflow", "e-201")] {
        let data = csv(&format!("magnitudes-{what}.csv"), scale, scale, 1.0);
        let out = fit(&data, m, &[]);
        fails_with_all(&out, &["column 'y'", shown, what, "rescale the column"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!err.contains("collinear"), "{err}");
        assert!(!model.exists());
        // the multiple-model fit is refused the same way
        let out = fit(&data, m, &["--schedule", "u", "--zones", "auto:2"]);
        fails_with_all(&out, &["column 'y'", what]);
    }
    // only the input huge: the input is named
    let data = csv("magnitudes-input.csv", 1e160, 1.0, 1.0);
    fails_with_all(&fit(&data, m, &[]), &["column 'u'", "regressor u(k-1)"]);
}

/// Each column alone fits, but a product term of degree 2 squared passes the range: the rule is
/// per regressor, and the regressor is named.
#[test]
fn a_product_term_out_of_range_is_named() {
    let data = csv("magnitudes-product.csv", 1.0, 1.0, 1e80);
    let model = tmp("magnitudes-product.json");
    let m = model.to_str().unwrap();
    let degree_two = ["--inputs", "x", "--n", "1", "--p", "0", "--smax", "2"];
    fails_with_all(
        &fit(&data, m, &degree_two),
        &["column 'x'", "regressor x(k-1)^2"],
    );
    let degree_one = [
        "--inputs", "x", "--n", "1", "--p", "0", "--smax", "1", "--json",
    ];
    assert!(fit(&data, m, &degree_one).status.success());
}

/// Scaled by 2^±300 (about 1e±90: large, but within range) every column is exact in binary, and
/// so is the fit: θ bit for bit, J scaled by the same power.
#[test]
fn power_of_two_scales_within_range_fit_exactly() {
    let one = ["--n", "1", "--p", "0", "--json"];
    let model = tmp("magnitudes-scaled.json");
    let m = model.to_str().unwrap();
    let base = json_ok(&fit(&csv("magnitudes-1.csv", 1.0, 1.0, 1.0), m, &one));
    for scale in [2f64.powi(300), 2f64.powi(-300)] {
        let data = csv(&format!("magnitudes-{scale:e}.csv"), scale, scale, scale);
        let v = json_ok(&fit(&data, m, &one));
        assert_eq!(v["theta"], base["theta"], "{scale:e}");
        assert_eq!(
            v["J"].as_f64().unwrap(),
            base["J"].as_f64().unwrap() * scale
        );
    }
}
