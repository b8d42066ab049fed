//! The subcommands of `loli`: their arguments (clap) and what each runs. The binary's `main`
//! parses the command line and calls one of these; the algorithms behind them return typed
//! outcomes and write nothing but through [`crate::report`].

use crate::pipeline::PipelineError;
use crate::pipeline::{self, Kinematic, Prepared, Split};
use crate::record::{self, ColumnMap, Differentiator};
use crate::report::{self, write_json};
use crate::rig::{self, Effects, Excitation, RigConfig, Valve};
use crate::window::{self, WindowScan};
use crate::{bench, idloop, pack as packing, study};
use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use loli_model::features::Feature;
use loli_model::params::Provenance;
use lolimot::{LolimotParams, Termination};
use std::path::{Path, PathBuf};

#[derive(Args)]
pub struct EvalArgs {
    /// the damper parameter file
    #[arg(long)]
    pub params: PathBuf,
    #[arg(long)]
    pub data: PathBuf,
    #[command(flatten)]
    pub data_args: DataArgs,
    /// summary JSON: nrmse, samples, inputs, samples outside the training box
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// the predicted force as CSV (time, v, a, measured and model force)
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// folder for force-time and force-velocity plots
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

/// How to read a rig file (the same on every data-reading command).
#[derive(Args, Clone)]
pub struct DataArgs {
    /// time column
    #[arg(long, default_value = "time_s")]
    pub time: String,
    /// length (displacement) column
    #[arg(long, default_value = "length_m")]
    pub length: String,
    /// force column
    #[arg(long, default_value = "force_N")]
    pub force: String,
    /// factor from the length column's unit to metres (e.g. 0.01 for cm)
    #[arg(long, default_value_t = 1.0)]
    pub length_scale: f64,
    /// factor from the force column's unit to newtons (e.g. 1000 for kN)
    #[arg(long, default_value_t = 1.0)]
    pub force_scale: f64,
    /// sampling rate [Hz]; default: estimated from the time column
    #[arg(long)]
    pub fs: Option<f64>,
    /// window of the local-polynomial differentiation that gives v and a [ms], or `auto`: chosen
    /// by blocked cross-validation of the F(v, a) fit over 5–100 ms
    #[arg(long, default_value = "auto")]
    pub window_ms: String,
    /// a measured velocity column, used instead of the reconstruction from the length
    #[arg(long)]
    pub velocity: Option<String>,
    /// factor from the velocity column's unit to m/s
    #[arg(long, default_value_t = 1.0)]
    pub velocity_scale: f64,
    /// a measured acceleration column, used instead of the reconstruction from the length
    #[arg(long)]
    pub acceleration: Option<String>,
    /// factor from the acceleration column's unit to m/s²
    #[arg(long, default_value_t = 1.0)]
    pub acceleration_scale: f64,
    /// take the record as it is: report what the data-quality screen flags, but leave nothing out
    #[arg(long)]
    pub keep_all: bool,
}

impl DataArgs {
    fn map(&self) -> ColumnMap {
        ColumnMap {
            time: self.time.clone(),
            length: self.length.clone(),
            force: self.force.clone(),
            length_scale: self.length_scale,
            force_scale: self.force_scale,
            fs: self.fs,
        }
    }
    /// The fixed window [ms], or None for `auto`.
    fn window(&self) -> Result<Option<f64>> {
        if self.window_ms.trim().eq_ignore_ascii_case("auto") {
            return Ok(None);
        }
        match self.window_ms.trim().parse::<f64>() {
            Ok(ms) if ms.is_finite() && ms > 0.0 => Ok(Some(ms)),
            _ => bail!("--window-ms '{}' must be `auto` or a positive number of milliseconds", self.window_ms),
        }
    }
    fn read(&self, path: &Path) -> Result<record::Record> {
        finite_flag("--length-scale", self.length_scale)?;
        finite_flag("--force-scale", self.force_scale)?;
        if let Some(fs) = self.fs {
            finite_flag("--fs", fs)?;
        }
        for (col, scale, flag) in [
            (&self.velocity, self.velocity_scale, "--velocity-scale"),
            (&self.acceleration, self.acceleration_scale, "--acceleration-scale"),
        ] {
            if col.is_some() {
                finite_flag(flag, scale)?;
            }
        }
        let r = record::read_csv(path, &self.map())?;
        for n in &r.notes {
            eprintln!("note: {}: {n}", path.display());
        }
        Ok(r)
    }
    /// The record as the fit sees it with the differentiator `diff`.
    fn prepare(&self, r: &record::Record, diff: &Differentiator) -> Result<Prepared, PipelineError> {
        let mut p = Prepared::new(r, diff)?;
        for (which, col, scale) in [
            (Kinematic::Velocity, &self.velocity, self.velocity_scale),
            (Kinematic::Acceleration, &self.acceleration, self.acceleration_scale),
        ] {
            if let Some(c) = col {
                p.use_measured(which, c, scale)?;
            }
        }
        if self.keep_all {
            p.keep_all();
        }
        Ok(p)
    }
    /// Reads and prepares a record; with `auto`, chooses the window on it first. Returns the
    /// window used [ms] and, with `auto`, the scan.
    fn load_scan(&self, path: &Path) -> Result<(Prepared, f64, Option<WindowScan>)> {
        let r = self.read(path)?;
        let (ms, scan) = match self.window()? {
            Some(ms) => (ms, None),
            // both kinematics measured: no window to choose
            None if self.velocity.is_some() && self.acceleration.is_some() => (Differentiator::default().window_s * 1e3, None),
            None => {
                let s = window::choose(&r, &self.prepare(&r, &Differentiator::default())?)?;
                let scan: Vec<String> = s.scan.iter().map(|p| format!("{}: {}", p.window_ms, short(p.nrmse_cv))).collect();
                let flat = s.near_best().map_or(String::new(), |(lo, hi)| {
                    format!(
                        "; {lo}-{hi} ms are within {:.0} % of it: the scan is flat there, the pick between them follows the CV's noise, and the loop's decisions may follow the pick (or give --window-ms)",
                        window::NEAR * 100.0
                    )
                });
                eprintln!(
                    "window: {}: {} ms, chosen by {}-fold blocked cross-validation of F(v, a) (window ms: NRMSE) [{}]{flat}",
                    path.display(),
                    s.window_ms,
                    s.folds,
                    scan.join(", ")
                );
                (s.window_ms, Some(s))
            }
        };
        Ok((self.finish(path, &r, ms)?, ms, scan))
    }
    /// Reads and prepares a record with the window `ms` (a validation record takes the
    /// training record's window).
    fn load_with(&self, path: &Path, ms: f64) -> Result<Prepared> {
        let r = self.read(path)?;
        self.finish(path, &r, ms)
    }
    fn load(&self, path: &Path) -> Result<Prepared> {
        self.load_scan(path).map(|(p, ..)| p)
    }
    fn finish(&self, path: &Path, r: &record::Record, ms: f64) -> Result<Prepared> {
        let p = self.prepare(r, &Differentiator { window_s: ms * 1e-3, ..Default::default() })?;
        for line in p.quality.describe() {
            eprintln!("data quality: {}: {line}", path.display());
        }
        if p.quality.excluded > 0 {
            eprintln!(
                "data quality: {}: {} of {} samples left out (flagged segments ± {} samples; --keep-all keeps them)",
                path.display(),
                p.quality.excluded,
                p.len(),
                p.quality.margin_samples
            );
            p.check_enough()?;
        }
        Ok(p)
    }
}

#[derive(Clone, Copy, ValueEnum)]
pub enum ExcitationArg {
    Training,
    Random,
    Duty,
}

#[derive(Args)]
pub struct RigArgs {
    #[arg(long, value_enum, default_value = "training")]
    pub excitation: ExcitationArg,
    /// duration of the random / duty excitation [s]
    #[arg(long, default_value_t = 20.0)]
    pub duration: f64,
    /// RMS velocity of the random excitation [m/s]
    #[arg(long, default_value_t = 0.15)]
    pub v_rms: f64,
    /// physical effects to switch on: gas, thermal, endstop, friction, delay, semiactive, drift (force-sensor zero drift, 5 N/s)
    #[arg(long, value_delimiter = ',')]
    pub effects: Vec<String>,
    /// with thermal: also write the oil temperature column T_oil
    #[arg(long)]
    pub temperature_column: bool,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// sampling rate [Hz]
    #[arg(long, default_value_t = 1000.0)]
    pub fs: f64,
    /// series stiffness of oil, gas and top mount [N/m] (the rig family: 1e6 by default)
    #[arg(long, default_value_t = 1.0e6)]
    pub k_series: f64,
    /// a linear valve with this damping coefficient [N·s/m] instead of the digressive one
    #[arg(long)]
    pub valve_linear: Option<f64>,
    /// RMS length-sensor noise [m]
    #[arg(long, default_value_t = 10e-6)]
    pub noise_length: f64,
    /// RMS force-sensor noise [N]
    #[arg(long, default_value_t = 5.0)]
    pub noise_force: f64,
    /// output CSV (time_s, length_m, force_N, …)
    #[arg(long, short)]
    pub out: PathBuf,
    /// also write the noise-free truth (v, a, force, internal states)
    #[arg(long)]
    pub truth: Option<PathBuf>,
}

#[derive(Args)]
pub struct ModelArgs {
    /// largest number of local models (the seed: 21)
    #[arg(long, default_value_t = 21)]
    pub models: usize,
    /// validity width factor k_sigma
    #[arg(long, default_value_t = 1.0 / 3.0)]
    pub k_sigma: f64,
    /// ridge on the local slopes
    #[arg(long, default_value_t = 1e-8)]
    pub ridge: f64,
    /// which model to return: the last, the best AICc, or the best on validation data
    #[arg(long, value_enum, default_value = "max-models")]
    pub termination: TermArg,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum TermArg {
    MaxModels,
    Aicc,
    Validation,
}

impl ModelArgs {
    fn params(&self) -> Result<lolimot::ValidLolimotParams> {
        finite_flag("--k-sigma", self.k_sigma)?;
        finite_flag("--ridge", self.ridge)?;
        let t = match self.termination {
            TermArg::MaxModels => Termination::MaxModels,
            TermArg::Aicc => Termination::Aicc,
            TermArg::Validation => Termination::Validation,
        };
        Ok(LolimotParams::new().max_models(self.models).k_sigma(self.k_sigma).ridge(self.ridge).termination(t).check()?)
    }
}

#[derive(Args)]
pub struct TrainArgs {
    #[arg(long)]
    pub data: PathBuf,
    /// separate validation record (same column mapping)
    #[arg(long)]
    pub validate: Option<PathBuf>,
    /// model inputs, e.g. v,a or v,a,l or v,a,Y:lowpass(2.5ms)
    #[arg(long, default_value = "v,a")]
    pub inputs: String,
    #[command(flatten)]
    pub model: ModelArgs,
    #[command(flatten)]
    pub data_args: DataArgs,
    /// parameter file to write
    #[arg(short, long)]
    pub out: PathBuf,
    /// summary JSON: inputs, models, nrmse_train, nrmse_validation, seconds
    #[arg(long)]
    pub json: Option<PathBuf>,
    #[command(flatten)]
    pub car: CarSafeArgs,
}

#[derive(Args, Clone, Copy, Debug)]
pub struct CarSafeArgs {
    /// make the damper well-posed in the quarter car by construction for every wheel of at
    /// least this mass [kg]: of the trees the growth passed, the largest whose whole training
    /// box is proven is kept, and its cost in NRMSE is printed
    #[arg(long, value_name = "M1_KG")]
    pub car_safe: Option<f64>,
    /// the lightest body `--car-safe` covers [kg]
    #[arg(long, value_name = "M2_KG", default_value_t = 300.0)]
    pub car_safe_body: f64,
}

#[derive(Args)]
pub struct StudyArgs {
    #[arg(long)]
    pub data: PathBuf,
    #[arg(long)]
    pub validate: Option<PathBuf>,
    #[arg(long, default_value_t = 21)]
    pub max_models: usize,
    #[command(flatten)]
    pub data_args: DataArgs,
    #[arg(long)]
    pub json: PathBuf,
    /// error-against-splits plot (PNG); time traces go beside it
    #[arg(long)]
    pub plot: PathBuf,
}

#[derive(Args)]
pub struct LoopArgs {
    #[arg(long)]
    pub data: PathBuf,
    #[arg(long)]
    pub validate: Option<PathBuf>,
    #[command(flatten)]
    pub data_args: DataArgs,
    #[arg(long, default_value_t = 21)]
    pub models: usize,
    /// effect-size floor: the smallest relative improvement of the cross-validated NRMSE that
    /// counts as an effect (besides the significance test)
    #[arg(long, default_value_t = idloop::DEFAULT_MIN_GAIN)]
    pub min_gain: f64,
    /// family-wise error rate of the significance test (Bonferroni over the candidates)
    #[arg(long, default_value_t = idloop::DEFAULT_ALPHA)]
    pub alpha: f64,
    /// blocked cross-validation folds of the training part
    #[arg(long, default_value_t = 5)]
    pub folds: usize,
    /// the final model may grow up to this many local models, the count chosen by blocked
    /// K-fold CV over the training part with the one-standard-error rule; 0 keeps --models
    #[arg(long, default_value_t = 240)]
    pub final_models_max: usize,
    /// the most effects the loop adds; the report says when it stopped at this cap rather than
    /// for want of a significant effect
    #[arg(long, default_value_t = idloop::DEFAULT_MAX_EFFECTS)]
    pub max_effects: usize,
    /// offer only candidates the quarter car can close: no lagged or delayed accelerations,
    /// no jerk (without it, the loop selects again this way when the car refuses its model)
    #[arg(long)]
    pub car_closable: bool,
    #[arg(long)]
    pub json: PathBuf,
    /// folder for the report (Markdown), plots and the final parameter file
    #[arg(long)]
    pub report: PathBuf,
    #[command(flatten)]
    pub car: CarSafeArgs,
}

#[derive(Args)]
pub struct PackArgs {
    /// parameter files, comma-separated: the first is the default (damper = 1), the Enumeration
    /// parameter `damper` chooses among them
    #[arg(long, value_delimiter = ',', default_value = "resources/damper.json")]
    pub params: Vec<PathBuf>,
    /// the host's FMU binary (default: libloli_fmu.so next to this executable)
    #[arg(long)]
    pub lib: Option<PathBuf>,
    /// FMI platforms, comma-separated (linux64, win64, aarch64-linux, darwin64, aarch64-darwin;
    /// FMI 3.0 tuples are taken too); default: every one built
    #[arg(long, value_delimiter = ',')]
    pub platforms: Option<Vec<String>>,
    /// FMI versions, comma-separated: 2 writes <model>.fmu (FMI 2.0), 3 writes <model>-fmi3.fmu
    /// (FMI 3.0, co-simulation and Model Exchange, the same binary and parameter files)
    #[arg(long, value_delimiter = ',', default_value = "2,3")]
    pub fmi: Vec<String>,
    #[arg(long, default_value = "out")]
    pub out: PathBuf,
}

#[derive(Args)]
pub struct SweepArgs {
    /// the study file (TOML or JSON): dampers, roads with seeds, speeds, vehicles, duration, design
    pub study: PathBuf,
    /// folder for results.parquet, results.csv, conflict.png, summary.md and the batches' parts
    #[arg(long)]
    pub out: PathBuf,
    /// quarter_car.fmu (default: the study's `fmu`)
    #[arg(long)]
    pub fmu: Option<PathBuf>,
    /// an existing Dask cluster (tcp://HOST:8786); default: a local cluster on this machine's cores
    #[arg(long)]
    pub scheduler: Option<String>,
    /// workers of the local cluster (default: the cores)
    #[arg(long)]
    pub workers: Option<usize>,
    /// benchmark instead: this many runs of the study's points (more road seeds as needed), the
    /// bare FMU loop against 1 and 2 Dask workers (bench.json in --out)
    #[arg(long, value_name = "RUNS")]
    pub bench: Option<usize>,
    /// simulated seconds of a benchmark run
    #[arg(long, default_value_t = 1.0)]
    pub bench_duration: f64,
}

#[derive(Args)]
pub struct BenchArgs {
    /// JSON file for the figures
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// quick run (fewer sizes)
    #[arg(long)]
    pub quick: bool,
    /// also time the whole identification loop against the record's length (10 k … 40 k
    /// samples with --quick, 10 k … 500 k without: minutes)
    #[arg(long = "loop")]
    pub with_loop: bool,
    /// folder with the damper (damper.json) for the quarter-car timing
    #[arg(long, default_value = "resources")]
    pub resources: PathBuf,
}

/// The largest rig record `loli rig` writes (about 2 GB of CSV).
const MAX_RIG_SAMPLES: f64 = 5e7;

/// Whether two paths name one existing file (through links and relative parts).
fn same_file(a: &Path, b: &Path) -> bool {
    match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}

/// An error figure for a log line: four decimals, or three significant digits with an exponent
/// where it is large (a spike of 1e100 in a record printed 101 digits).
fn short(e: f64) -> String {
    if e.is_finite() && e.abs() >= 1e4 {
        format!("{e:.3e}")
    } else {
        format!("{e:.4}")
    }
}

/// Refuses a NaN or infinite numeric flag (clap parses "nan" and "inf" as numbers).
fn finite_flag(flag: &str, v: f64) -> Result<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        bail!("{flag} {v} must be a finite number")
    }
}

