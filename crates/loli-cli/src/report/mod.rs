//! Everything the CLI writes: files appear whole or not at all, and nothing else in the crate
//! touches the file system for writing.

pub mod loop_report;
pub mod model_card;
pub mod plot;
pub mod study_report;

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum ReportError {
    #[error("{path}: cannot write: {source}")]
    Write { path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Plot(#[from] plot::PlotError),
}

/// Writes to a temporary file beside the target, then renames it over the target. A symlink is
/// written through (its target is replaced), and an existing file keeps its permissions.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ReportError> {
    let err = |source| ReportError::Write { path: path.to_path_buf(), source };
    let target = match std::fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => std::fs::canonicalize(path).map_err(err)?,
        _ => path.to_path_buf(),
    };
    let dir = match target.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = target.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    let res = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        if let Ok(old) = std::fs::metadata(&target) {
            f.set_permissions(old.permissions())?;
        }
        f.sync_all()?;
        std::fs::rename(&tmp, &target)
    })();
    if res.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    res.map_err(err)
}

/// Pretty JSON, atomically.
pub fn write_json(path: &Path, v: &impl serde::Serialize) -> Result<(), ReportError> {
    let text = serde_json::to_string_pretty(v).expect("report values are plain data");
    write_atomic(path, text.as_bytes())
}

/// Writes a record as CSV (`time_s,length_m,force_N,<extra…>`), atomically.
pub fn write_csv(path: &Path, t: &[f64], l: &[f64], f: &[f64], extra: &[(&str, &[f64])]) -> Result<(), ReportError> {
    let mut s = String::with_capacity(t.len() * 48);
    s.push_str("time_s,length_m,force_N");
    for (n, _) in extra {
        s.push(',');
        s.push_str(n);
    }
    s.push('\n');
    for k in 0..t.len() {
        let _ = write!(s, "{:.6},{:.9e},{:.6e}", t[k], l[k], f[k]);
        for (_, c) in extra {
            let _ = write!(s, ",{:.6e}", c[k]);
        }
        s.push('\n');
    }
    write_atomic(path, s.as_bytes())
}

/// `loli eval`'s files: the predicted force as CSV, force–time and force–velocity plots.
pub fn write_eval(
    o: &crate::eval::EvalOutcome,
    d: &crate::pipeline::Prepared,
    csv: Option<&Path>,
    plots: Option<&Path>,
) -> Result<(), ReportError> {
    if let Some(p) = csv {
        let mut s = String::with_capacity(d.len() * 64);
        s.push_str("time_s,v_m_per_s,a_m_per_s2,force_N,force_model_N\n");
        for k in 0..d.len() {
            // The inputs to the last digit, so the FMU can be fed exactly what the model saw.
            let _ = writeln!(s, "{:.6},{:.17e},{:.17e},{:.9e},{:.17e}", d.t[k], d.v[k], d.a[k], d.f[k], o.predicted[k]);
        }
        write_atomic(p, s.as_bytes())?;
    }
    if let Some(dir) = plots {
        std::fs::create_dir_all(dir).map_err(|source| ReportError::Write { path: dir.to_path_buf(), source })?;
        let len = ((2.0 * d.fs) as usize).min(d.len());
        let meas: plot::Points = (0..len).map(|k| (d.t[k], d.f[k])).collect();
        let model: plot::Points = (0..len).map(|k| (d.t[k], o.predicted[k])).collect();
        let fv_meas: plot::Points = (0..len).map(|k| (d.v[k], d.f[k])).collect();
        let fv_model: plot::Points = (0..len).map(|k| (d.v[k], o.predicted[k])).collect();
        fn series<'a>(a: &'a plot::Points, b: &'a plot::Points, dots: bool) -> Vec<plot::Series<'a>> {
            vec![
                plot::Series { name: "measured".into(), points: a.as_slice(), dots },
                plot::Series { name: "model".into(), points: b.as_slice(), dots },
            ]
        }
        let title = format!("Force, first 2 s (NRMSE over the record {:.4})", o.nrmse);
        plot::panels(&dir.join("force_time.png"), 900, &[(&title, "time [s]", "F [N]", series(&meas, &model, false))])?;
        plot::panels(
            &dir.join("force_velocity.png"),
            900,
            &[("Force-velocity, first 2 s", "v [m/s]", "F [N]", series(&fv_meas, &fv_model, true))],
        )?;
    }
    Ok(())
}

