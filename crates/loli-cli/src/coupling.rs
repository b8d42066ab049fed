//! How a damper couples into the quarter car, told when the damper is made (`train`, `loop`)
//! and when it is packed: the user learns whether the car will run it, and for which masses,
//! before the car fails to initialize. The quarter car's implicit acceleration has a unique
//! root while 1 + μ·∂F/∂a > 0, μ = 1/m1 + 1/m2; so the figure that decides is the smallest
//! ∂F/∂a, over the model's training box (certified) and over the data it was trained on.

use loli_model::features::{Base, Feature, Transform};
use loli_model::params::{Damper, ParamsFile};
use loli_model::quarter_car::{box_budget, Guarantee, QcParams, QuarterCar, MIN_MARGIN};
use loli_model::wellposed::{self, Budget};
use serde::{Deserialize, Serialize};
use std::fmt;

/// The coupling figures of one damper.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Coupling {
    /// the quarter car's default masses, where `guarantee` is stated
    pub m1: f64,
    pub m2: f64,
    /// "explicit", "box" (proven over the whole box at initialization), "per solve" (proven at
    /// every solve along the acceleration), or the refusal the car would give
    pub guarantee: String,
    /// certified lower bound of ∂F/∂a over the training box [N·s²/m] (None: none within the
    /// initialization's budget, or F does not depend on a), and the smallest value found, with
    /// its point
    pub dfda_box_bound: Option<f64>,
    pub dfda_box_worst: Option<f64>,
    pub worst_point: Vec<(String, f64)>,
    /// training samples near that point (inside ±1.5 σ of the local model that weighs most
    /// there): few or none means the slope there is the model's guess, not the data's
    pub samples_near_worst: Option<usize>,
    /// the lightest wheel, at m2, for which the whole box is proven well-posed (None: none is)
    pub min_wheel_mass_box: Option<f64>,
    /// the smallest ∂F/∂a over the training samples, and the lightest wheel that keeps every
    /// one of them well-posed
    pub dfda_data_min: Option<f64>,
    pub min_wheel_mass_data: Option<f64>,
    /// the car at its default masses driven over its default road for [`DRIVE_S`]: "runs", or
    /// where and why it stops (a proof is about one instant; a damper whose inputs remember the
    /// solved acceleration — its delays, its jerk — closes a loop through time that the rig,
    /// which imposes the motion, never closed, and that loop may grow)
    #[serde(default)]
    pub drive: String,
    /// the inputs that remember the solved acceleration (named when the drive stops)
    #[serde(default)]
    pub feedback_inputs: Vec<String>,
}

/// How long the coupling check drives the car [s]: the loops it catches grow within tenths of
/// a second (a delay of milliseconds, a gain above one), and a check costs at most about a
/// second at the slowest per-solve proof met.
pub const DRIVE_S: f64 = 2.0;

/// Drives `qc` over its road for [`DRIVE_S`] at 1 ms communication steps: "runs", or the time
/// and the error where it stops, or where the motion leaves the model's training box by more
/// than the box's own width in some input (a car that grows without bound stays finite for
/// seconds; a road rougher than the rig's leaves the box by less).
fn drive(mut qc: QuarterCar) -> String {
    let h = 1e-3;
    let steps = (DRIVE_S / h).round() as usize;
    for k in 0..steps {
        if let Err(e) = qc.advance(h) {
            return format!("stops at t = {:.3} s: {e}", qc.state.t);
        }
        if k % 10 == 9 || k + 1 == steps {
            let Ok(o) = qc.outputs() else { continue };
            let x = qc.model_inputs(o.l_ddot);
            let m = &qc.damper.model;
            for (j, f) in qc.damper.features.iter().enumerate() {
                let (lo, hi) = (m.lo()[j], m.hi()[j]);
                let w = hi - lo;
                if !(x[j] >= lo - w && x[j] <= hi + w) {
                    return format!(
                        "diverges: at t = {:.3} s the input {f} = {:.4e} {} is more than the training range [{lo:.4e}, {hi:.4e}] away from it",
                        qc.state.t,
                        x[j],
                        f.unit()
                    );
                }
            }
        }
    }
    "runs".into()
}

/// Whether a model input remembers the solved acceleration (a delayed or lagged l̈, the jerk):
/// in the car it closes a loop through time that the rig, which imposed the motion, never did.
pub fn feeds_acceleration_back(f: &Feature) -> bool {
    (f.base == Base::A && f.transform != Transform::Raw) || f.base == Base::Jerk
}