fn provenance(data: &Path, extra: &str) -> Provenance {
    Provenance {
        data: Some(data.display().to_string()),
        created: Some(report::now_iso8601()),
        command: Some(std::env::args().collect::<Vec<_>>().join(" ")),
        note: (!extra.is_empty()).then(|| extra.to_string()),
        ..Default::default()
    }
}

fn progress_bar(len: u64, what: &str) -> indicatif::ProgressBar {
    let pb = indicatif::ProgressBar::new(len);
    pb.set_style(indicatif::ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} models").unwrap().progress_chars("=> "));
    pb.set_message(what.to_string());
    pb
}

/// `loli study`
pub fn study(a: StudyArgs) -> Result<()> {
    let (data, window_ms, _) = a.data_args.load_scan(&a.data)?;
    let validate = a.validate.as_ref().map(|p| a.data_args.load_with(p, window_ms)).transpose()?;
    let o = study::run(&data, validate.as_ref(), a.max_models)?;
    for v in &o.variants {
        println!(
            "{:<10} {} models: NRMSE train {:.4}, validation {}",
            v.variant,
            v.model.n_models(),
            v.nrmse_train,
            v.nrmse_validation.map_or("-".into(), |x| format!("{x:.4}"))
        );
    }
    report::study_report::write(&o, &data, &a.json, &a.plot)?;
    println!("wrote {}, {}", a.json.display(), a.plot.display());
    Ok(())
}

