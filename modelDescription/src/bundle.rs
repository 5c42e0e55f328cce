//! Writing the .fmu archives: modelDescription.xml, the shared library as
//! `binaries/linux64/<modelIdentifier>.so` and the resources the binary reads
//! at instantiation (model.toml, and gains.json for the observer).

use crate::gains::GainsFile;
use crate::layout::{FmuKind, Layout, Parameters};
use crate::layout3::Layout3;
use crate::xml3::model_description_xml3;
use crate::{guid, model_description_xml, GAINS_RESOURCE, MODEL_RESOURCE};
use impactobs_core::Model;
use std::io::Write;
use std::path::{Path, PathBuf};
use zip::write::SimpleFileOptions;

/// Platform directory of FMI 2.0 for this build.
pub const PLATFORM: &str = "linux64";
/// Platform tuple (binaries/ directory) of FMI 3.0 for this build.
pub const PLATFORM3: &str = "x86_64-linux";

/// Shared libraries an FMU binary may need: glibc (libc, libm, libpthread,
/// libdl and its dynamic loader) and libgcc_s, present on every Linux.
pub const C_RUNTIME: [&str; 6] = ["libc.so.6", "libm.so.6", "libpthread.so.0", "libdl.so.2", "libgcc_s.so.1", "ld-linux-x86-64.so.2"];

/// The DT_NEEDED entries of an ELF shared library.
pub fn needed_libraries(so: &[u8]) -> Result<Vec<String>, String> {
    use object::elf::{FileHeader64, DT_NEEDED};
    use object::read::elf::{Dyn, FileHeader, SectionHeader};
    use object::Endianness;
    let bad = |e: object::read::Error| format!("not a 64-bit ELF shared library: {}", e);
    let header = FileHeader64::<Endianness>::parse(so).map_err(bad)?;
    let endian = header.endian().map_err(bad)?;
    let sections = header.sections(endian, so).map_err(bad)?;
    let mut out = Vec::new();
    for section in sections.iter() {
        if let Some((entries, link)) = section.dynamic(endian, so).map_err(bad)? {
            let strings = sections.strings(endian, so, link).map_err(bad)?;
            for d in entries {
                if d.tag(endian) == DT_NEEDED {
                    let name = d.string(endian, strings).map_err(bad)?;
                    out.push(String::from_utf8_lossy(name).into_owned());
                }
            }
        }
    }
    Ok(out)
}

/// Refuses a shared library that needs anything beyond [`C_RUNTIME`].
pub fn check_c_runtime_only(so: &[u8]) -> Result<(), String> {
    let extra: Vec<String> = needed_libraries(so)?.into_iter().filter(|l| !C_RUNTIME.contains(&l.as_str())).collect();
    if extra.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "the FMU library needs {} beyond the C runtime, so the FMU would not load on machines without them. \
             The FMU crate must not depend on impactobs-design or anything else that links a system library; \
             the library `cargo build --release --workspace` builds from this repository needs only the C runtime",
            extra.join(", ")
        ))
    }
}

/// The texts an FMU is made of (the binary is added by [`write_fmu`]).
pub struct FmuTexts {
    /// resources/model.toml.
    pub model_toml: String,
    /// resources/gains.json (observer only).
    pub gains_json: Option<String>,
    /// The GUID over both.
    pub guid: String,
    /// modelDescription.xml.
    pub model_description: String,
}

/// Builds the modelDescription for `kind`; `model_toml` must be the exact
/// text stored in resources (the GUID covers it).
pub fn fmu_texts(kind: FmuKind, model_toml: &str, gains: &GainsFile) -> Result<FmuTexts, String> {
    let model = Model::from_toml_str(model_toml).map_err(|e| e.to_string())?;
    let gains_json = match kind {
        FmuKind::Plant => None,
        FmuKind::Observer => Some(gains.to_json()),
    };
    let params = Parameters::new(&model, gains)?;
    let layout = Layout::new(kind, &params);
    let guid = guid(kind, model_toml, gains_json.as_deref());
    let model_description = model_description_xml(&layout, &guid, &model.name);
    Ok(FmuTexts { model_toml: model_toml.to_string(), gains_json, guid, model_description })
}

/// The FMI 3.0 texts for `kind`: the same resources and token as the FMI
/// 2.0 FMU ([`fmu_texts`]), the FMI 3.0 modelDescription.xml of the arrays.
pub fn fmu_texts3(kind: FmuKind, model_toml: &str, gains: &GainsFile) -> Result<FmuTexts, String> {
    let mut t = fmu_texts(kind, model_toml, gains)?;
    let model = Model::from_toml_str(model_toml).map_err(|e| e.to_string())?;
    let layout = Layout::new(kind, &Parameters::new(&model, gains)?);
    t.model_description = model_description_xml3(&Layout3::new(&layout), &t.guid, &model.name);
    Ok(t)
}

/// Writes `path` (.fmu) for `kind` with the shared library bytes `so`.
pub fn write_fmu(path: &Path, kind: FmuKind, texts: &FmuTexts, so: &[u8]) -> Result<(), String> {
    write_archive(path, PLATFORM, kind, texts, so)
}