/// The lightest wheel at body mass m2 for which 1 + μ·D > MIN_MARGIN (None: no wheel mass).
fn min_wheel(d: f64, m2: f64) -> Option<f64> {
    if !d.is_finite() {
        return None;
    }
    if d >= 0.0 {
        return Some(0.0);
    }
    let mu_max = (1.0 - MIN_MARGIN) / -d;
    (mu_max > 1.0 / m2).then(|| 1.0 / (mu_max - 1.0 / m2))
}

/// The coupling of `damper`; `samples` are its training inputs, one column per model input.
pub fn check(damper: &Damper, samples: Option<&[Vec<f64>]>) -> Coupling {
    let p = QcParams::default();
    let (m1, m2) = (p.m1, p.m2);
    let m = &damper.model;
    let ia = damper.features.iter().position(|f| f.base == Base::A && f.transform == Transform::Raw);
    let mu = 1.0 / m1 + 1.0 / m2;
    // the car's own box proof, or, where it refuses, the same proof run here for its figures
    let (guarantee, certificate, drive) = match QuarterCar::new(p, damper.clone()) {
        Ok(qc) => {
            let g = match qc.guarantee() {
                Guarantee::Explicit => "explicit",
                Guarantee::Box => "box",
                Guarantee::PerSolve(_) => "per solve",
            };
            let c = qc.certificate().cloned();
            (g.to_string(), c, drive(qc))
        }
        Err(e) => (
            format!("refused: {e}"),
            ia.map(|ia| wellposed::certify_within(m, ia, mu, MIN_MARGIN, box_budget(&damper.features))),
            "not run: refused at initialization".into(),
        ),
    };
    let feedback_inputs = damper.features.iter().filter(|f| feeds_acceleration_back(f)).map(|f| f.to_string()).collect();
    let (mut bound, mut worst, mut point) = (f64::INFINITY, f64::INFINITY, Vec::new());
    if let Some(c) = &certificate {
        bound = (c.bound - 1.0) / mu;
        worst = (c.worst - 1.0) / mu;
        point = damper.features.iter().zip(&c.worst_point).map(|(f, x)| (f.to_string(), *x)).collect();
    }
    let (mut data_min, mut near) = (None, None);
    if let (Some(cols), Some(ia)) = (samples, ia) {
        let d = m.n_inputs();
        let n = cols.first().map_or(0, |c| c.len());
        let mut g = vec![0.0; d];
        let mut x = vec![0.0; d];
        let mut lowest = f64::INFINITY;
        for i in 0..n {
            for j in 0..d {
                x[j] = cols[j][i];
            }
            m.eval_grad(&x, &mut g);
            lowest = lowest.min(g[ia]);
        }
        data_min = (n > 0).then_some(lowest);
        if point.len() == d {
            let xw: Vec<f64> = point.iter().map(|p| p.1).collect();
            let phi = m.validities(&xw);
            let k = (0..phi.len()).max_by(|&a, &b| phi[a].total_cmp(&phi[b])).unwrap_or(0);
            let lm = &m.locals()[k];
            let zw: Vec<f64> = (0..d).map(|j| (xw[j] - m.lo()[j]) / (m.hi()[j] - m.lo()[j])).collect();
            let count = (0..n)
                .filter(|&i| (0..d).all(|j| ((cols[j][i] - m.lo()[j]) / (m.hi()[j] - m.lo()[j]) - zw[j]).abs() <= 1.5 * lm.sigma[j]))
                .count();
            near = Some(count);
        }
    }
    Coupling {
        m1,
        m2,
        guarantee,
        dfda_box_bound: bound.is_finite().then_some(bound),
        dfda_box_worst: worst.is_finite().then_some(worst),
        worst_point: point,
        samples_near_worst: near,
        min_wheel_mass_box: min_wheel(bound, m2),
        dfda_data_min: data_min,
        min_wheel_mass_data: data_min.and_then(|d| min_wheel(d, m2)),
        drive,
        feedback_inputs,
    }
}

impl Coupling {
    /// Whether the car runs the damper over its default road.
    pub fn runs(&self) -> bool {
        self.drive == "runs"
    }
}

