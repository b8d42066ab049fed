//! Packing the FMUs: for every model of the runtime's registry, a zip with the model
//! description (dated, with one `damper` item per packed parameter file), the binary of each
//! platform, the parameter files, the model card, `model.png` and the licences of the crates
//! linked into the binary.

use crate::report::model_card::{self, Card, DamperCard};
use crate::report::{write_atomic, ReportError};
use loli_fmu::fmu::packed_params;
use loli_fmu::registry::MODELS;
use loli_model::params::{Damper, ParamsError};
use std::io::Write;
use std::path::{Path, PathBuf};
use thiserror::Error;

pub mod fmi3;

/// The runtime's file name as cargo builds it for the host.
pub const LIBRARY: &str = "libloli_fmu.so";

/// A platform `loli pack` knows: its folder in FMI 2.0 and in FMI 3.0 (None: not packed in
/// that version), the cargo target whose build it takes, the file cargo writes there, and the
/// extension in the FMU. FMI 2.0 names x86 platforms only; for the others FMI 2.0.4 refers to
/// FMI 3.0's platform tuples, so aarch64 keeps its tuple in both versions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Platform {
    pub fmi2: Option<&'static str>,
    pub fmi3: Option<&'static str>,
    pub triple: &'static str,
    pub file: &'static str,
    pub ext: &'static str,
}

const fn platform(
    fmi2: Option<&'static str>,
    fmi3: Option<&'static str>,
    triple: &'static str,
    file: &'static str,
    ext: &'static str,
) -> Platform {
    Platform { fmi2, fmi3, triple, file, ext }
}

/// Every platform. macOS: FMI 2.0's `darwin64` gets the universal (x86_64 + arm64) dylib, so an
/// FMI 2.0 master on Apple silicon that looks only in `darwin64` loads it natively; FMI 3.0 has
/// one tuple per architecture (and none for universal binaries), so it gets the thin ones.
pub const PLATFORMS: [Platform; 6] = [
    platform(Some("linux64"), Some("x86_64-linux"), "x86_64-unknown-linux-gnu", "libloli_fmu.so", "so"),
    platform(Some("win64"), Some("x86_64-windows"), "x86_64-pc-windows-gnu", "loli_fmu.dll", "dll"),
    platform(Some("aarch64-linux"), Some("aarch64-linux"), "aarch64-unknown-linux-gnu", "libloli_fmu.so", "so"),
    platform(Some("darwin64"), None, "universal-apple-darwin", "libloli_fmu.dylib", "dylib"),
    platform(None, Some("x86_64-darwin"), "x86_64-apple-darwin", "libloli_fmu.dylib", "dylib"),
    platform(Some("aarch64-darwin"), Some("aarch64-darwin"), "aarch64-apple-darwin", "libloli_fmu.dylib", "dylib"),
];

/// The names `--platforms` takes for a platform: its FMI 2.0 folder and its FMI 3.0 tuple
/// (`darwin64` and `x86_64-darwin` both mean macOS on x86_64).
fn names(p: &Platform) -> Vec<&'static str> {
    let mut n: Vec<&str> = p.fmi2.into_iter().chain(p.fmi3).collect();
    if p.triple == "universal-apple-darwin" {
        n.push("x86_64-darwin");
    }
    if p.triple == "x86_64-apple-darwin" {
        n.push("darwin64");
    }
    n
}

/// The FMI versions `loli pack` writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fmi {
    V2,
    V3,
}

impl Fmi {
    /// `--fmi 2,3`
    pub fn parse(s: &str) -> Result<Fmi, PackError> {
        match s.trim() {
            "2" | "2.0" => Ok(Fmi::V2),
            "3" | "3.0" => Ok(Fmi::V3),
            other => Err(PackError::UnknownFmi(other.to_string())),
        }
    }

    /// The `.fmu` file of model `id` in this version: FMI 2.0 keeps today's name.
    pub fn file_name(self, id: &str) -> String {
        match self {
            Fmi::V2 => format!("{id}.fmu"),
            Fmi::V3 => format!("{id}-fmi3.fmu"),
        }
    }
}

