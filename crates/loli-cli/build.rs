//! Gathers the licence texts of the crates linked into the FMU binary at build time, so that
//! `loli pack` after a plain `cargo build --release` puts them into every FMU. Which crates:
//! loli-fmu's normal (not build, dev or proc-macro) dependencies, from `cargo metadata` over
//! every platform the FMUs ship for; their texts: each package's LICENSE*, LICENCE*, COPYING*
//! and NOTICE* files; and the Rust standard library's from the toolchain's documentation.
//! Without the metadata (an offline machine that lacks a platform's crates) the host's
//! dependencies are taken, and a warning says so.

use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::{env, fs};

fn metadata(manifest: &Path) -> Result<Value, String> {
    let cargo = env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let host = env::var("TARGET").unwrap_or_default();
    let run = |extra: &[&str]| -> Result<Value, String> {
        let out = Command::new(&cargo)
            .args(["metadata", "--format-version", "1", "--manifest-path"])
            .arg(manifest)
            .args(extra)
            .output()
            .map_err(|e| e.to_string())?;
        if !out.status.success() {
            return Err(String::from_utf8_lossy(&out.stderr).into_owned());
        }
        serde_json::from_slice(&out.stdout).map_err(|e| e.to_string())
    };
    run(&[]).or_else(|all| {
        println!("cargo:warning=licences: the crates of every platform are not at hand ({}); the host's are packed", all.trim());
        run(&["--offline", "--filter-platform", &host])
    })
}

/// The package ids reachable from `root` over normal dependencies, proc-macros left out.
fn linked(meta: &Value, root: &str) -> BTreeSet<String> {
    let nodes: BTreeMap<&str, &Value> =
        meta["resolve"]["nodes"].as_array().into_iter().flatten().filter_map(|n| Some((n["id"].as_str()?, n))).collect();
    let proc_macro: BTreeSet<&str> = meta["packages"]
        .as_array()
        .into_iter()
        .flatten()
        .filter(|p| {
            p["targets"].as_array().into_iter().flatten().any(|t| t["kind"].as_array().into_iter().flatten().any(|k| k == "proc-macro"))
        })
        .filter_map(|p| p["id"].as_str())
        .collect();
    let mut seen = BTreeSet::new();
    let mut todo = vec![root.to_string()];
    while let Some(id) = todo.pop() {
        if !seen.insert(id.clone()) {
            continue;
        }
        for dep in nodes.get(id.as_str()).and_then(|n| n["deps"].as_array()).into_iter().flatten() {
            let normal = dep["dep_kinds"].as_array().into_iter().flatten().any(|k| k["kind"].is_null());
            let pkg = dep["pkg"].as_str().unwrap_or("");
            if normal && !proc_macro.contains(pkg) {
                todo.push(pkg.to_string());
            }
        }
    }
    seen
}

fn licence_files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            let n = p.file_name().map(|n| n.to_string_lossy().to_ascii_uppercase()).unwrap_or_default();
            p.is_file() && ["LICENSE", "LICENCE", "COPYING", "NOTICE"].iter().any(|s| n.starts_with(s))
        })
        .collect();
    files.sort();
    files
}

fn main() {
    let here = PathBuf::from(env::var("CARGO_MANIFEST_DIR").expect("cargo sets it"));
    let workspace = here.join("../..");
    println!("cargo:rerun-if-changed={}", workspace.join("Cargo.lock").display());
    println!("cargo:rerun-if-changed={}", workspace.join("Cargo.toml").display());
    let mut rows: Vec<(String, String, String, Vec<PathBuf>)> = Vec::new();
    match metadata(&workspace.join("Cargo.toml")) {
        Ok(meta) => {
            let root = meta["packages"].as_array().into_iter().flatten().find(|p| p["name"] == "loli-fmu").and_then(|p| p["id"].as_str());
            let ids = root.map(|r| linked(&meta, r)).unwrap_or_default();
            for p in meta["packages"].as_array().into_iter().flatten() {
                let id = p["id"].as_str().unwrap_or("");
                // the workspace's own crates carry the workspace licence, not a file of their own
                if !ids.contains(id) || p["source"].is_null() {
                    continue;
                }
                let dir = Path::new(p["manifest_path"].as_str().unwrap_or("")).parent().map(Path::to_path_buf).unwrap_or_default();
                let s = |k: &str| p[k].as_str().unwrap_or("").to_string();
                let lic = if s("license").is_empty() { "see the crate".into() } else { s("license") };
                rows.push((s("name"), s("version"), lic, licence_files(&dir)));
            }
        }
        Err(e) => println!("cargo:warning=licences: cargo metadata failed ({}); the FMUs carry no crate licences", e.trim()),
    }
    rows.sort();
    // The Rust standard library is linked into the binary too.
    let rustc = env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
    let text = |args: &[&str]| Command::new(&rustc).args(args).output().ok().map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
    if let Some(sysroot) = text(&["--print", "sysroot"]) {
        let doc = Path::new(&sysroot).join("share/doc/rust");
        let mut files: Vec<PathBuf> = fs::read_dir(&doc)
            .into_iter()
            .flatten()
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.is_file() && p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("COPYRIGHT")))
            .collect();
        files.extend(fs::read_dir(doc.join("licenses")).into_iter().flatten().flatten().map(|e| e.path()).filter(|p| p.is_file()));
        files.sort();
        let version = text(&["--version"]).and_then(|v| v.split_whitespace().nth(1).map(str::to_string)).unwrap_or_default();
        rows.push(("rust-std".into(), version, "MIT OR Apache-2.0".into(), files));
    }
    let mut code = String::from(
        "/// A licence text: (file name, bytes).\npub type Text = (&'static str, &'static [u8]);\n/// (crate, version, licence expression, texts), generated by build.rs.\npub static CRATES: &[(&str, &str, &str, &[Text])] = &[\n",
    );
    for (name, version, lic, files) in &rows {
        code.push_str(&format!("    ({name:?}, {version:?}, {lic:?}, &["));
        for f in files {
            let file = f.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            code.push_str(&format!("({file:?}, include_bytes!({:?})), ", f.display().to_string()));
        }
        code.push_str("]),\n");
    }
    code.push_str("];\n");
    let out = PathBuf::from(env::var("OUT_DIR").expect("cargo sets it")).join("licenses.rs");
    fs::write(out, code).expect("OUT_DIR is writable");
}