impl fmt::Display for Coupling {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let kg = |m: Option<f64>| {
            m.map_or("no wheel mass".into(), |m| if m == 0.0 { "any wheel mass".into() } else { format!("m1 ≥ {m:.1} kg") })
        };
        write!(f, "quarter car at m1 = {} kg, m2 = {} kg: {}", self.m1, self.m2, self.guarantee)?;
        if !self.drive.is_empty() && !self.drive.starts_with("not run") {
            write!(f, "; over {DRIVE_S} s of its default road it {}", self.drive)?;
            if !self.runs() && !self.feedback_inputs.is_empty() {
                write!(
                    f,
                    " — the inputs [{}] feed the solved acceleration back into the force, a loop the rig that imposed the motion never closed; a model without them (`--inputs`, or the loop's effects before them) may run",
                    self.feedback_inputs.join(", ")
                )?;
            }
        }
        if self.worst_point.is_empty() {
            return Ok(());
        }
        let at: Vec<String> = self.worst_point.iter().map(|(n, x)| format!("{n} = {x:.4e}")).collect();
        write!(
            f,
            "; over the training box ∂F/∂a ≥ {} N·s²/m certified ({} proven), lowest found {:.1} at [{}]",
            self.dfda_box_bound.map_or("(no bound within the budget)".into(), |b| format!("{b:.1}")),
            kg(self.min_wheel_mass_box),
            self.dfda_box_worst.unwrap_or(f64::NAN),
            at.join(", ")
        )?;
        if let Some(n) = self.samples_near_worst {
            write!(f, " with {n} training samples near it")?;
        }
        if let Some(d) = self.dfda_data_min {
            write!(f, "; over the training data ∂F/∂a ≥ {d:.1} ({} keeps every sample well-posed)", kg(self.min_wheel_mass_data))?;
        }
        Ok(())
    }
}

/// What `--car-safe` did to a damper (see [`make_safe`]).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CarSafe {
    /// the lightest wheel and body the damper is made safe for [kg]
    pub m1: f64,
    pub m2: f64,
    pub models_before: usize,
    pub models_after: usize,
    /// box certificates run
    pub proofs: usize,
    /// the certified lower bound of 1 + μ·∂F/∂a over the whole training box afterwards (None:
    /// F does not depend on a)
    pub margin_bound: Option<f64>,
    /// the force NRMSE on the training data, and on the test (validation) record where one was
    /// given, before and after: the cost of the guarantee
    pub nrmse_train_before: f64,
    pub nrmse_train_after: f64,
    pub nrmse_test_before: Option<f64>,
    pub nrmse_test_after: Option<f64>,
    pub seconds: f64,
}

impl fmt::Display for CarSafe {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "car-safe for m1 ≥ {:.1} kg, m2 ≥ {:.1} kg: {} → {} local models ({} proofs), 1 + μ·∂F/∂a ≥ {} proven over the whole training box; NRMSE train {:.4} → {:.4}{} ({:.2} s)",
            self.m1,
            self.m2,
            self.models_before,
            self.models_after,
            self.proofs,
            self.margin_bound.map_or("1 (F does not depend on a)".into(), |b| format!("{b:.4}")),
            self.nrmse_train_before,
            self.nrmse_train_after,
            match (self.nrmse_test_before, self.nrmse_test_after) {
                (Some(b), Some(a)) => format!(", test {b:.4} → {a:.4}"),
                _ => String::new(),
            },
            self.seconds
        )
    }
}