#[derive(Debug, Error)]
pub enum PackError {
    #[error("{path}: cannot read the FMU binary: {source} (run `bash scripts/setup.sh` or `cargo build --release` first)")]
    Library { path: PathBuf, source: std::io::Error },
    #[error("--platforms: unknown platform '{0}' (known: linux64, win64, aarch64-linux, darwin64 or x86_64-darwin, aarch64-darwin; FMI 3.0 tuples are taken too)")]
    UnknownPlatform(String),
    #[error("--platforms {platform}: no binary at {path}{}; `bash scripts/build-platforms.sh` builds it", if *.stale { " that is newer than the host build" } else { "" })]
    MissingPlatform { platform: String, path: PathBuf, stale: bool },
    #[error("--fmi: unknown FMI version '{0}' (known: 2, 3)")]
    UnknownFmi(String),
    #[error("--params: give at least one parameter file")]
    NoParams,
    #[error("--params: at most {max} parameter files, {n} given")]
    TooManyParams { n: usize, max: usize },
    #[error(transparent)]
    Params(#[from] ParamsError),
    #[error("zip: {0}")]
    Zip(#[from] zip::result::ZipError),
    #[error(transparent)]
    Write(#[from] ReportError),
}

/// One binary to pack: its platform and the file.
#[derive(Debug, Clone)]
pub struct Binary {
    pub platform: Platform,
    pub path: PathBuf,
}

impl Binary {
    /// The platform's folder in the FMU of this FMI version, if it is packed there.
    pub fn folder(&self, fmi: Fmi) -> Option<&'static str> {
        match fmi {
            Fmi::V2 => self.platform.fmi2,
            Fmi::V3 => self.platform.fmi3,
        }
    }

    /// The platform's name as `loli pack` reports it.
    pub fn name(&self) -> &'static str {
        self.platform.fmi2.or(self.platform.fmi3).unwrap_or(self.platform.triple)
    }
}

/// Finds the cdylib next to the running executable (target/release/libloli_fmu.so).
pub fn default_library() -> Option<PathBuf> {
    let exe = std::env::current_exe().ok()?;
    let dir = exe.parent()?;
    [LIBRARY.to_string(), format!("../{LIBRARY}")].iter().map(|n| dir.join(n)).find(|p| p.is_file())
}

fn mtime(p: &Path) -> Option<std::time::SystemTime> {
    std::fs::metadata(p).and_then(|m| m.modified()).ok()
}

/// The binaries to pack. `host` is the host build (target/release/libloli_fmu.so); the
/// cross builds sit beside it under target/<triple>/release. A cross build older than the host
/// build is stale (the code changed since) and is not packed. `requested`: the platforms asked
/// for (each must be there); `None`: every platform that is there. linux64 prefers the
/// glibc 2.17 build, which loads on older Linux too.
pub fn binaries(host: &Path, requested: Option<&[String]>) -> Result<Vec<Binary>, PackError> {
    let target_dir = host.parent().and_then(|d| d.parent()).map(Path::to_path_buf).unwrap_or_default();
    let host_time = mtime(host);
    if let Some(req) = requested {
        if let Some(bad) = req.iter().find(|r| !PLATFORMS.iter().any(|p| names(p).contains(&r.as_str()))) {
            return Err(PackError::UnknownPlatform(bad.clone()));
        }
    }
    let mut out = Vec::new();
    for p in PLATFORMS {
        let wanted = requested.is_none_or(|r| r.iter().any(|x| names(&p).contains(&x.as_str())));
        if !wanted {
            continue;
        }
        let cross = target_dir.join(p.triple).join("release").join(p.file);
        let fresh = cross.is_file() && mtime(&cross) >= host_time;
        let path = match (p.triple, fresh) {
            (_, true) => cross,
            ("x86_64-unknown-linux-gnu", false) => host.to_path_buf(),
            _ if requested.is_some() => {
                let platform = names(&p).join(" / ");
                return Err(PackError::MissingPlatform { platform, stale: cross.is_file(), path: cross });
            }
            _ => continue,
        };
        out.push(Binary { platform: p, path });
    }
    Ok(out)
}

/// A packed damper: its Enumeration item and the file's bytes.
struct Packed {
    item: String,
    description: String,
    resource: String,
    json: Vec<u8>,
    damper: Damper,
    source: PathBuf,
}

/// Enumeration item names: the file stems as identifiers, unique.
fn item_names(params: &[PathBuf]) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    for p in params {
        let stem = p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let mut base: String = stem.chars().map(|c| if c.is_ascii_alphanumeric() || c == '_' { c } else { '_' }).collect();
        if base.is_empty() || base.starts_with(|c: char| c.is_ascii_digit()) {
            base = format!("damper_{base}");
        }
        let mut name = base.clone();
        let mut k = 2;
        while names.contains(&name) {
            name = format!("{base}_{k}");
            k += 1;
        }
        names.push(name);
    }
    names
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// The model description as packed: dated, and with the `damper` items of these files.
fn model_description(xml: &str, packed: &[Packed], date: &str) -> String {
    let items: String = packed
        .iter()
        .enumerate()
        .map(|(k, p)| {
            format!("        <Item name=\"{}\" value=\"{}\" description=\"{}\"/>\n", xml_escape(&p.item), k + 1, xml_escape(&p.description))
        })
        .collect();
    let start = xml.find("<SimpleType name=\"DamperChoice\">").expect("the model descriptions declare DamperChoice");
    let open = start + xml[start..].find('>').unwrap() + 1;
    let body_start = open + xml[open..].find("<Enumeration").unwrap();
    let body_open = body_start + xml[body_start..].find('>').unwrap() + 1;
    let body_end = body_open + xml[body_open..].find("</Enumeration>").unwrap();
    let mut out = String::with_capacity(xml.len() + items.len() + 64);
    out.push_str(&xml[..body_open]);
    out.push('\n');
    out.push_str(&items);
    out.push_str("      ");
    out.push_str(&xml[body_end..]);
    out.replacen("\n  generationTool=", &format!("\n  generationDateAndTime=\"{date}\"\n  generationTool="), 1)
}

/// The largest number of packed parameter files (the Enumeration's values 1..=MAX_PARAMS).
pub const MAX_PARAMS: usize = 99;

/// The entry point of `documentation/licenses/` (FMI 3.0 requires one).
fn license_entry() -> Vec<u8> {
    format!(
        "The loli FMU: {} (the project's own code).\n\nThe binaries link the Rust crates listed in index.tsv \
         (crate, version, licence expression, files); each licence text that its crate ships is in this folder as \
         <crate>-<version>-<file>.\n",
        env!("CARGO_PKG_LICENSE")
    )
    .into_bytes()
}

/// Writes `<out>/<id>.fmu` (FMI 2.0) and `<out>/<id>-fmi3.fmu` (FMI 3.0) for every model and
/// each version in `versions`; returns their paths. The first parameter file is the default
/// (`damper` = 1, resources/damper.json).
pub fn pack(binaries: &[Binary], params: &[PathBuf], out: &Path, versions: &[Fmi]) -> Result<Vec<PathBuf>, PackError> {
    if params.is_empty() {
        return Err(PackError::NoParams);
    }
    if params.len() > MAX_PARAMS {
        return Err(PackError::TooManyParams { n: params.len(), max: MAX_PARAMS });
    }
    let libs: Vec<(&Binary, Vec<u8>)> = binaries
        .iter()
        .map(|b| std::fs::read(&b.path).map(|bytes| (b, bytes)).map_err(|source| PackError::Library { path: b.path.clone(), source }))
        .collect::<Result<_, _>>()?;
    let names = item_names(params);
    let mut packed = Vec::new();
    for (k, (p, item)) in params.iter().zip(names).enumerate() {
        // Refuse to pack a file the FMU would refuse to load.
        let damper = Damper::load(p)?;
        let json = std::fs::read(p).map_err(|source| ParamsError::Io { path: p.clone(), source })?;
        let description = format!(
            "{}: {} local models, inputs [{}], fingerprint {}",
            p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
            damper.model.n_models(),
            damper.features.iter().map(|f| f.to_string()).collect::<Vec<_>>().join(", "),
            damper.file.fingerprint31()
        );
        packed.push(Packed { item, description, resource: packed_params(k as i32 + 1), json, damper, source: p.clone() });
    }
    let mut license_files = crate::licenses::files();
    license_files.push(("license.txt".into(), license_entry()));
    let date = crate::report::now_iso8601();
    let png = model_card::force_map_png(&packed[0].damper, out)?;
    std::fs::create_dir_all(out).map_err(|source| ReportError::Write { path: out.into(), source })?;
    let mut written = Vec::new();
    for (m, fmi) in MODELS.iter().flat_map(|m| versions.iter().map(move |v| (m, *v))) {
        let xml2 = model_description(m.xml, &packed, &date);
        let xml = match fmi {
            Fmi::V2 => xml2.clone(),
            Fmi::V3 => fmi3::model_description(&xml2),
        };
        let card = Card {
            model: m.id,
            // the card reads the FMI 2.0 description (the source of both)
            xml: &xml2,
            date: &date,
            fmi: match fmi {
                Fmi::V2 => "FMI 2.0",
                Fmi::V3 => "FMI 3.0 (value references: the variables' positions in the model description, 0 is time)",
            },
            platforms: binaries.iter().filter_map(|b| b.folder(fmi)).collect(),
            dampers: packed
                .iter()
                .enumerate()
                .map(|(k, p)| DamperCard {
                    value: k as i32 + 1,
                    item: &p.item,
                    resource: &p.resource,
                    source: &p.source,
                    damper: &p.damper,
                })
                .collect(),
            licenses: &license_files,
        };
        let html = model_card::html(&card);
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
            match fmi {
                Fmi::V2 => add("model.png", &png, 0o644)?,
                Fmi::V3 => {
                    add("terminalsAndIcons/icon.png", &png, 0o644)?;
                    if let Some(t) = fmi3::terminals(m.id) {
                        add("terminalsAndIcons/terminalsAndIcons.xml", t.as_bytes(), 0o644)?;
                    }
                }
            }
            add("documentation/index.html", html.as_bytes(), 0o644)?;
            for (name, bytes) in &license_files {
                add(&format!("documentation/licenses/{name}"), bytes, 0o644)?;
            }
            for (b, bytes) in &libs {
                if let Some(folder) = b.folder(fmi) {
                    add(&format!("binaries/{folder}/{}.{}", m.id, b.platform.ext), bytes, 0o755)?;
                }
            }
            for p in &packed {
                add(&format!("resources/{}", p.resource), &p.json, 0o644)?;
            }
            z.finish()?;
        }
        let path = out.join(fmi.file_name(m.id));
        write_atomic(&path, buf.get_ref())?;
        written.push(path);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_packed_description_is_dated_and_lists_every_damper() {
        let params = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../resources/damper.json");
        let damper = Damper::load(&params).unwrap();
        let one = |item: &str, k: i32| Packed {
            item: item.into(),
            description: format!("{item} & co"),
            resource: packed_params(k),
            json: vec![],
            damper: damper.clone(),
            source: params.clone(),
        };
        for m in MODELS {
            let xml = model_description(m.xml, &[one("soft", 1), one("hard", 2)], "2026-12-14T10:00:00Z");
            let doc = roxmltree::Document::parse(&xml).unwrap();
            let root = doc.root_element();
            assert_eq!(root.attribute("generationDateAndTime"), Some("2026-12-14T10:00:00Z"), "{}", m.id);
            let ty = doc.descendants().find(|n| n.attribute("name") == Some("DamperChoice")).unwrap();
            let items: Vec<_> = ty
                .descendants()
                .filter(|n| n.has_tag_name("Item"))
                .map(|i| (i.attribute("name").unwrap(), i.attribute("value").unwrap()))
                .collect();
            assert_eq!(items, [("soft", "1"), ("hard", "2")], "{}", m.id);
            assert!(xml.contains("description=\"soft &amp; co\""));
            // everything else is the registry's description, unchanged
            assert_eq!(doc.descendants().filter(|n| n.has_tag_name("ScalarVariable")).count(), m.variables.len(), "{}", m.id);
        }
    }

    #[test]
    fn item_names_are_unique_identifiers() {
        let p: Vec<PathBuf> = ["a/soft.json", "b/soft.json", "c/2-hard.json", "d/x y.json"].iter().map(PathBuf::from).collect();
        assert_eq!(item_names(&p), ["soft", "soft_2", "damper_2_hard", "x_y"]);
    }
}