/// `loli loop`
pub fn run_loop(a: LoopArgs) -> Result<()> {
    let (data, window_ms, scan) = a.data_args.load_scan(&a.data)?;
    let validate = a.validate.as_ref().map(|p| a.data_args.load_with(p, window_ms)).transpose()?;
    finite_flag("--min-gain", a.min_gain)?;
    finite_flag("--alpha", a.alpha)?;
    if !(a.alpha > 0.0 && a.alpha < 1.0) {
        bail!("--alpha {} must be a significance level in (0, 1)", a.alpha);
    }
    if a.folds < 3 {
        bail!("--folds {} must be at least 3 (a paired test over the folds needs them)", a.folds);
    }
    let opts = idloop::LoopOptions {
        models: a.models,
        min_gain: a.min_gain,
        alpha: a.alpha,
        folds: a.folds,
        final_models_max: (a.final_models_max > 0).then_some(a.final_models_max),
        car_closable: a.car_closable,
        max_effects: a.max_effects,
        ..Default::default()
    };
    // A chosen window was chosen for F(v, a): the loop chooses it again for its final inputs.
    let records = match scan {
        Some(_) => Some((a.data_args.read(&a.data)?, a.validate.as_ref().map(|p| a.data_args.read(p)).transpose()?)),
        None => None,
    };
    let mut prepare = |ms: f64| -> Result<(Prepared, Option<Prepared>)> {
        let (rec, vrec) = records.as_ref().expect("a chosen window has its records");
        let diff = Differentiator { window_s: ms * 1e-3, ..Default::default() };
        let p = a.data_args.prepare(rec, &diff)?;
        p.check_enough()?;
        Ok((p, vrec.as_ref().map(|r| a.data_args.prepare(r, &diff)).transpose()?))
    };
    let window = records.is_some().then_some((window_ms, &mut prepare as idloop::final_stage::Prepare<anyhow::Error>));
    let at = |e: String| anyhow::anyhow!("{}: {e}", a.data.display());
    // with --car-safe the model is made well-posed by construction instead
    let (mut o, refit) = if a.car.car_safe.is_some() {
        idloop::run_with_window(&data, validate.as_ref(), &opts, window)?
    } else {
        idloop::run_for_car(&data, validate.as_ref(), &opts, window, at)?
    };
    // the final model's own records: refitted at another window, or the loop's
    let d = match &refit {
        Some((p, v)) => idloop::loop_data(p, v.as_ref(), &opts),
        None => idloop::loop_data(&data, validate.as_ref(), &opts),
    };
    if let Some(w) = &o.final_window {
        let scan: Vec<String> = w.scan.iter().map(|(ms, e)| format!("{ms}: {}", short(*e))).collect();
        eprintln!(
            "final window: {} ms for the final inputs (selection used {} ms), by {}-fold blocked cross-validation [{}]",
            w.window_ms,
            w.selection_ms,
            opts.folds,
            scan.join(", ")
        );
    }
    let fs = &o.final_stage;
    eprintln!(
        "final stage: {} {} (CV NRMSE {:.4} -> {:.4}, paired p = {:.2e}, folds {})",
        fs.alternative,
        if fs.accepted { "accepted" } else { "rejected: the model after the last effect stays" },
        fs.nrmse_cv_before,
        fs.nrmse_cv_after,
        fs.p_value,
        fs.folds_improved
    );
    if let Some(m1) = a.car.car_safe {
        o.make_car_safe(&d, m1, a.car.car_safe_body).map_err(at)?;
        eprintln!("{}", o.car_safe.as_ref().expect("just made"));
    }
    for text in [o.reselection.as_ref().map(|r| r.describe()), o.car_fallback.as_ref().map(|fb| fb.describe())].into_iter().flatten() {
        eprintln!("in the quarter car: {text}");
    }
    o.test_coverage = o.coverage(&d);
    if let Some(c) = &o.test_coverage {
        eprintln!("test coverage: {c}");
    }
    eprintln!("stop: {}", o.stop.text);
    if let Some(m) = idloop::LoopOutcome::misses(o.final_trained(), &d) {
        eprintln!("what the final model still misses: {m}");
    }
    let final_ms = if refit.is_some() { o.final_window.as_ref().map_or(window_ms, |w| w.window_ms) } else { window_ms };
    o.window_ms = Some(final_ms);
    o.window_scan = scan.as_ref().map(|s| s.scan.clone());
    let mut prov = provenance(&a.data, "");
    prov.window_ms = Some(final_ms);
    let final_data = refit.as_ref().map(|(p, v)| (p, v.as_ref()));
    let json = report::loop_report::write(&o, &data, validate.as_ref(), &opts, prov, &a.report, final_data)?;
    if let Some(s) = &scan {
        report::plot_window_scan(s, &a.report.join("window_scan.png"))?;
    }
    write_json(&a.json, &json)?;
    if let Some(c) = json.get("coupling") {
        let c: crate::coupling::Coupling = serde_json::from_value(c.clone()).expect("the coupling written above");
        println!("{c}");
    }
    println!(
        "baseline F(v, a): validation NRMSE {:.4}; effects found: [{}]; final F({}) with {} local models: validation NRMSE {:.4} ({:.1} s) -> {}",
        o.baseline.nrmse_validation,
        o.effect_names().join(", "),
        o.final_model.inputs.join(", "),
        o.final_trained().fitted.model().n_models(),
        o.final_model.nrmse_validation,
        o.seconds.total,
        a.report.join("report.md").display()
    );
    Ok(())
}

