//! Rig records: CSV in through column mapping and unit options, v and a out of the length signal.
//!
//! Real rig files are untidy (quoted headers, a trailing comma, a blank last line, empty cells in
//! unused columns, time stamps with too few digits); all of that is read as it is. What cannot be
//! used (a non-numeric or missing value in a used column, time going backwards) is an error that
//! names the file, the line and the column.

use nalgebra::DMatrix;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Why v and a cannot be reconstructed.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum DiffError {
    #[error("differentiation order {0} must be at least 2")]
    Order(usize),
    #[error("{samples} samples are fewer than the differentiation window ({window} samples)")]
    TooShort { samples: usize, window: usize },
    #[error("the differentiation window of {0} samples is singular")]
    Singular(usize),
}

#[derive(Debug, Error)]
pub enum DataError {
    #[error("{path}: cannot read: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: {msg}")]
    Csv { path: PathBuf, msg: String },
    #[error("{path}: no column '{column}' for the {role} (columns are: {available}); choose one with --{role}")]
    MissingColumn { path: PathBuf, column: String, role: &'static str, available: String },
    #[error("{path}: the header names column '{column}' (the {role}) more than once (columns {positions}): rename one of them, or choose another with --{role}")]
    DuplicateColumn { path: PathBuf, column: String, role: &'static str, positions: String },
    #[error("{path}, line {line}: column '{column}' is {problem}")]
    BadValue { path: PathBuf, line: u64, column: String, problem: String },
    #[error("{path}: {msg}")]
    Invalid { path: PathBuf, msg: String },
}

/// Which columns mean what, and their units. Defaults match `loli rig` output.
#[derive(Debug, Clone)]
pub struct ColumnMap {
    pub time: String,
    pub length: String,
    pub force: String,
    /// multiply the length column by this to get metres
    pub length_scale: f64,
    /// multiply the force column by this to get newtons
    pub force_scale: f64,
    /// sampling rate; when None it is estimated from the time column
    pub fs: Option<f64>,
}

impl Default for ColumnMap {
    fn default() -> Self {
        ColumnMap {
            time: "time_s".into(),
            length: "length_m".into(),
            force: "force_N".into(),
            length_scale: 1.0,
            force_scale: 1.0,
            fs: None,
        }
    }
}

/// A record on a uniform time base, SI units.
#[derive(Debug, Clone)]
pub struct Record {
    pub path: PathBuf,
    pub t: Vec<f64>,
    pub l: Vec<f64>,
    pub f: Vec<f64>,
    pub fs: f64,
    /// Other fully numeric columns, by their own names.
    pub extra_names: Vec<String>,
    pub extra: Vec<Vec<f64>>,
    /// Columns left out of `extra`, with the reason.
    pub skipped: Vec<(String, String)>,
    /// Notes for the user (e.g. an estimated sampling rate).
    pub notes: Vec<String>,
    /// The time stamps as read (`t` is the uniform base built from them).
    pub raw_t: Vec<f64>,
    /// Missing or non-finite cells of the time, length and force columns, by column (rows,
    /// 0-based): filled in by linear interpolation so the differentiation can run, and
    /// left out of fitting by the data-quality screen.
    pub missing: Vec<(String, Vec<usize>)>,
    pub time_column: String,
    pub length_column: String,
    pub force_column: String,
}

impl Record {
    /// A record made in memory (the rig simulator, tests): uniform time, nothing missing, the
    /// default column names.
    pub fn uniform(path: &str, t: Vec<f64>, l: Vec<f64>, f: Vec<f64>, fs: f64, extra_names: Vec<String>, extra: Vec<Vec<f64>>) -> Record {
        let map = ColumnMap::default();
        Record {
            path: path.into(),
            raw_t: t.clone(),
            t,
            l,
            f,
            fs,
            extra_names,
            extra,
            skipped: vec![],
            notes: vec![],
            missing: vec![],
            time_column: map.time,
            length_column: map.length,
            force_column: map.force,
        }
    }

    pub fn len(&self) -> usize {
        self.t.len()
    }
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
    pub fn extra(&self, name: &str) -> Option<&[f64]> {
        self.extra_names.iter().position(|n| n == name).map(|i| self.extra[i].as_slice())
    }
}

fn parse_cell(s: &str) -> Option<f64> {
    let s = s.trim();
    if s.is_empty() {
        return None;
    }
    s.parse::<f64>().ok()
}

/// Reads a rig CSV through the column map.
/// A time step for a message: in ms below a second.
fn seconds(x: f64) -> String {
    if x < 1.0 {
        format!("{:.4} ms", x * 1e3)
    } else {
        format!("{x:.4} s")
    }
}

pub fn read_csv(path: &Path, map: &ColumnMap) -> Result<Record, DataError> {
    let file = std::fs::File::open(path).map_err(|source| DataError::Io { path: path.into(), source })?;
    read_csv_from(file, path, map)
}

pub fn read_csv_from(reader: impl std::io::Read, path: &Path, map: &ColumnMap) -> Result<Record, DataError> {
    let p = || path.to_path_buf();
    for (what, k) in [("--length-scale", map.length_scale), ("--force-scale", map.force_scale)] {
        if !(k.is_finite() && k != 0.0) {
            return Err(DataError::Invalid { path: p(), msg: format!("{what} {k} must be a finite, non-zero factor") });
        }
    }
    if let Some(fs) = map.fs {
        if !(fs.is_finite() && fs > 0.0) {
            return Err(DataError::Invalid { path: p(), msg: format!("--fs {fs} must be a positive rate in Hz") });
        }
    }
    let mut rdr = csv::ReaderBuilder::new().flexible(true).trim(csv::Trim::All).from_reader(reader);
    let headers: Vec<String> = rdr
        .headers()
        .map_err(|e| DataError::Csv { path: p(), msg: format!("cannot read the header line: {e}") })?
        .iter()
        .map(|h| h.to_string())
        .collect();
    let available = headers.iter().filter(|h| !h.is_empty()).cloned().collect::<Vec<_>>().join(", ");
    let find = |name: &str, role: &'static str| {
        let at: Vec<usize> = headers.iter().enumerate().filter(|(_, h)| *h == name).map(|(i, _)| i + 1).collect();
        match at[..] {
            [] => Err(DataError::MissingColumn { path: p(), column: name.into(), role, available: available.clone() }),
            [i] => Ok(i - 1),
            // which of two same-named columns is meant cannot be guessed
            _ => Err(DataError::DuplicateColumn {
                path: p(),
                column: name.into(),
                role,
                positions: at.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(", "),
            }),
        }
    };
    let it = find(&map.time, "time")?;
    let il = find(&map.length, "length")?;
    let iff = find(&map.force, "force")?;
    let others: Vec<usize> = (0..headers.len()).filter(|&i| i != it && i != il && i != iff && !headers[i].is_empty()).collect();
    let mut t = Vec::new();
    let mut l = Vec::new();
    let mut f = Vec::new();
    let mut extra: Vec<Vec<Option<f64>>> = vec![Vec::new(); others.len()];
    let mut bad_extra: Vec<Option<String>> = vec![None; others.len()];
    let mut record = csv::StringRecord::new();
    // rows with a missing or non-finite cell in a used column, per column (time, length, force)
    let mut missing: [Vec<usize>; 3] = Default::default();
    loop {
        match rdr.read_record(&mut record) {
            Ok(false) => break,
            Ok(true) => {}
            Err(e) => return Err(DataError::Csv { path: p(), msg: e.to_string() }),
        }
        let line = record.position().map_or(0, |pos| pos.line());
        if record.iter().all(|c| c.trim().is_empty()) {
            continue; // blank line
        }
        // A missing or non-finite value is a fault of the record (the screen flags it as a
        // gap); text that is not a number is a fault of the file format.
        let row = t.len();
        let mut get = |i: usize, name: &str, scale: f64, which: usize| -> Result<f64, DataError> {
            let cell = record.get(i).unwrap_or("");
            match parse_cell(cell) {
                Some(v) if v.is_finite() => Ok(v * scale),
                Some(_) => {
                    missing[which].push(row);
                    Ok(f64::NAN)
                }
                None if cell.trim().is_empty() => {
                    missing[which].push(row);
                    Ok(f64::NAN)
                }
                None => Err(DataError::BadValue { path: p(), line, column: name.into(), problem: format!("not a number ('{cell}')") }),
            }
        };
        let tv = get(it, &map.time, 1.0, 0)?;
        let lv = get(il, &map.length, map.length_scale, 1)?;
        let fv = get(iff, &map.force, map.force_scale, 2)?;
        t.push(tv);
        l.push(lv);
        f.push(fv);
        for (k, &i) in others.iter().enumerate() {
            let cell = record.get(i).unwrap_or("");
            let v = parse_cell(cell).filter(|v| v.is_finite());
            if v.is_none() && bad_extra[k].is_none() {
                bad_extra[k] = Some(if cell.trim().is_empty() {
                    format!("empty at line {line}")
                } else {
                    format!("not numeric at line {line} ('{cell}')")
                });
            }
            extra[k].push(v);
        }
    }
    let n = t.len();
    if n < 16 {
        return Err(DataError::Invalid { path: p(), msg: format!("only {n} data rows; at least 16 are needed") });
    }
    for (which, (x, name)) in [(&mut t, &map.time), (&mut l, &map.length), (&mut f, &map.force)].into_iter().enumerate() {
        if missing[which].len() == n || !fill_gaps(x) {
            return Err(DataError::Invalid { path: p(), msg: format!("column '{name}' has no finite value") });
        }
    }
    let mut notes = Vec::new();
    let span = t[n - 1] - t[0];
    let steps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    let typical = {
        let mut s: Vec<f64> = steps.iter().copied().filter(|d| *d > 0.0).collect();
        s.sort_by(|a, b| a.total_cmp(b));
        s.get(s.len() / 2).copied().unwrap_or(0.0)
    };
    let coarse = crate::quality::coarse_clock(&t);
    // on a coarse clock a step of one quantum plus the sampling's own advance is no jump
    let jump = if coarse.is_some() { typical + 1.5 * span / (n - 1) as f64 } else { 1.5 * typical };
    let time_faults = steps.iter().any(|d| *d < 0.0 || *d > jump);
    let fs = match map.fs {
        Some(fs) => fs,
        // Gaps alone (stamps that only advance, rows missing where they jump): the span holds
        // its samples and the missing ones, counted at the median step, so a record with a
        // stretch cut out keeps the rate the whole record has, to the last bit.
        None if time_faults && typical > 0.0 && coarse.is_none() && steps.iter().all(|d| *d > 0.0) => {
            let missing: f64 = steps.iter().filter(|d| **d > jump).map(|d| (d / typical).round() - 1.0).sum();
            let fs = (n as f64 - 1.0 + missing) / span;
            notes.push(format!(
                "time stamps jump ahead ({missing:.0} samples missing): using a uniform time base at the rate {fs:.4} Hz of the stamps' span; give --fs to set it"
            ));
            fs
        }
        // Repeated or backward stamps make the mean step meaningless: the median step holds.
        None if time_faults && typical > 0.0 => {
            let mut pos: Vec<f64> = steps.iter().copied().filter(|d| *d > 0.0).collect();
            if pos.is_empty() {
                return Err(DataError::Invalid { path: p(), msg: "the time column does not advance; give the rate with --fs".into() });
            }
            pos.sort_by(|a, b| a.total_cmp(b));
            let fs = 1.0 / pos[pos.len() / 2];
            notes
                .push(format!("time stamps jump or go back: using a uniform time base at the median rate {fs:.4} Hz; give --fs to set it"));
            fs
        }
        None => {
            if !(span > 0.0) {
                return Err(DataError::Invalid { path: p(), msg: "the time column does not advance; give the rate with --fs".into() });
            }
            let fs = (n - 1) as f64 / span;
            let dts: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
            let jitter = dts.iter().map(|d| (d * fs - 1.0).abs()).fold(0.0, f64::max);
            if jitter > 0.01 && coarse.is_none() {
                notes.push(format!(
                    "time stamps are not uniform (largest step deviates {:.0}% from the mean): using a uniform time base at the mean rate {fs:.4} Hz; give --fs to set it",
                    jitter * 100.0
                ));
            }
            fs
        }
    };
    if let Some((q, repeats)) = coarse {
        // said once, with a count: a coarse clock is a property of the logger, not a fault
        notes.push(format!(
            "time stamps are coarser than the sampling: a {} resolution against a mean step of {} ({repeats} of {n} stamps repeat the one before); the time base is uniform at {fs:.4} Hz{}",
            seconds(q),
            seconds((t[n - 1] - t[0]) / (n - 1) as f64),
            if map.fs.is_some() { " (--fs)" } else { ", the mean rate; give --fs to set it" }
        ));
    }
    let t0 = t[0];
    let raw_t = t;
    let t: Vec<f64> = (0..n).map(|k| t0 + k as f64 / fs).collect();
    let mut extra_names = Vec::new();
    let mut extra_cols = Vec::new();
    let mut skipped = Vec::new();
    for (k, &i) in others.iter().enumerate() {
        match &bad_extra[k] {
            Some(why) => skipped.push((headers[i].clone(), why.clone())),
            None => {
                let col: Vec<f64> = extra[k].iter().map(|v| v.unwrap()).collect();
                let (mn, mx) = col.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
                if mx > mn {
                    extra_names.push(headers[i].clone());
                    extra_cols.push(col);
                } else {
                    skipped.push((headers[i].clone(), "constant".into()));
                }
            }
        }
    }
    let [mt, ml, mf] = missing;
    let missing = [(map.time.clone(), mt), (map.length.clone(), ml), (map.force.clone(), mf)]
        .into_iter()
        .filter(|(_, rows)| !rows.is_empty())
        .collect();
    Ok(Record {
        path: path.into(),
        t,
        l,
        f,
        fs,
        extra_names,
        extra: extra_cols,
        skipped,
        notes,
        raw_t,
        missing,
        time_column: map.time.clone(),
        length_column: map.length.clone(),
        force_column: map.force.clone(),
    })
}

/// Replaces NaN by linear interpolation between the nearest finite neighbours (the ends by
/// the nearest finite value); false if there is none.
fn fill_gaps(x: &mut [f64]) -> bool {
    let finite: Vec<usize> = (0..x.len()).filter(|&k| x[k].is_finite()).collect();
    let (Some(&first), Some(&last)) = (finite.first(), finite.last()) else { return false };
    for k in 0..first {
        x[k] = x[first];
    }
    for k in last + 1..x.len() {
        x[k] = x[last];
    }
    for w in finite.windows(2) {
        let (a, b) = (w[0], w[1]);
        for k in a + 1..b {
            x[k] = x[a] + (x[b] - x[a]) * (k - a) as f64 / (b - a) as f64;
        }
    }
    true
}

/// Zero-phase local-polynomial (Savitzky–Golay) differentiation.
#[derive(Debug, Clone, Copy)]
pub struct Differentiator {
    /// window length in seconds (rounded to an odd number of samples)
    pub window_s: f64,
    /// polynomial order (≥ 2 for the second derivative)
    pub order: usize,
}

impl Default for Differentiator {
    /// 15 ms, cubic: passes the 0–50 Hz band of damper work, suppresses sensor noise.
    fn default() -> Self {
        Differentiator { window_s: 0.015, order: 3 }
    }
}

impl Differentiator {
    pub fn window_samples(&self, fs: f64) -> usize {
        let mut w = (self.window_s * fs).round() as usize;
        w = w.max(self.order + 2);
        if w % 2 == 0 {
            w += 1;
        }
        w
    }

