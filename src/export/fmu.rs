//! An FMI 2.0 co-simulation FMU of the controller: `modelDescription.xml`, the C export and the
//! FMI interface (`fmu.c` with its own declarations of the FMI 2.0 types and functions,
//! `fmi2.h`) under `sources/`, and `binaries/linux64/mmnarx_controller.so` built from them with
//! the system C compiler at export time.
//!
//! Variables: the measurements (inputs, named as in the model, in the C export's order), `r`
//! (input, the reference at k), `r_ahead_1 … r_ahead_P` (inputs, the reference 1 … P samples
//! ahead, `P` = [`CSource::preview`]), the control (output, named as in the model), and the
//! Integer parameter `preview` in `[0, P]`: how many `r_ahead_j` inputs the step reads (0, the
//! default: the reference is held ahead). Each `fmi2DoStep` is one controller sample: it
//! computes the control from the inputs set before it, which the output holds after it.

use std::io::Write as _;
use std::path::Path;

use super::c::{self, CSource};
use super::{ControllerSpec, ExportError, compile_shared, zip};

/// The FMU's model identifier: the name of its binary.
pub const MODEL_IDENTIFIER: &str = "mmnarx_controller";

const WRAPPER: &str = include_str!("fmu.c");
const FMI2_HEADER: &str = include_str!("fmi2.h");

/// What [`build`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct Fmu {
    /// The C export inside it.
    pub source: CSource,
    /// The FMU's GUID (a hash of its sources).
    pub guid: String,
    /// Its input variables, in value-reference order (then the output, then `preview`).
    pub inputs: Vec<String>,
}

/// `&`, `<`, `>`, `"` and `'` escaped for an XML attribute.
fn xml(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace('\'', "&apos;")
}

/// A GUID from two FNV-1a hashes of `text`: the same sources give the same GUID.
fn guid(text: &str) -> String {
    let fnv = |seed: u64| {
        text.bytes().fold(seed, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
        })
    };
    let (a, b) = (fnv(0xcbf2_9ce4_8422_2325), fnv(0x8422_2325_cbf2_9ce4));
    format!(
        "{{{:08x}-{:04x}-{:04x}-{:04x}-{:012x}}}",
        a >> 32,
        (a >> 16) & 0xffff,
        a & 0xffff,
        b >> 48,
        b & 0xffff_ffff_ffff
    )
}

/// The input variables: measurements, `r`, `r_ahead_1 … r_ahead_P`; refused when two names
/// (or one of them and the control) coincide.
fn inputs(source: &CSource) -> Result<Vec<String>, ExportError> {
    let mut names = source.measurements.clone();
    names.push("r".into());
    names.extend((1..=source.preview).map(|j| format!("r_ahead_{j}")));
    let mut all = names.clone();
    all.push(source.control.clone());
    all.push("preview".into());
    for (i, n) in all.iter().enumerate() {
        if all[..i].contains(n) {
            return Err(ExportError::Names(format!(
                "the FMU would have two variables named '{n}' (the measurements, r, r_ahead_*, the control and the parameter preview need distinct names): rename the signal in the data and fit again"
            )));
        }
    }
    Ok(names)
}