/// `loli bench`
pub fn bench(a: BenchArgs) -> Result<()> {
    println!("LOLIMOT, 2 inputs, 21 local models (threads: {})", rayon::current_num_threads());
    let o = bench::run(a.quick, a.with_loop, &a.resources);
    for r in &o.training {
        println!(
            "  N = {:>8}: median {:.4} s, min {:.4} s of {}  ({:.2} µs per sample)",
            r.n,
            r.seconds,
            r.min_seconds,
            r.repetitions,
            r.seconds / r.n as f64 * 1e6
        );
    }
    println!("  time ∝ N^{:.2} (least squares over all sizes)", o.scaling_exponent);
    match (&o.quarter_car, &o.quarter_car_error) {
        (Some(q), _) => println!(
            "quarter car ({}-model damper, through the FMI layer): {:.3e} internal steps/s (adaptive, 1 ms communication steps), Newton iterations mean {:.2}, max {}",
            q.local_models, q.internal_steps_per_second, q.newton_mean, q.newton_max
        ),
        (None, e) => println!("quarter car: {}", e.as_deref().unwrap_or("not timed")),
    }
    for r in &o.loop_scaling {
        let s = &r.seconds;
        println!(
            "identification loop, {:>7} samples: {:.1} s (ranking {:.1}, acceptance {:.1}, final stage {:.1}), {} effects, {} final local models, test NRMSE {:.4}",
            r.samples, s.total, s.ranking, s.acceptance, s.final_stage, r.effects, r.final_models, r.nrmse_test
        );
    }
    if let Some(e) = o.loop_exponent {
        println!("  loop time ∝ N^{e:.2} (least squares over the sizes)");
    }
    for r in &o.deep_fits {
        println!(
            "deep fit, {} inputs, {} samples, {} local models: {:.3} s, every loss anew after each split {:.3} s ({:.2}×), {}",
            r.inputs,
            r.samples,
            r.models,
            r.seconds,
            r.eager_seconds,
            r.eager_seconds / r.seconds,
            if r.same_tree { "the same tree" } else { "A DIFFERENT TREE" }
        );
    }
    for c in &o.certify {
        println!("well-posedness proof, {:>6} models: {:.4} s, {} boxes, certified bound {:.4}", c.models, c.seconds, c.boxes, c.bound);
    }
    for r in &o.scaling {
        println!(
            "quarter car, {} inputs × {:>4} models: init {:.3} s, guarantee {}, {:.4} s per simulated s ({:.1}× the 2 × 21), certificate {:.0} % of the run, {} solves, at most {} blended models on a line",
            r.inputs,
            r.models,
            r.init_seconds,
            r.guarantee,
            r.seconds_per_simulated_second,
            r.ratio_to_smallest,
            100.0 * r.certificate_share,
            r.solves,
            r.line_models
        );
    }
    if let Some(f) = &o.integrators {
        for r in &f.rows {
            println!(
                "quarter car {} Hz, {}: z1 error {:.1e}, {} steps, {:.4} s, real-time factor {:.0}, energy balance {:.1e}",
                r.road_frequency, r.mode, r.z1_error, r.internal_steps, r.seconds, r.real_time_factor, r.energy_balance
            );
        }
        println!(
            "damper evaluation {:.0} ns -> fixed-RK4 bound {:.2e} steps/s; a 2 s delay feature costs x{:.2}",
            f.eval_seconds * 1e9,
            f.fixed_eval_bound_steps_per_second,
            f.delay_feature_time_ratio
        );
    }
    if let Some(w) = &o.window_scan {
        println!(
            "window scan (--window-ms auto, {} samples): {:.4} s against {:.4} s for one training: x{:.2} (chose {} ms)",
            w.samples, w.scan_seconds, w.training_seconds, w.ratio, w.chosen_ms
        );
    }
    if let Some(p) = a.json {
        write_json(&p, &o)?;
    }
    Ok(())
}

