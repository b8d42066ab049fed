//! The licence texts of the crates linked into the FMU binary, gathered at build time
//! (`build.rs`), so that a plain `cargo build --release` gives a `loli` that packs them.

include!(concat!(env!("OUT_DIR"), "/licenses.rs"));

/// The files of an FMU's `documentation/licenses/`: `index.tsv` (crate, version, licence
/// expression, files) and each text as `<crate>-<version>-<file>`.
pub fn files() -> Vec<(String, Vec<u8>)> {
    let mut index = String::from("crate\tversion\tlicense\tfiles\n");
    let mut out = Vec::new();
    for (name, version, licence, texts) in CRATES {
        let names: Vec<String> = texts.iter().map(|(f, _)| format!("{name}-{version}-{f}")).collect();
        index.push_str(&format!("{name}\t{version}\t{licence}\t{}\n", names.join(" ")));
        out.extend(names.into_iter().zip(texts.iter()).map(|(n, (_, bytes))| (n, bytes.to_vec())));
    }
    out.push(("index.tsv".into(), index.into_bytes()));
    out.sort();
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_runtime_crates_travel_with_their_texts_and_nothing_of_the_cli() {
        let files = super::files();
        let index = String::from_utf8(files.iter().find(|(n, _)| n == "index.tsv").unwrap().1.clone()).unwrap();
        let rows: Vec<Vec<&str>> = index.lines().skip(1).map(|l| l.split('\t').collect()).collect();
        let row = |c: &str| rows.iter().find(|r| r[0] == c).unwrap_or_else(|| panic!("{c} missing from\n{index}"));
        // every runtime crate is listed with its licence expression; those whose package
        // carries its licence files travel with them (fmi-sys's package has none)
        for c in ["nalgebra", "serde_json", "fmi-sys", "thiserror", "rust-std"] {
            assert!(row(c)[2].contains("MIT") || row(c)[2].contains("Apache"), "{c}: {:?}", row(c));
        }
        for c in ["nalgebra", "serde_json", "thiserror", "rust-std"] {
            assert!(!row(c)[3].is_empty(), "{c} has no licence text");
        }
        // only what the FMU binary links: not the command line's crates, nor build tools
        for c in ["clap", "plotters", "bindgen", "roxmltree", "loli-model"] {
            assert!(rows.iter().all(|r| r[0] != c), "{c} is not linked into the FMU");
        }
        for r in &rows {
            for f in r[3].split_whitespace() {
                assert!(files.iter().any(|(n, b)| n == f && !b.is_empty()), "{f}");
            }
        }
    }
}
