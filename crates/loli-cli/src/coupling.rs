//! How a damper couples into the quarter car, told when the damper is made (`train`, `loop`)
//! and when it is packed: the user learns whether the car will run it, and for which masses,
//! before the car fails to initialize. The quarter car's implicit acceleration has a unique
//! root while 1 + μ·∂F/∂a > 0, μ = 1/m1 + 1/m2; so the figure that decides is the smallest
//! ∂F/∂a, over the model's training box (certified) and over the data it was trained on.

use loli_model::features::{Base, Transform};
use loli_model::params::Damper;
use loli_model::quarter_car::{box_budget, Guarantee, QcParams, QuarterCar, MIN_MARGIN};
use loli_model::wellposed;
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
    let (guarantee, certificate) = match QuarterCar::new(p, damper.clone()) {
        Ok(qc) => {
            let g = match qc.guarantee() {
                Guarantee::Explicit => "explicit",
                Guarantee::Box => "box",
                Guarantee::PerSolve(_) => "per solve",
            };
            (g.to_string(), qc.certificate().cloned())
        }
        Err(e) => (format!("refused: {e}"), ia.map(|ia| wellposed::certify_within(m, ia, mu, MIN_MARGIN, box_budget(&damper.features)))),
    };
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
    }
}

impl fmt::Display for Coupling {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let kg = |m: Option<f64>| {
            m.map_or("no wheel mass".into(), |m| if m == 0.0 { "any wheel mass".into() } else { format!("m1 ≥ {m:.1} kg") })
        };
        write!(f, "quarter car at m1 = {} kg, m2 = {} kg: {}", self.m1, self.m2, self.guarantee)?;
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

#[cfg(test)]
mod tests {
    use super::*;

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