/// `loli rig`
pub fn rig(a: RigArgs) -> Result<()> {
    let mut fx = Effects::default();
    for e in &a.effects {
        if let Err(expected) = fx.enable(e) {
            bail!("--effects: unknown effect '{e}' (expected {expected})");
        }
    }
    fx.temperature_column = a.temperature_column;
    if !(a.fs.is_finite() && a.fs > 0.0) {
        bail!("--fs {} must be a positive rate in Hz", a.fs);
    }
    if !(a.duration.is_finite() && a.duration > 0.0) {
        bail!("--duration {} must be a positive time in s", a.duration);
    }
    finite_flag("--v-rms", a.v_rms)?;
    // The record lives in memory (ten internal substeps a sample): size it before allocating.
    let duration = if matches!(a.excitation, ExcitationArg::Training) { 40.0 } else { a.duration };
    let samples = duration * a.fs;
    if samples > MAX_RIG_SAMPLES {
        bail!("--duration {duration} s at --fs {} Hz is {samples:.3e} samples; at most {MAX_RIG_SAMPLES:e} are written", a.fs);
    }
    for (flag, x) in [("--k-series", a.k_series), ("--valve-linear", a.valve_linear.unwrap_or(1.0))] {
        if !(x.is_finite() && x > 0.0) {
            bail!("{flag} {x} must be a positive number");
        }
    }
    for (flag, x) in [("--noise-length", a.noise_length), ("--noise-force", a.noise_force)] {
        if !(x.is_finite() && x >= 0.0) {
            bail!("{flag} {x} must be a non-negative RMS value");
        }
    }
    let cfg = RigConfig {
        fs: a.fs,
        effects: fx,
        seed: a.seed,
        k_series: a.k_series,
        valve: a.valve_linear.map(Valve::linear).unwrap_or_default(),
        noise_length: a.noise_length,
        noise_force: a.noise_force,
        ..Default::default()
    };
    let ex = match a.excitation {
        ExcitationArg::Training => Excitation::Training,
        ExcitationArg::Random => Excitation::Random { duration: a.duration, v_rms: a.v_rms },
        ExcitationArg::Duty => Excitation::Duty { duration: a.duration },
    };
    let out = rig::simulate(&cfg, ex);
    let extra: Vec<(&str, &[f64])> = out.columns.iter().map(|(n, c)| (n.as_str(), c.as_slice())).collect();
    report::write_csv(&a.out, &out.t, &out.l, &out.f, &extra)?;
    println!("wrote {} ({} samples, {:.1} s at {} Hz)", a.out.display(), out.t.len(), out.t.last().unwrap_or(&0.0), a.fs);
    if let Some(tp) = a.truth {
        let mut cols: Vec<(&str, &[f64])> = vec![("v_true", &out.v_true), ("a_true", &out.a_true), ("force_true", &out.f_true)];
        cols.extend(out.states.iter().map(|(n, c)| (n.as_str(), c.as_slice())));
        report::write_csv(&tp, &out.t, &out.l, &out.f_true, &cols)?;
        println!("wrote {}", tp.display());
    }
    Ok(())
}

