//! The candidate inputs of a round: every signal the record offers, raw and through the
//! transforms that model memory, and what each one means physically.

use super::outcome::Kind;
use super::stats::variance;
use crate::pipeline::Prepared;
use loli_model::features::{Base, Feature, Transform};
use loli_model::params::fmu_input_for;

/// The constants of the dynamic variants, each on a grid relative to the record.
pub(crate) struct Grids {
    /// delay and low-pass time constants [s] (at least two samples)
    pub taus: Vec<f64>,
    /// Dahl travel constants [m]
    pub travels: Vec<f64>,
    /// cooling time constants [s]
    pub cooling: Vec<f64>,
}

impl Grids {
    pub fn new(data: &Prepared, split_at: usize, opts: &super::LoopOptions) -> Self {
        let stroke = rms_stroke(data, split_at);
        let span = data.t[split_at.min(data.len()) - 1] - data.t[0];
        Grids {
            taus: opts.taus.iter().copied().filter(|&t| t >= 2.0 / data.fs).collect(),
            travels: opts.travels.iter().map(|f| f * stroke).filter(|x| *x > 0.0).collect(),
            cooling: opts.cooling.iter().map(|f| f * span).filter(|t| *t > 0.0).collect(),
        }
    }
}

/// RMS deviation of the length over the kept training rows [m].
fn rms_stroke(d: &Prepared, split_at: usize) -> f64 {
    let l: Vec<f64> = (0..split_at).filter(|&k| d.kept(k)).map(|k| d.l[k]).collect();
    variance(&l).sqrt()
}

/// Every candidate of a round. Every signal may come back through another transform (a
/// second lag of the same control column, a Dahl lag beside a time lag of the sign): only
/// the exact features in use are left out. The FMUs have one input per external kind (u, T):
/// a second control column has no home.
pub(crate) fn all(data: &Prepared, g: &Grids, current: &[Feature], ext_used: &[(String, &str)]) -> Vec<Feature> {
    let mut bases = vec![Base::L, Base::Time, Base::Energy, Base::VSign, Base::Travel, Base::Jerk];
    bases.extend(data.ext_names.iter().map(|n| Base::External(n.clone())));
    bases.retain(|b| match b {
        Base::External(name) => !ext_used.iter().any(|(col, input)| col != name && *input == fmu_input_for(name)),
        _ => true,
    });
    let mut out: Vec<Feature> = bases.iter().flat_map(|b| variants(b, &g.taus)).collect();
    // Kinematic memory: v and a lagged or delayed, the signature of internal relaxation (a
    // series compliance), scored beside friction so the two explanations compete.
    for b in [Base::V, Base::A] {
        for &t in &g.taus {
            out.push(Feature { base: b.clone(), transform: Transform::Lowpass(t) });
            out.push(Feature { base: b.clone(), transform: Transform::Delay(t) });
        }
    }
    // The velocity sign lagged over travel (Dahl): a yield force that builds up over a stroke
    // length after each reversal, whatever the speed — MR fluid and seal friction.
    out.extend(g.travels.iter().map(|&x| Feature { base: Base::VSign, transform: Transform::Dahl(x) }));
    out.extend(heat_candidates(g));
    out.retain(|f| !current.contains(f));
    out
}

/// The heat held in the oil against Newton cooling: thermal fade when the record is long
/// against the cooling time, where raw energy would let the oil heat without bound.
pub(crate) fn heat_candidates(g: &Grids) -> impl Iterator<Item = Feature> + '_ {
    g.cooling.iter().map(|&t| Feature { base: Base::Energy, transform: Transform::Leak(t) })
}

fn variants(b: &Base, taus: &[f64]) -> Vec<Feature> {
    let mut v = vec![Feature::raw(b.clone())];
    // dynamic variants make no sense for signals that are slow by construction
    if !matches!(b, Base::Time | Base::Energy) {
        for &t in taus {
            v.push(Feature { base: b.clone(), transform: Transform::Lowpass(t) });
            v.push(Feature { base: b.clone(), transform: Transform::Delay(t) });
        }
    }
    v
}

/// The physical kind of an effect, from its signal.
pub fn kind_of(f: &Feature) -> Kind {
    match &f.base {
        Base::L => Kind::Position,
        Base::Energy => Kind::Thermal,
        Base::Time => Kind::Drift,
        Base::VSign | Base::Travel => Kind::Friction,
        Base::V | Base::A => Kind::Compliance,
        Base::External(n) => {
            if fmu_input_for(n) == "T" {
                Kind::Temperature
            } else {
                Kind::Control
            }
        }
        // F(t) ≈ g(v(t − τ)) = g − τ·g′·a + τ²/2·(g″·a² + g′·ȷ) …: a jerk term is the second
        // order of a force lagging the kinematics, a relaxation like the memory terms.
        Base::Jerk => Kind::Compliance,
    }
}

/// What an accepted effect means, for the report.
pub(crate) fn describe(f: &Feature) -> String {
    let what = match &f.base {
        Base::L => "position-dependent force (gas spring, end stop): the force depends on the damper length".to_string(),
        Base::Energy => "thermal fade: the force drifts with the dissipated energy (oil heating)".into(),
        Base::Time => "slow drift over the record: an offset growing in time, as a sensor's zero drift gives".into(),
        Base::VSign => "Coulomb-like friction".into(),
        Base::Travel => "seal friction with pre-sliding: the force depends on the travel since the last reversal".into(),
        Base::Jerk => "internal relaxation, second order: the force depends on the jerk, as a force lagging the kinematics does to second order in its lag (series compliance)".into(),
        Base::External(n) => {
            if fmu_input_for(n) == "T" {
                format!("temperature dependence through the measured column '{n}' (FMU input T)")
            } else {
                format!("the force depends on the measured column '{n}' (a control or field signal; FMU input u)")
            }
        }
        Base::V | Base::A => {
            "internal relaxation: the force lags the kinematics, as a damper with a series compliance (Maxwell) does".into()
        }
    };
    match (&f.base, f.transform) {
        (Base::V | Base::A, Transform::Lowpass(t)) => format!("{what}; relaxation time {:.2} ms, ≈ c/k of the series compliance", t * 1e3),
        (Base::V | Base::A, Transform::Delay(t)) => format!("{what}; lag {:.2} ms, ≈ c/k of the series compliance", t * 1e3),
        (_, Transform::Raw) => what,
        (_, Transform::Leak(t)) => format!(
            "thermal fade: the force drifts with the heat held in the oil, the dissipated energy cooling with time constant {t:.1} s (Newton cooling)"
        ),
        (_, Transform::Lowpass(t)) => format!("{what}, acting through a first-order lag of {:.2} ms", t * 1e3),
        (_, Transform::Delay(t)) => format!("{what}, delayed by {:.2} ms", t * 1e3),
        (_, Transform::Dahl(x)) => format!(
            "{what}, building up over {:.3} mm of travel after each reversal whatever the speed (Dahl pre-sliding: a yield force with hysteresis)",
            x * 1e3
        ),
    }
}