/// The archive with the binary in `binaries/<platform>/`.
fn write_archive(path: &Path, platform: &str, kind: FmuKind, texts: &FmuTexts, so: &[u8]) -> Result<(), String> {
    let file = std::fs::File::create(path).map_err(|e| format!("cannot create {}: {}", path.display(), e))?;
    let mut zip = zip::ZipWriter::new(file);
    let text_opts = SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated);
    let so_opts = text_opts.unix_permissions(0o755);
    let err = |e: &dyn std::fmt::Display| format!("writing {}: {}", path.display(), e);
    let mut add = |name: &str, bytes: &[u8], opts: SimpleFileOptions| -> Result<(), String> {
        zip.start_file(name, opts).map_err(|e| err(&e))?;
        zip.write_all(bytes).map_err(|e| err(&e))
    };
    add("modelDescription.xml", texts.model_description.as_bytes(), text_opts)?;
    add(&format!("binaries/{}/{}.so", platform, kind.model_identifier()), so, so_opts)?;
    add(&format!("resources/{}", MODEL_RESOURCE), texts.model_toml.as_bytes(), text_opts)?;
    if let Some(g) = &texts.gains_json {
        add(&format!("resources/{}", GAINS_RESOURCE), g.as_bytes(), text_opts)?;
    }
    zip.finish().map_err(|e| err(&e))?;
    Ok(())
}

/// Largest FMU library read (the real one is a few MB): a device
/// (`/dev/zero`) or a huge file is refused instead of read until memory
/// runs out.
pub const FMU_LIBRARY_MAX_BYTES: u64 = 256 << 20;

/// The FMI standard an archive follows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FmiVersion {
    /// FMI 2.0 Co-Simulation: `<modelIdentifier>.fmu`.
    V2,
    /// FMI 3.0 Co-Simulation: `<modelIdentifier>_fmi3.fmu`.
    V3,
}

/// File name of the `kind` FMU of `version`.
pub fn fmu_file_name(kind: FmuKind, version: FmiVersion) -> String {
    match version {
        FmiVersion::V2 => format!("{}.fmu", kind.model_identifier()),
        FmiVersion::V3 => format!("{}_fmi3.fmu", kind.model_identifier()),
    }
}

/// Writes the `kind` FMU of `version` for the exact model text
/// `model_toml` to `path` (any name: the CLI writes a temporary beside the
/// target and renames it on success).
pub fn write_fmu_version(path: &Path, kind: FmuKind, version: FmiVersion, model_toml: &str, gains: &GainsFile, so: &[u8]) -> Result<(), String> {
    match version {
        FmiVersion::V2 => write_archive(path, PLATFORM, kind, &fmu_texts(kind, model_toml, gains)?, so),
        FmiVersion::V3 => write_archive(path, PLATFORM3, kind, &fmu_texts3(kind, model_toml, gains)?, so),
    }
}

fn bundle_version(model: &Model, gains: &GainsFile, so: &Path, out: &Path, version: FmiVersion) -> Result<(PathBuf, PathBuf), String> {
    let so_bytes = impactobs_core::model::read_file_bytes(so, FMU_LIBRARY_MAX_BYTES, "the FMU library")?;
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {}", out.display(), e))?;
    let model_toml = model.to_toml_string();
    let mut paths = Vec::new();
    for kind in [FmuKind::Observer, FmuKind::Plant] {
        let path = out.join(fmu_file_name(kind, version));
        write_fmu_version(&path, kind, version, &model_toml, gains, &so_bytes)?;
        paths.push(path);
    }
    Ok((paths[0].clone(), paths[1].clone()))
}

/// Writes both FMUs into `out` in place (tests and tools; `impactobs fmu`
/// goes through the CLI's output policy instead); returns their paths
/// (observer, plant).
pub fn bundle(model: &Model, gains: &GainsFile, so: &Path, out: &Path) -> Result<(PathBuf, PathBuf), String> {
    bundle_version(model, gains, so, out, FmiVersion::V2)
}

/// Writes the FMI 3.0 FMUs `<modelIdentifier>_fmi3.fmu` into `out` as
/// [`bundle`]; returns their paths (observer, plant).
pub fn bundle_fmi3(model: &Model, gains: &GainsFile, so: &Path, out: &Path) -> Result<(PathBuf, PathBuf), String> {
    bundle_version(model, gains, so, out, FmiVersion::V3)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_needed_list_of_a_real_elf() {
        // This test executable links the C runtime dynamically.
        let exe = std::fs::read(std::env::current_exe().unwrap()).unwrap();
        let needed = needed_libraries(&exe).unwrap();
        assert!(needed.iter().any(|l| l == "libc.so.6"), "{:?}", needed);
        let extra = needed.iter().any(|l| !C_RUNTIME.contains(&l.as_str()));
        assert_eq!(check_c_runtime_only(&exe).is_err(), extra);
        assert!(needed_libraries(b"not an elf file").is_err());
    }
}