fn model_description(source: &CSource, inputs: &[String], guid: &str) -> String {
    let mut x = String::new();
    x.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    x.push_str(&format!(
        "<fmiModelDescription fmiVersion=\"2.0\" modelName=\"{MODEL_IDENTIFIER}\" guid=\"{guid}\" \
         description=\"multiple-model inversion controller exported by mmnarx\" \
         generationTool=\"mmnarx {}\" variableNamingConvention=\"flat\" numberOfEventIndicators=\"0\">\n",
        env!("CARGO_PKG_VERSION")
    ));
    x.push_str(&format!(
        "  <CoSimulation modelIdentifier=\"{MODEL_IDENTIFIER}\" canHandleVariableCommunicationStepSize=\"true\" \
         canGetAndSetFMUstate=\"false\" canSerializeFMUstate=\"false\" providesDirectionalDerivative=\"false\">\n    <SourceFiles>\n"
    ));
    for file in [c::SOURCE, "fmu.c"] {
        x.push_str(&format!("      <File name=\"{file}\"/>\n"));
    }
    x.push_str("    </SourceFiles>\n  </CoSimulation>\n");
    x.push_str("  <DefaultExperiment startTime=\"0\" stepSize=\"1\"/>\n  <ModelVariables>\n");
    let n_meas = source.measurements.len();
    for (vr, name) in inputs.iter().enumerate() {
        let what = if vr == 0 {
            "the controlled output, measured at k".to_owned()
        } else if vr < n_meas {
            "a measurement at k".to_owned()
        } else if vr == n_meas {
            "the reference at k".to_owned()
        } else {
            format!(
                "the reference {} samples ahead (read when preview >= {0})",
                vr - n_meas
            )
        };
        x.push_str(&format!(
            "    <ScalarVariable name=\"{}\" valueReference=\"{vr}\" description=\"{what}\" causality=\"input\" variability=\"discrete\">\n      <Real start=\"0\"/>\n    </ScalarVariable>\n",
            xml(name)
        ));
    }
    let u_index = inputs.len() + 1;
    x.push_str(&format!(
        "    <ScalarVariable name=\"{}\" valueReference=\"{}\" description=\"the control computed at the last step (before the first: the middle of the bounds)\" causality=\"output\" variability=\"discrete\" initial=\"exact\">\n      <Real start=\"{}\"/>\n    </ScalarVariable>\n",
        xml(&source.control),
        inputs.len(),
        source.bounds.midpoint()
    ));
    x.push_str(&format!(
        "    <ScalarVariable name=\"preview\" valueReference=\"0\" description=\"how many r_ahead inputs the step reads\" causality=\"parameter\" variability=\"fixed\">\n      <Integer start=\"0\"/>\n    </ScalarVariable>\n  </ModelVariables>\n  <ModelStructure>\n    <Outputs>\n      <Unknown index=\"{u_index}\" dependencies=\"\"/>\n    </Outputs>\n  </ModelStructure>\n</fmiModelDescription>\n"
    ));
    x
}

/// A fresh temporary directory for the build.
fn build_dir() -> Result<std::path::PathBuf, ExportError> {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let dir = std::env::temp_dir().join(format!("mmnarx-fmu-{}-{nanos}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| ExportError::File {
        path: dir.clone(),
        message: e.to_string(),
    })?;
    Ok(dir)
}

/// Builds the FMU of `spec` into `out` (a zip archive): the C export ([`c::generate`], which
/// refuses what the controller refuses), compiled with the system C compiler into the
/// `linux64` binary. Refused on other platforms than Linux x86_64, where the binary would not
/// be a `linux64` one.
pub fn build(spec: &ControllerSpec<'_>, out: &Path) -> Result<Fmu, ExportError> {
    if !cfg!(all(target_os = "linux", target_arch = "x86_64")) {
        return Err(ExportError::Compiler(
            "the FMU's binary is built for linux64 (Linux x86_64) only, the platform mmnarx runs on here is another".into(),
        ));
    }
    let source = c::generate(spec)?;
    let inputs = inputs(&source)?;
    let guid = guid(&format!("{}{}", source.header, source.source));
    let wrapper = WRAPPER.replace("@GUID@", &guid);
    let description = model_description(&source, &inputs, &guid);
    let dir = build_dir()?;
    let result = (|| {
        let sources = [
            (c::HEADER, source.header.as_bytes()),
            (c::SOURCE, source.source.as_bytes()),
            ("fmi2.h", FMI2_HEADER.as_bytes()),
            ("fmu.c", wrapper.as_bytes()),
        ];
        for (name, text) in sources {
            let path = dir.join(name);
            std::fs::write(&path, text).map_err(|e| ExportError::File {
                path: path.clone(),
                message: e.to_string(),
            })?;
        }
        let binary = dir.join(format!("{MODEL_IDENTIFIER}.so"));
        compile_shared(&[&dir.join("fmu.c"), &dir.join(c::SOURCE)], &binary)?;
        let so = std::fs::read(&binary).map_err(|e| ExportError::File {
            path: binary.clone(),
            message: e.to_string(),
        })?;
        let mut files = vec![("modelDescription.xml".to_owned(), description.into_bytes())];
        for (name, text) in sources {
            files.push((format!("sources/{name}"), text.to_vec()));
        }
        files.push((format!("binaries/linux64/{MODEL_IDENTIFIER}.so"), so));
        let archive = zip::stored(&files).ok_or_else(|| ExportError::File {
            path: out.to_path_buf(),
            message: "the FMU would exceed the 4 GiB of a zip archive".into(),
        })?;
        crate::output_file::write(out, |f| f.write_all(&archive)).map_err(|e| ExportError::File {
            path: out.to_path_buf(),
            message: e.to_string(),
        })
    })();
    let _ = std::fs::remove_dir_all(&dir);
    result?;
    Ok(Fmu {
        source,
        guid,
        inputs,
    })
}
