//! Packing the FMUs: a zip with the model description, the binary and the parameter file.

use crate::md;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The FMUs this cdylib serves: (model identifier, model description).
pub const FMUS: [(&str, &str); 2] = [("damper", md::DAMPER_XML), ("quarter_car", md::QUARTER_CAR_XML)];

/// Finds the cdylib next to the running executable (target/release/libloli.so).
pub fn default_library() -> Option<PathBuf> {
    let exe = std::env::current_exe().ok()?;
    let dir = exe.parent()?;
    ["libloli.so", "../libloli.so"].iter().map(|n| dir.join(n)).find(|p| p.is_file())
}

/// Writes `<out>/<id>.fmu` for both models; returns their paths.
pub fn pack(library: &Path, params: &Path, out: &Path) -> Result<Vec<PathBuf>, String> {
    let lib = std::fs::read(library).map_err(|e| format!("{}: cannot read the FMU binary: {e} (run `cargo build --release` first)", library.display()))?;
    let json = std::fs::read(params).map_err(|e| format!("{}: {e}", params.display()))?;
    // Refuse to pack a file the FMU would refuse to load.
    crate::params::ParamsFile::parse(&String::from_utf8_lossy(&json), params)
        .and_then(|f| f.to_damper(params))
        .map_err(|e| e.to_string())?;
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let mut written = Vec::new();
    for (id, xml) in FMUS {
        let mut buf = std::io::Cursor::new(Vec::new());
        {
            let mut z = zip::ZipWriter::new(&mut buf);
            let opt = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated);
            let mut add = |name: &str, bytes: &[u8], mode: u32| -> zip::result::ZipResult<()> {
                z.start_file(name, opt.unix_permissions(mode))?;
                z.write_all(bytes)?;
                Ok(())
            };
            add("modelDescription.xml", xml.as_bytes(), 0o644)
                .and_then(|_| add(&format!("binaries/linux64/{id}.so"), &lib, 0o755))
                .and_then(|_| add(&format!("resources/{}", crate::fmu::DEFAULT_PARAMS), &json, 0o644))
                .map_err(|e| format!("zip: {e}"))?;
            z.finish().map_err(|e| format!("zip: {e}"))?;
        }
        let path = out.join(format!("{id}.fmu"));
        crate::io::write_atomic(&path, buf.get_ref()).map_err(|e| format!("{}: {e}", path.display()))?;
        written.push(path);
    }
    Ok(written)
}