    /// First and second derivatives of a uniformly sampled signal. The edges use the first/last
    /// full window, evaluated off-centre, so no sample is lost or padded.
    pub fn derivatives(&self, x: &[f64], fs: f64) -> Result<(Vec<f64>, Vec<f64>), DiffError> {
        if self.order < 2 {
            return Err(DiffError::Order(self.order));
        }
        let w = self.window_samples(fs);
        let n = x.len();
        if n < w {
            return Err(DiffError::TooShort { samples: n, window: w });
        }
        let h = (w / 2) as i64;
        let p = self.order + 1;
        let a = DMatrix::<f64>::from_fn(w, p, |r, c| ((r as i64 - h) as f64).powi(c as i32));
        let pinv = (a.transpose() * &a).try_inverse().ok_or(DiffError::Singular(w))? * a.transpose();
        let dt = 1.0 / fs;
        // Weights of d1 and d2 at offset m from the window centre.
        let weights = |m: f64| -> (Vec<f64>, Vec<f64>) {
            let mut w1 = vec![0.0; w];
            let mut w2 = vec![0.0; w];
            for r in 0..w {
                for k in 1..p {
                    w1[r] += k as f64 * m.powi(k as i32 - 1) * pinv[(k, r)];
                    if k >= 2 {
                        w2[r] += (k * (k - 1)) as f64 * m.powi(k as i32 - 2) * pinv[(k, r)];
                    }
                }
                w1[r] /= dt;
                w2[r] /= dt * dt;
            }
            (w1, w2)
        };
        let (c1, c2) = weights(0.0);
        let mut d1 = vec![0.0; n];
        let mut d2 = vec![0.0; n];
        let hu = h as usize;
        for i in hu..n - hu {
            let win = &x[i - hu..i + hu + 1];
            d1[i] = win.iter().zip(&c1).map(|(a, b)| a * b).sum();
            d2[i] = win.iter().zip(&c2).map(|(a, b)| a * b).sum();
        }
        for i in 0..hu {
            let (e1, e2) = weights(i as f64 - h as f64);
            let win = &x[0..w];
            d1[i] = win.iter().zip(&e1).map(|(a, b)| a * b).sum();
            d2[i] = win.iter().zip(&e2).map(|(a, b)| a * b).sum();
            let j = n - 1 - i;
            let (e1, e2) = weights(h as f64 - i as f64);
            let win = &x[n - w..n];
            d1[j] = win.iter().zip(&e1).map(|(a, b)| a * b).sum();
            d2[j] = win.iter().zip(&e2).map(|(a, b)| a * b).sum();
        }
        Ok((d1, d2))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn derivatives_of_a_cubic_are_exact_everywhere_including_edges() {
        let fs = 1000.0;
        let t: Vec<f64> = (0..300).map(|k| k as f64 / fs).collect();
        let x: Vec<f64> = t.iter().map(|t| 1.0 + 2.0 * t - 3.0 * t * t + 5.0 * t * t * t).collect();
        let (d1, d2) = Differentiator::default().derivatives(&x, fs).unwrap();
        for (k, t) in t.iter().enumerate() {
            assert_relative_eq!(d1[k], 2.0 - 6.0 * t + 15.0 * t * t, epsilon = 1e-6);
            assert_relative_eq!(d2[k], -6.0 + 30.0 * t, epsilon = 1e-4);
        }
    }

    #[test]
    fn derivatives_of_a_10hz_sine_are_accurate() {
        let fs = 1000.0;
        let w = 2.0 * std::f64::consts::PI * 10.0;
        let t: Vec<f64> = (0..2000).map(|k| k as f64 / fs).collect();
        let x: Vec<f64> = t.iter().map(|t| 0.01 * (w * t).sin()).collect();
        let (d1, d2) = Differentiator::default().derivatives(&x, fs).unwrap();
        let vmax = 0.01 * w;
        let amax = 0.01 * w * w;
        let e1 = (0..t.len()).map(|k| (d1[k] - vmax * (w * t[k]).cos()).abs()).fold(0.0, f64::max);
        let e2 = (0..t.len()).map(|k| (d2[k] + amax * (w * t[k]).sin()).abs()).fold(0.0, f64::max);
        assert!(e1 < 0.005 * vmax && e2 < 0.04 * amax, "{} {}", e1 / vmax, e2 / amax);
    }

    fn messy(rows: usize) -> String {
        let mut s = String::from("\"t\",\"D\",\"Y\",\"fs\",\"F\",\n");
        for k in 0..rows {
            let fsv = if k == 0 { "1000" } else { "" };
            // Time printed with too few digits.
            s.push_str(&format!("{:.2},{},{},{fsv},{},\n", k as f64 * 0.001, k as f64 * 0.1, 1.0 + k as f64, 5.0 + k as f64));
        }
        s.push('\n');
        s
    }

    #[test]
    fn a_used_column_named_twice_is_refused_naming_both_places() {
        let text = "t,D,F,D\n0,0,1,5\n0.001,0,2,6\n0.002,0,3,7\n";
        let err = read_csv_from(text.as_bytes(), Path::new("dup.csv"), &map()).unwrap_err();
        let msg = err.to_string();
        assert!(matches!(err, DataError::DuplicateColumn { .. }), "{msg}");
        assert!(msg.contains("column 'D' (the length) more than once (columns 2, 4)"), "{msg}");
    }

    fn map() -> ColumnMap {
        ColumnMap { time: "t".into(), length: "D".into(), force: "F".into(), length_scale: 0.01, ..Default::default() }
    }

    #[test]
    fn reads_a_messy_rig_file_through_the_column_map() {
        let r = read_csv_from(messy(40).as_bytes(), Path::new("rig.csv"), &map()).unwrap();
        assert_eq!(r.len(), 40);
        assert_relative_eq!(r.l[3], 0.003, epsilon = 1e-15);
        assert_eq!(r.extra_names, vec!["Y"]);
        assert_eq!(r.skipped[0].0, "fs");
        // Rate from the span, uniform time base despite the 2-digit stamps.
        assert_relative_eq!(r.fs, 39.0 / 0.04, epsilon = 1e-9);
        assert!(!r.notes.is_empty());
        let r = read_csv_from(messy(40).as_bytes(), Path::new("rig.csv"), &ColumnMap { fs: Some(1000.0), ..map() }).unwrap();
        assert_relative_eq!(r.t[39], 0.039, epsilon = 1e-12);
    }

    #[test]
    fn errors_name_file_line_and_column() {
        let e = read_csv_from(messy(40).as_bytes(), Path::new("rig.csv"), &ColumnMap { force: "Force".into(), ..map() }).unwrap_err();
        assert_eq!(e.to_string(), "rig.csv: no column 'Force' for the force (columns are: t, D, Y, fs, F); choose one with --force");
        let row = "0.00,0.2,3,,7,";
        assert!(messy(40).contains(row));
        let check = |bad: &str, msg: &str| {
            let e = read_csv_from(messy(40).replace(row, bad).as_bytes(), Path::new("rig.csv"), &map()).unwrap_err();
            assert_eq!(e.to_string(), msg);
        };
        check("0.00,0.2,3,,abc,", "rig.csv, line 4: column 'F' is not a number ('abc')");
    }

    #[test]
    fn missing_cells_and_backward_time_are_kept_for_the_screen() {
        let row = "0.00,0.2,3,,7,";
        let read = |bad: &str| read_csv_from(messy(40).replace(row, bad).as_bytes(), Path::new("rig.csv"), &map()).unwrap();
        for (bad, column) in [("0.00,,3,,7,", "D"), ("0.00,NaN,3,,7,", "D"), ("0.00,0.2", "F")] {
            let r = read(bad);
            let (col, rows) = &r.missing[0];
            assert_eq!((col.as_str(), rows.len()), (column, 1), "{bad}");
            assert!(r.l.iter().chain(&r.f).all(|x| x.is_finite()), "filled in");
        }
        let r = read("0.00,,3,,7,");
        // a missing length is interpolated between its neighbours
        let k = r.missing[0].1[0];
        assert!((r.l[k] - 0.5 * (r.l[k - 1] + r.l[k + 1])).abs() < 1e-15);
        let bad = messy(40).replace("0.02,2,21,,25,", "0.00,2,21,,25,");
        let r = read_csv_from(bad.as_bytes(), Path::new("rig.csv"), &map()).unwrap();
        assert!(r.raw_t.windows(2).any(|w| w[1] < w[0]), "the stamps as read go back");
        assert!(r.notes.iter().any(|n| n.contains("median rate")), "{:?}", r.notes);
    }

    #[test]
    fn a_record_with_rows_cut_out_keeps_the_whole_records_rate() {
        let csv = |skip: std::ops::Range<usize>| {
            let mut s = String::from("t,D,F\n");
            for k in (0..3000).filter(|k| !skip.contains(k)) {
                s += &format!("{:.6},{},{}\n", k as f64 * 1e-3, (k as f64 * 0.01).sin(), (k as f64 * 0.013).cos());
            }
            s
        };
        let whole = read_csv_from(csv(0..0).as_bytes(), Path::new("rig.csv"), &map()).unwrap();
        let cut = read_csv_from(csv(1200..1450).as_bytes(), Path::new("rig.csv"), &map()).unwrap();
        // bit for bit: v and a (and every decision after them) are those of the whole record
        assert_eq!(cut.fs.to_bits(), whole.fs.to_bits(), "{} against {}", cut.fs, whole.fs);
        assert!(cut.notes.iter().any(|n| n.contains("250 samples missing")), "{:?}", cut.notes);
    }
}
