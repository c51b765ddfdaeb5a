//! The exported C step (`mmnarx export c`, compiled by gcc -O2 into a shared library and called
//! through its C ABI) for the 5 local models of `benches/control.rs`: y, u, x1, x2, 17–20
//! regressors each, 20 in the union, re-weighting (α 2500, M 5), K = 10 Newton iterations,
//! mixing and hierarchical, nk 1 and 3, with the reference preview. Also prints the `size` of the
//! compiled object (`gcc -std=c99 -O2 -c mmnarx_controller.c`).
//!
//! The measurements replay a closed loop of the model plant under the exported controller itself
//! (x1 sweeping all five zones), so every step sees changing weights.

#[path = "../tests/common/mod.rs"]
mod common;

use std::ffi::{CString, c_int, c_void};
use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::process::Command;

use criterion::{Criterion, criterion_group, criterion_main};
use mmnarx::control::anti_windup::Bounds;
use mmnarx::control::controller::{Settings, Weighting};
use mmnarx::export::{ControllerSpec, c};
use mmnarx::plants::Plant;
use mmnarx::plants::model_plant::ModelPlant;

const N: usize = 1000;

type Init = unsafe extern "C" fn(*mut c_void);
type Step = unsafe extern "C" fn(*mut c_void, *const f64, *const f64, c_int) -> f64;
type Size = unsafe extern "C" fn() -> usize;

/// The exported controller loaded from its shared library, with a state of its own.
struct CController {
    init: Init,
    step: Step,
    state: Vec<u64>,
}

impl CController {
    fn reset(&mut self) {
        // SAFETY: the state holds sizeof(mmnarx_state) bytes, 8-aligned
        unsafe { (self.init)(self.state.as_mut_ptr().cast()) }
    }

    fn step(&mut self, measurements: &[f64; 3], reference: &[f64]) -> f64 {
        let n = c_int::try_from(reference.len()).unwrap();
        // SAFETY: three measurements as the export reads, n reference values
        unsafe {
            (self.step)(
                self.state.as_mut_ptr().cast(),
                measurements.as_ptr(),
                reference.as_ptr(),
                n,
            )
        }
    }
}

fn gcc(args: &[&str], dir: &Path) {
    let out = Command::new("gcc")
        .args(args)
        .current_dir(dir)
        .output()
        .expect("gcc could not be run: the C step bench needs gcc");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Exports the five-mode controller into a fresh directory and builds it: the object (whose
/// `size` is printed) and a shared library with `sizeof(mmnarx_state)`.
fn build(weighting: Weighting, nk: usize) -> CController {
    let (models, partition) = common::five_modes(nk);
    let settings = Settings {
        weighting,
        steps: 10,
        adapt: Some((2500.0, 5)),
        ..Settings::new(Bounds::new(-1.0, 1.0).unwrap())
    };
    let spec = ControllerSpec {
        models: &models,
        partition: Some(&partition),
        settings: &settings,
    };
    let dir: PathBuf = std::env::temp_dir().join(format!(
        "mmnarx-bench-export-{}-{weighting:?}-{nk}",
        std::process::id()
    ));
    c::generate(&spec).unwrap().write(&dir).unwrap();
    std::fs::write(
        dir.join("size.c"),
        "#include \"mmnarx_controller.h\"\n#include <stddef.h>\nsize_t mmnarx_state_size(void) { return sizeof(mmnarx_state); }\n",
    )
    .unwrap();
    gcc(
        &[
            "-std=c99",
            "-O2",
            "-c",
            c::SOURCE,
            "-o",
            "mmnarx_controller.o",
        ],
        &dir,
    );
    let size = Command::new("size")
        .arg("mmnarx_controller.o")
        .current_dir(&dir)
        .output();
    if let Ok(size) = size {
        eprintln!(
            "size of mmnarx_controller.o ({weighting:?}, nk {nk}, gcc -O2):\n{}",
            String::from_utf8_lossy(&size.stdout)
        );
    }
    gcc(
        &[
            "-std=c99",
            "-O2",
            "-shared",
            "-fPIC",
            "-o",
            "libmmnarx.so",
            c::SOURCE,
            "size.c",
            "-lm",
        ],
        &dir,
    );
    let lib = CString::new(dir.join("libmmnarx.so").to_str().unwrap()).unwrap();
    // SAFETY: a library built just now from the export, its symbols of the declared types
    unsafe {
        let handle = libc::dlopen(lib.as_ptr(), libc::RTLD_NOW);
        assert!(!handle.is_null(), "dlopen failed");
        let sym = |name: &str| {
            let name = CString::new(name).unwrap();
            let p = libc::dlsym(handle, name.as_ptr());
            assert!(!p.is_null(), "no symbol {name:?}");
            p
        };
        let init: Init = std::mem::transmute(sym("mmnarx_init"));
        let step: Step = std::mem::transmute(sym("mmnarx_step_preview"));
        let size: Size = std::mem::transmute(sym("mmnarx_state_size"));
        eprintln!("sizeof(mmnarx_state) = {} bytes", size());
        let mut ctl = CController {
            init,
            step,
            state: vec![0; size().div_ceil(8)],
        };
        ctl.reset();
        // the library stays mapped without its files
        let _ = std::fs::remove_dir_all(&dir);
        ctl
    }
}

/// Measurements and reference of the model plant's closed loop under `ctl`.
fn recording(ctl: &mut CController, nk: usize) -> (Vec<[f64; 3]>, Vec<f64>) {
    let (models, _) = common::five_modes(nk);
    let x1: Vec<f64> = (0..N)
        .map(|k| (2.0 * std::f64::consts::PI * k as f64 / 250.0).sin())
        .collect();
    let x2: Vec<f64> = (0..N).map(|k| 0.3 * (0.07 * k as f64).cos()).collect();
    let mut plant = ModelPlant::new(models[2].clone(), vec![x1, x2], 0.0, 0.0).unwrap();
    let reference: Vec<f64> = (0..N + nk + 1)
        .map(|k| [0.5, -0.5, 1.5, 0.0][(k / 60) % 4])
        .collect();
    let mut meas = [0.0; 3];
    plant.initial(&mut meas).unwrap();
    let mut out = Vec::with_capacity(N);
    for k in 0..N {
        out.push(meas);
        let u = ctl.step(&meas, &reference[k..]);
        if k + 1 < N {
            plant.step(u, &mut meas).unwrap();
        }
    }
    ctl.reset();
    (out, reference)
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("c_step_5_modes");
    for nk in [1, 3] {
        for (name, weighting) in [
            ("mixing", Weighting::Mixing),
            ("hierarchical", Weighting::Hierarchical),
        ] {
            let mut ctl = build(weighting, nk);
            let (meas, reference) = recording(&mut ctl, nk);
            let mut k = 0;
            group.bench_function(format!("{name}/newton/nk{nk}"), |b| {
                b.iter(|| {
                    let u = ctl.step(black_box(&meas[k]), &reference[k..]);
                    k = (k + 1) % N;
                    black_box(u)
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