/// Makes `damper` well-posed in the quarter car for every wheel of at least `m1` and body of at
/// least `m2` by construction: of the trees its growth `fitted` passed through (the tree at m
/// local models is the one a fit to m returns), the largest is kept whose box certificate (the
/// car's own, at the largest μ) proves 1 + μ·∂F/∂a > MIN_MARGIN over the whole training box.
/// The counts are scanned down from the damper's in steps of a sixteenth, then up one by one
/// from the first proven count to the last before a refusal. Undoing the last splits, not
/// refitting, because the ill-posed corners are those of small local models with little data
/// (merging such a model into its neighbours and refitting was tried: the blend of a wide and
/// a narrow Gaussian next to each other is what bends ∂F/∂a, and it took the default family's
/// tree to one model). `(x, y)`: the training data (columns in the damper's input order),
/// and `test` a test record, for the cost. Fails only where even one local model is not well-posed, with the figures.
pub fn make_safe(
    damper: &Damper,
    fitted: &lolimot::Fitted,
    (x, y): (&[Vec<f64>], &[f64]),
    test: Option<(&[Vec<f64>], &[f64])>,
    m1: f64,
    m2: f64,
) -> Result<(Damper, CarSafe), String> {
    if !(m1 > 0.0 && m2 > 0.0 && m1.is_finite() && m2.is_finite()) {
        return Err(format!("--car-safe needs positive, finite masses, got m1 = {m1} kg, m2 = {m2} kg"));
    }
    let start = std::time::Instant::now();
    let on = |m: &loli_model::model::LoliModel, (x, y): (&[Vec<f64>], &[f64])| {
        lolimot::nrmse(y, &lolimot::predict(m, &x.iter().map(|c| c.as_slice()).collect::<Vec<_>>()))
    };
    let fit_nrmse = |m: &loli_model::model::LoliModel| on(m, (x, y));
    let before = fit_nrmse(&damper.model);
    let ia = damper.features.iter().position(|f| f.base == Base::A && f.transform == Transform::Raw);
    let mu = 1.0 / m1 + 1.0 / m2;
    let n0 = damper.model.n_models();
    let (mut model, mut bound, mut proofs) = (damper.model.clone(), None, 0);
    if let Some(ia) = ia {
        let mut prove = |m: usize| {
            proofs += 1;
            let model = fitted.model_at(m).unwrap_or_else(|| damper.model.clone());
            // a tenth of the car's box budget: a count this short proof does not settle counts
            // as refused, which makes the choice more cautious, never unsound
            let full = box_budget(&damper.features);
            let c = wellposed::prove_within(&model, ia, mu, MIN_MARGIN, Budget { boxes: full.boxes / 10, work: full.work / 10.0 });
            (c, model)
        };
        let step = (n0 / 16).max(1);
        let (mut m, mut refused) = (n0, None);
        let proven = loop {
            let (c, mm) = prove(m);
            if c.proven {
                break (c, mm);
            }
            if m == 1 {
                let at = names_at(damper, &c.worst_point);
                return Err(format!(
                    "the damper cannot be made well-posed for m1 = {m1} kg, m2 = {m2} kg: even its first local model gives 1 + μ·∂F/∂a = {:.4} at [{}] (it must exceed {MIN_MARGIN}): its ∂F/∂a = {:.4e} N·s²/m, these masses need more than {:.4e}",
                    c.worst,
                    at.join(", "),
                    (c.worst - 1.0) / mu,
                    -(1.0 - MIN_MARGIN) / mu
                ));
            }
            refused = Some(m);
            m = m.saturating_sub(step).max(1);
        };
        let (mut c, mut mm) = proven;
        for up in m + 1..refused.unwrap_or(m + 1) {
            let (c2, m2) = prove(up);
            if !c2.proven {
                break;
            }
            (c, mm) = (c2, m2);
        }
        bound = Some(c.bound);
        model = mm;
    }
    let mut file = ParamsFile::from_model(&damper.features, &model, damper.file.k_sigma, damper.file.provenance.clone());
    let (train_after, test_after) = (fit_nrmse(&model), test.map(|t| on(&model, t)));
    file.provenance.nrmse_train = Some(train_after);
    if test_after.is_some() {
        file.provenance.nrmse_validation = test_after;
    }
    let out = file.to_damper(std::path::Path::new("(car-safe model)")).map_err(|e| e.to_string())?;
    // the bound to report: the car's own proof at those masses (refined, and cached for the car
    // that runs this damper next)
    if ia.is_some() {
        let car = QuarterCar::new(QcParams { m1, m2, ..Default::default() }, out.clone()).map_err(|e| e.to_string())?;
        bound = car.certificate().map(|c| c.bound).or(bound);
    }
    let safe = CarSafe {
        m1,
        m2,
        models_before: n0,
        models_after: model.n_models(),
        proofs,
        margin_bound: bound,
        nrmse_train_before: before,
        nrmse_train_after: train_after,
        nrmse_test_before: test.map(|t| on(&damper.model, t)),
        nrmse_test_after: test_after,
        seconds: start.elapsed().as_secs_f64(),
    };
    Ok((out, safe))
}