/// The summary `loli train --json` writes.
#[derive(serde::Serialize)]
pub struct TrainSummary<'a> {
    pub inputs: Vec<String>,
    pub models: usize,
    pub nrmse_train: f64,
    pub nrmse_validation: Option<f64>,
    pub seconds: f64,
    pub params: PathBuf,
    pub data_quality: &'a [crate::quality::Flag],
    pub data_quality_excluded: usize,
    pub window_ms: f64,
    pub window_scan: Option<&'a [window::ScanPoint]>,
    /// how the damper couples into the quarter car
    pub coupling: crate::coupling::Coupling,
    /// what `--car-safe` did: the guarantee's masses and its cost
    #[serde(skip_serializing_if = "Option::is_none")]
    pub car_safe: Option<crate::coupling::CarSafe>,
    /// where the validation record leaves the training record's ranges (see [`crate::coverage`])
    #[serde(skip_serializing_if = "Option::is_none")]
    pub validation_coverage: Option<crate::coverage::Coverage>,
    /// where the error gathers on the validation record (see [`crate::misses`])
    #[serde(skip_serializing_if = "Option::is_none")]
    pub validation_misses: Option<crate::misses::Misses>,
}

/// `loli train`
pub fn train(a: TrainArgs) -> Result<()> {
    let features: Vec<Feature> = pipeline::parse_inputs(&a.inputs)?;
    let params = a.model.params()?;
    if matches!(a.model.termination, TermArg::Validation) && a.validate.is_none() {
        bail!("--termination validation needs a validation record: give --validate FILE");
    }
    for input in [Some(&a.data), a.validate.as_ref()].into_iter().flatten() {
        if same_file(input, &a.out) {
            bail!("-o {} is the data file {}: it would be overwritten", a.out.display(), input.display());
        }
    }
    let (data, window_ms, scan) = a.data_args.load_scan(&a.data)?;
    data.check_features(&features)?;
    let validation = match &a.validate {
        Some(p) => {
            let v = a.data_args.load_with(p, window_ms)?;
            v.check_features(&features)?;
            Some(v)
        }
        None => None,
    };
    let split = match &validation {
        Some(v) => Split::two(&data, v, &features),
        None => Split::train_only(&data, &features),
    };
    let start = std::time::Instant::now();
    let pb = progress_bar(params.max_models() as u64, "training");
    let trained = pipeline::train(&split, &features, &params, |m| pb.set_position(m as u64))?;
    pb.finish_and_clear();
    let seconds = start.elapsed().as_secs_f64();
    let mut prov = provenance(&a.data, "");
    prov.window_ms = Some(window_ms);
    let mut file = trained.params_file(prov);
    // Write only what the FMUs will load.
    let mut damper = file.to_damper(&a.out)?;
    let mut car_safe = None;
    if let Some(m1) = a.car.car_safe {
        let test = split.has_validation().then_some((split.val_x.as_slice(), split.val_y.as_slice()));
        let (safe, r) =
            crate::coupling::make_safe(&damper, &trained.fitted, (&split.train_x, &split.train_y), test, m1, a.car.car_safe_body)
                .map_err(|e| anyhow::anyhow!("{}: {e}", a.out.display()))?;
        (damper, file) = (safe.clone(), safe.file);
        car_safe = Some(r);
    }
    report::write_atomic(&a.out, file.to_json().as_bytes())?;
    let names: Vec<String> = features.iter().map(|f| f.to_string()).collect();
    println!(
        "F({}) with {} local models: NRMSE train {:.4}, validation {}  ({:.2} s) -> {}",
        names.join(", "),
        trained.fitted.model().n_models(),
        trained.nrmse_train,
        trained.nrmse_validation.map_or("-".into(), |v| format!("{v:.4}")),
        seconds,
        a.out.display()
    );
    if let Some(r) = &car_safe {
        println!("{r}");
    }
    let coupling = crate::coupling::check(&damper, Some(&split.train_x));
    println!("{coupling}");
    let coverage = validation.as_ref().and_then(|v| {
        let signals = crate::coverage::Coverage::signals(&features);
        crate::coverage::Coverage::of_split(&damper.model, &signals, &Split::two(&data, v, &signals))
    });
    if let Some(c) = &coverage {
        println!("validation coverage: {}", c.describe("validation", "the validation record"));
    }
    let misses = validation.as_ref().and_then(|v| {
        let signals = crate::coverage::Coverage::signals(&features);
        crate::misses::Misses::of_split(&damper.model, &signals, &Split::two(&data, v, &signals), v.fs)
    });
    if let Some(m) = &misses {
        println!("what it misses on the validation record: {m}");
    }
    if let Some(j) = a.json {
        let summary = TrainSummary {
            inputs: names,
            models: damper.model.n_models(),
            nrmse_train: car_safe.as_ref().map_or(trained.nrmse_train, |r| r.nrmse_train_after),
            nrmse_validation: car_safe.as_ref().map_or(trained.nrmse_validation, |r| r.nrmse_test_after),
            seconds,
            params: a.out.clone(),
            data_quality: &data.quality.flags,
            data_quality_excluded: data.quality.excluded,
            window_ms,
            window_scan: scan.as_ref().map(|s| s.scan.as_slice()),
            coupling,
            car_safe,
            validation_coverage: coverage,
            validation_misses: misses,
        };
        write_json(&j, &summary)?;
        if let Some(s) = &scan {
            let plot = j.with_extension("window_scan.png");
            report::plot_window_scan(s, &plot)?;
        }
    }
    Ok(())
}

