//! Packing the FMUs: a zip with the model description, the binary and the parameter file, for
//! every model of the runtime's registry.

use crate::report::{write_atomic, ReportError};
use loli_fmu::fmu::DEFAULT_PARAMS;
use loli_fmu::registry::MODELS;
use loli_model::params::{ParamsError, ParamsFile};
use std::io::Write;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// The runtime's file name as cargo builds it.
pub const LIBRARY: &str = "libloli_fmu.so";

#[derive(Debug, Error)]
pub enum PackError {
    #[error("{path}: cannot read the FMU binary: {source} (run `cargo build --release` first)")]
    Library { path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Params(#[from] ParamsError),
    #[error("zip: {0}")]
    Zip(#[from] zip::result::ZipError),
    #[error(transparent)]
    Write(#[from] ReportError),
}

/// Finds the cdylib next to the running executable (target/release/libloli_fmu.so).
pub fn default_library() -> Option<PathBuf> {
    let exe = std::env::current_exe().ok()?;
    let dir = exe.parent()?;
    [LIBRARY.to_string(), format!("../{LIBRARY}")].iter().map(|n| dir.join(n)).find(|p| p.is_file())
}

/// Writes `<out>/<id>.fmu` for every model; returns their paths.
pub fn pack(library: &Path, params: &Path, out: &Path) -> Result<Vec<PathBuf>, PackError> {
    let lib = std::fs::read(library).map_err(|source| PackError::Library { path: library.into(), source })?;
    // Refuse to pack a file the FMU would refuse to load.
    let file = ParamsFile::load(params)?;
    file.to_damper(params)?;
    let json = std::fs::read(params).map_err(|source| ParamsError::Io { path: params.into(), source })?;
    std::fs::create_dir_all(out).map_err(|source| ReportError::Write { path: out.into(), source })?;
    let mut written = Vec::new();
    for m in MODELS {
        let (id, xml) = (m.id, m.xml);
        let mut buf = std::io::Cursor::new(Vec::new());
        {
            let mut z = zip::ZipWriter::new(&mut buf);
            let opt = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated);
            let mut add = |name: &str, bytes: &[u8], mode: u32| -> zip::result::ZipResult<()> {
                z.start_file(name, opt.unix_permissions(mode))?;
                z.write_all(bytes)?;
                Ok(())
            };
            add("modelDescription.xml", xml.as_bytes(), 0o644)?;
            add(&format!("binaries/linux64/{id}.so"), &lib, 0o755)?;
            add(&format!("resources/{DEFAULT_PARAMS}"), &json, 0o644)?;
            z.finish()?;
        }
        let path = out.join(format!("{id}.fmu"));
        write_atomic(&path, buf.get_ref())?;
        written.push(path);
    }
    Ok(written)
}