fn names_at(damper: &Damper, x: &[f64]) -> Vec<String> {
    damper.features.iter().zip(x).map(|(f, v)| format!("{f} = {v:.4e}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// F = c·v + c_d·l̈(t − 5 ms): the car's l̈ then follows l̈(t) ≈ −μ·c_d·l̈(t − 5 ms) + …, which
    /// grows past μ·c_d = 1 whatever the step, and settles below it.
    fn delayed_acceleration_damper(c_d: f64) -> Damper {
        use loli_model::features::Feature;
        use loli_model::model::{LocalModel, LoliModel};
        use loli_model::params::Provenance;
        let (lo, hi) = (vec![-2.0, -200.0, -200.0], vec![2.0, 200.0, 200.0]);
        let (c, w_ad) = (1500.0, c_d * 400.0);
        let w0 = c * lo[0] + c_d * lo[2];
        let model =
            LoliModel::new(lo, hi, vec![LocalModel { centre: vec![0.5; 3], sigma: vec![0.33; 3], weights: vec![w0, c * 4.0, 0.0, w_ad] }])
                .unwrap();
        let features: Vec<Feature> = ["v", "a", "a:delay(5ms)"].iter().map(|f| Feature::parse(f).unwrap()).collect();
        ParamsFile::from_model(&features, &model, 0.33, Provenance::default()).to_damper(std::path::Path::new("t")).unwrap()
    }

    /// The car is driven, not only proven: a delayed-acceleration loop of gain 2.3 is well-posed
    /// at every instant (∂F/∂a = 0) and still stops within the drive, with the input named;
    /// at gain 0.28 it runs.
    #[test]
    fn a_damper_whose_inputs_feed_the_acceleration_back_is_driven_and_told() {
        let mu = 1.0 / QcParams::default().m1 + 1.0 / QcParams::default().m2;
        let unstable = check(&delayed_acceleration_damper(2.3 / mu), None);
        assert!(!unstable.runs() && unstable.drive.starts_with("diverges: at t = "), "{unstable}");
        assert_eq!(unstable.feedback_inputs, vec!["a:delay(5ms)".to_string()]);
        assert!(unstable.to_string().contains("feed the solved acceleration back"), "{unstable}");
        let stable = check(&delayed_acceleration_damper(0.28 / mu), None);
        assert!(stable.runs(), "{stable}");
    }

    #[test]
    fn the_lightest_wheel_is_where_the_margin_meets_its_floor() {
        // D = −10 N·s²/m: 1 − 10 μ > MIN_MARGIN ⇔ μ < (1 − MIN_MARGIN)/10
        let m1 = min_wheel(-10.0, 300.0).unwrap();
        let mu = 1.0 / m1 + 1.0 / 300.0;
        assert!((1.0 - 10.0 * mu - MIN_MARGIN).abs() < 1e-12, "{m1}");
        assert_eq!(min_wheel(5.0, 300.0), Some(0.0));
        // a slope so negative that even an infinite wheel leaves the body alone too light
        assert_eq!(min_wheel(-1000.0, 300.0), None);
        assert_eq!(min_wheel(f64::NEG_INFINITY, 300.0), None);
    }
}

#[cfg(test)]
mod on_files {
    use super::*;
    use loli_model::quarter_car::QcError;
    use std::path::Path;

    #[test]
    fn the_lightest_wheel_it_names_initializes_and_a_much_lighter_one_is_refused() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../resources/damper.json");
        let damper = Damper::load(&path).unwrap();
        let c = check(&damper, None);
        assert_eq!(c.guarantee, "box");
        let m1 = c.min_wheel_mass_box.expect("the default damper is proven for some wheel");
        let (lo, worst) = (c.dfda_box_bound.unwrap(), c.dfda_box_worst.unwrap());
        assert!(lo <= worst && worst < 0.0, "{c}");
        // just above the lightest wheel the car initializes; where even the slope found (not
        // only the bound) breaks the margin floor, it refuses, naming the masses
        let at = |m1: f64| QuarterCar::new(QcParams { m1, ..Default::default() }, damper.clone());
        assert!(at(1.01 * m1).is_ok(), "{c}");
        let breaking = 1.0 / ((1.0 - MIN_MARGIN) / -worst - 1.0 / c.m2);
        match at(0.9 * breaking) {
            Err(QcError::IllPosed { m1: got, .. }) => assert_eq!(got, 0.9 * breaking),
            other => panic!("expected a refusal at m1 = {}: {other:?}", 0.9 * breaking),
        }
        assert!(c.to_string().contains(&format!("m1 ≥ {m1:.1} kg proven")), "{c}");
    }
}