/// The repository folder that holds this executable's build (target/release/loli → the root).
fn repo_root() -> Option<PathBuf> {
    let exe = std::env::current_exe().ok()?;
    exe.ancestors().skip(1).find(|d| d.join("scripts/sweep.py").is_file()).map(Path::to_path_buf)
}

/// `loli sweep`: the study runs on Dask, which is Python's; this hands it to the engine
/// (`scripts/sweep.py`) in the project's venv, with the exit code passed on.
pub fn sweep(a: SweepArgs) -> Result<()> {
    let root = repo_root().context("cannot find scripts/sweep.py above this executable (run the loli built in this repository)")?;
    let python = std::env::var_os("LOLI_PYTHON").map(PathBuf::from).unwrap_or_else(|| root.join(".venv/bin/python"));
    if !python.is_file() {
        anyhow::bail!("{}: no Python venv; `bash scripts/setup.sh` makes it (or set LOLI_PYTHON)", python.display());
    }
    let mut cmd = std::process::Command::new(&python);
    cmd.arg(root.join("scripts/sweep.py")).arg(&a.study).arg("--out").arg(&a.out);
    if let Some(f) = &a.fmu {
        cmd.arg("--fmu").arg(f);
    }
    if let Some(s) = &a.scheduler {
        cmd.arg("--scheduler").arg(s);
    }
    if let Some(w) = a.workers {
        cmd.arg("--workers").arg(w.to_string());
    }
    if let Some(n) = a.bench {
        cmd.arg("--bench").arg(n.to_string()).arg("--bench-duration").arg(a.bench_duration.to_string());
    }
    // On Unix the engine takes this process's place: Ctrl-C reaches it alone, it writes what it
    // has and says how to resume, and its exit code is the command's.
    #[cfg(unix)]
    {
        use std::os::unix::process::CommandExt;
        let err = cmd.exec();
        Err(err).with_context(|| format!("cannot run {}", python.display()))
    }
    #[cfg(not(unix))]
    {
        let status = cmd.status().with_context(|| format!("cannot run {}", python.display()))?;
        if !status.success() {
            anyhow::bail!("the sweep ended with {status}");
        }
        Ok(())
    }
}