/// Now, UTC, as ISO 8601, for provenance.
/// The window scan of `--window-ms auto`: CV NRMSE over the window, the chosen one marked.
pub fn plot_window_scan(s: &crate::window::WindowScan, path: &Path) -> Result<(), ReportError> {
    let pts: Vec<(f64, f64)> = s.scan.iter().filter(|p| p.nrmse_cv.is_finite()).map(|p| (p.window_ms, p.nrmse_cv)).collect();
    let chosen: Vec<(f64, f64)> = pts.iter().copied().filter(|p| p.0 == s.window_ms).collect();
    plot::panels(
        path,
        480,
        &[(
            &format!("Differentiation window: {} ms chosen ({}-fold blocked CV)", s.window_ms, s.folds),
            "window [ms]",
            "NRMSE (CV)",
            vec![
                plot::Series { name: "F(v, a)".into(), points: &pts, dots: false },
                plot::Series { name: "chosen".into(), points: &chosen, dots: true },
            ],
        )],
    )?;
    Ok(())
}

/// The data-quality screen's findings as a Markdown section: how much was left out and where.
pub fn quality_section(p: &crate::pipeline::Prepared) -> String {
    let q = &p.quality;
    let mut s = format!("\n## Data quality: `{}`\n\n", p.source);
    if q.flags.is_empty() {
        s.push_str("The screen found nothing to leave out.\n");
        return s;
    }
    let n = p.len().max(1);
    s.push_str(&format!(
        "{} of {} samples ({:.1} %) left out of fitting and validation: the flagged segments with a margin of {} samples.\n\n| kind | column | from [s] | to [s] | samples | evidence |\n|---|---|---|---|---|---|\n",
        q.excluded,
        n,
        100.0 * q.excluded as f64 / n as f64,
        q.margin_samples
    ));
    for f in &q.flags {
        let e = f.evidence.as_deref().unwrap_or("");
        s.push_str(&format!("| {} | {} | {:.4} | {:.4} | {} | {e} |\n", f.kind, f.column, f.t_start, f.t_end, f.samples));
    }
    s
}

pub fn now_iso8601() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs() as i64).unwrap_or(0);
    iso8601(secs)
}

/// Seconds since 1970 as ISO 8601 UTC, by H. Hinnant's civil-from-days (no calendar crate).
fn iso8601(secs: i64) -> String {
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + if m <= 2 { 1 } else { 0 };
    format!("{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z", rem / 3600, rem % 3600 / 60, rem % 60)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_and_leaves_no_temp() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.txt");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "two");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn a_failed_write_leaves_the_old_file_whole() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("sub").join("x.txt");
        assert!(write_atomic(&p, b"x").unwrap_err().to_string().contains("x.txt"));
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[cfg(unix)]
    #[test]
    fn atomic_write_goes_through_a_symlink_and_keeps_the_mode() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let real = dir.path().join("real.json");
        std::fs::write(&real, "old").unwrap();
        std::fs::set_permissions(&real, std::fs::Permissions::from_mode(0o600)).unwrap();
        let link = dir.path().join("link.json");
        std::os::unix::fs::symlink(&real, &link).unwrap();
        write_atomic(&link, b"new").unwrap();
        assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
        assert_eq!(std::fs::read_to_string(&real).unwrap(), "new");
        assert_eq!(std::fs::metadata(&real).unwrap().permissions().mode() & 0o777, 0o600);
    }

    #[test]
    fn dates_match_the_calendar() {
        assert_eq!(iso8601(0), "1970-01-01T00:00:00Z");
        assert_eq!(iso8601(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(iso8601(1_781_139_723), "2026-06-11T01:02:03Z");
        assert_eq!(iso8601(4_102_444_799), "2099-12-31T23:59:59Z");
    }
}