/// `loli pack`
pub fn pack(a: PackArgs) -> Result<()> {
    let lib = match a.lib {
        Some(l) => l,
        None => packing::default_library()
            .with_context(|| format!("cannot find {} next to loli; build with `cargo build --release` or give --lib", packing::LIBRARY))?,
    };
    let bins = packing::binaries(&lib, a.platforms.as_deref())?;
    let versions = a.fmi.iter().map(|v| packing::Fmi::parse(v)).collect::<Result<Vec<_>, _>>()?;
    for p in packing::pack(&bins, &a.params, &a.out, &versions)? {
        println!("wrote {}", p.display());
    }
    for p in &a.params {
        let damper = loli_model::params::Damper::load(p)?;
        println!("{}: {}", p.display(), crate::coupling::check(&damper, None));
    }
    for b in &bins {
        println!("  binaries/{}: {}", b.name(), b.path.display());
    }
    Ok(())
}

/// `loli eval`
pub fn eval(a: EvalArgs) -> Result<()> {
    let damper = loli_model::params::Damper::load(&a.params)?;
    // the window the model was trained with, unless one is given
    let data = match (a.data_args.window()?, damper.file.provenance.window_ms) {
        (None, Some(ms)) => a.data_args.load_with(&a.data, ms)?,
        _ => a.data_args.load(&a.data)?,
    };
    let o = crate::eval::run(&damper, &data)?;
    report::write_eval(&o, &data, a.csv.as_deref(), a.plot.as_deref())?;
    if let Some(j) = &a.json {
        write_json(j, &o)?;
    }
    println!(
        "F({}) with {} local models on {}: NRMSE {:.4} over {} samples ({} outside the training box), {:.4} over the {} clean segments",
        o.inputs.join(", "),
        o.local_models,
        o.data,
        o.nrmse,
        o.samples,
        o.outside_box,
        o.nrmse_clean,
        o.segments.len()
    );
    if let Some(m) = &o.misses {
        println!("what it misses: {m}");
    }
    Ok(())
}
