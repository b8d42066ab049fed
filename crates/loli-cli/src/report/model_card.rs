//! What travels inside each FMU for a person: `documentation/index.html` (the model card),
//! `model.png` (the force–velocity map) and the licences of the crates in the binary.

use super::plot::{self, Series};
use super::ReportError;
use loli_model::features::{Base, Transform};
use loli_model::params::Damper;
use loli_model::quarter_car::{Guarantee, QcParams, QuarterCar};
use std::fmt::Write as _;
use std::path::Path;

/// One packed damper, as the card shows it.
pub struct DamperCard<'a> {
    pub value: i32,
    pub item: &'a str,
    pub resource: &'a str,
    pub source: &'a Path,
    pub damper: &'a Damper,
}

pub struct Card<'a> {
    pub model: &'a str,
    /// the model description as packed
    pub xml: &'a str,
    pub date: &'a str,
    /// "FMI 2.0" or "FMI 3.0"
    pub fmi: &'a str,
    pub platforms: Vec<&'a str>,
    pub dampers: Vec<DamperCard<'a>>,
    pub licenses: &'a [(String, Vec<u8>)],
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// F over the training box's velocities at a few accelerations, the other inputs at the
/// middle of their box: the map a user checks first.
pub fn force_map(damper: &Damper) -> Vec<(String, Vec<(f64, f64)>)> {
    let inputs = &damper.file.inputs;
    let raw = |b: Base| damper.features.iter().position(|f| f.base == b && f.transform == Transform::Raw);
    let mid: Vec<f64> = inputs.iter().map(|i| 0.5 * (i.lo + i.hi)).collect();
    let Some(iv) = raw(Base::V) else { return Vec::new() };
    let (vlo, vhi) = (inputs[iv].lo, inputs[iv].hi);
    let accs: Vec<Option<f64>> = match raw(Base::A) {
        Some(ia) => [-0.5, 0.0, 0.5].iter().map(|s| Some(s * inputs[ia].hi.abs().max(inputs[ia].lo.abs()))).collect(),
        None => vec![None],
    };
    let ia = raw(Base::A);
    accs.iter()
        .map(|a| {
            let pts = (0..=200)
                .map(|k| {
                    let v = vlo + (vhi - vlo) * k as f64 / 200.0;
                    let mut x = mid.clone();
                    x[iv] = v;
                    if let (Some(i), Some(a)) = (ia, a) {
                        x[i] = *a;
                    }
                    (v, damper.model.eval(&x))
                })
                .collect();
            (a.map_or("F(v)".to_string(), |a| format!("a = {a:.1} m/s²")), pts)
        })
        .collect()
}

/// `model.png`: drawn beside `out` under a temporary name, read, removed.
pub fn force_map_png(damper: &Damper, out: &Path) -> Result<Vec<u8>, ReportError> {
    std::fs::create_dir_all(out).map_err(|source| ReportError::Write { path: out.into(), source })?;
    let tmp = out.join(format!(".model-{}.png", std::process::id()));
    let map = force_map(damper);
    let series: Vec<Series> = map.iter().map(|(name, pts)| Series { name: name.clone(), points: pts, dots: false }).collect();
    plot::panels(&tmp, 480, &[("Damper force map", "v [m/s]", "F [N]", series)])?;
    let bytes = std::fs::read(&tmp).map_err(|source| ReportError::Write { path: tmp.clone(), source });
    let _ = std::fs::remove_file(&tmp);
    bytes
}

fn fmt(x: Option<f64>) -> String {
    x.map_or("–".into(), |v| format!("{v:.4}"))
}

/// The model card: provenance, the inputs and their boxes, the model's size and accuracy, the
/// effects beyond F(v, a), the well-posedness bound and every variable.
pub fn html(card: &Card) -> String {
    let mut h = String::new();
    let title = format!("{} — LOLI damper FMU", card.model);
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{}</title>\n<style>\
body{{font-family:sans-serif;max-width:60em;margin:2em auto;padding:0 1em;color:#222}}\
table{{border-collapse:collapse;margin:.5em 0 1.5em}}td,th{{border:1px solid #bbb;padding:.2em .5em;text-align:left;font-size:90%}}\
th{{background:#eee}}code{{background:#f4f4f4}}</style></head><body>\n<h1>{}</h1>\n",
        esc(&title),
        esc(&title)
    );
    let _ = writeln!(
        h,
        "<p>A shock-absorber force model F(v, a, …) identified by LOLIMOT (local linear neuro-fuzzy model tree) from rig \
         data, packed by <code>loli pack</code> on {}. {}, co-simulation and Model Exchange; binaries: {}.</p>",
        esc(card.date),
        esc(card.fmi),
        esc(&card.platforms.join(", "))
    );
    if card.model == "quarter_car" {
        h.push_str(
            "<p>The quarter car (wheel mass m1 on the tyre k1, body mass m2 on the spring k2 and the damper) solves the \
             damper's implicit relative acceleration by Newton iteration at every evaluation.</p>\n",
        );
    }
    h.push_str("<h2>Packed dampers</h2>\n<p>The Enumeration parameter <code>damper</code> chooses one; a non-empty <code>parameterFile</code> wins over it. The output <code>damper_fingerprint</code> tells which one runs.</p>\n");
    for d in &card.dampers {
        let f = &d.damper.file;
        let p = &f.provenance;
        let _ = writeln!(
            h,
            "<h3 id=\"damper-{}\">damper = {} ({}): <code>resources/{}</code></h3>\n<table>\
<tr><th>fingerprint</th><td>{}</td></tr><tr><th>packed from</th><td>{}</td></tr>\
<tr><th>training data</th><td>{}</td></tr><tr><th>trained</th><td>{}</td></tr><tr><th>command</th><td><code>{}</code></td></tr>\
<tr><th>local models</th><td>{}</td></tr><tr><th>NRMSE training</th><td>{}</td></tr><tr><th>NRMSE validation</th><td>{}</td></tr>",
            d.value,
            d.value,
            esc(d.item),
            esc(d.resource),
            f.fingerprint31(),
            esc(&d.source.display().to_string()),
            esc(p.data.as_deref().unwrap_or("not recorded")),
            esc(p.created.as_deref().unwrap_or("not recorded")),
            esc(p.command.as_deref().unwrap_or("not recorded")),
            d.damper.model.n_models(),
            fmt(p.nrmse_train),
            fmt(p.nrmse_validation),
        );
        if let Some(n) = &p.note {
            let _ = writeln!(h, "<tr><th>note</th><td>{}</td></tr>", esc(n));
        }
        let bound = QuarterCar::new(QcParams::default(), d.damper.clone());
        let wp = match &bound {
            Ok(qc) => match (qc.guarantee(), qc.certificate()) {
                (Guarantee::Box, Some(c)) => format!(
                    "1 + μ·∂F/∂a ≥ {:.4} over the training box, certified ({} boxes), for the default masses m1 = {} kg, m2 = {} kg",
                    c.bound, c.boxes, qc.p.m1, qc.p.m2
                ),
                (Guarantee::PerSolve(_), Some(c)) => format!(
                    "proven at every solve along the acceleration, for the default masses m1 = {} kg, m2 = {} kg: the derived and memory inputs make a product box with combinations no trajectory reaches (1 + μ·∂F/∂a falls to {:.4} there), so the quarter car proves 1 + μ·∂F/∂a > 0 (a unique root) over the whole acceleration range at each solve's own inputs (on the exact line of each solve, before Newton runs) and refuses a solve where it cannot",
                    qc.p.m1, qc.p.m2, c.worst
                ),
                _ => "F does not depend on the acceleration: the equation is explicit".into(),
            },
            Err(e) => format!("not well-posed at the default masses: {e}"),
        };
        let _ = writeln!(h, "<tr><th>well-posedness</th><td>{}</td></tr></table>", esc(&wp));
        h.push_str("<table><tr><th>model input</th><th>meaning</th><th>unit</th><th>training box</th></tr>\n");
        for (spec, feat) in f.inputs.iter().zip(&d.damper.features) {
            let _ = writeln!(
                h,
                "<tr><td><code>{}</code></td><td>{}</td><td>{}</td><td>[{:.4}, {:.4}]</td></tr>",
                esc(&spec.name),
                esc(&feat.describe()),
                esc(&spec.unit),
                spec.lo,
                spec.hi
            );
        }
        h.push_str("</table>\n");
        let effects: Vec<String> = d
            .damper
            .features
            .iter()
            .filter(|f| !(f.transform == Transform::Raw && matches!(f.base, Base::V | Base::A)))
            .map(|f| format!("<li><code>{}</code>: {}</li>", esc(&f.to_string()), esc(&f.describe())))
            .collect();
        if effects.is_empty() {
            h.push_str("<p>Effects beyond F(v, a): none.</p>\n");
        } else {
            let _ = writeln!(h, "<p>Effects beyond F(v, a), added by the identification loop:</p><ul>{}</ul>", effects.join(""));
        }
    }
    h.push_str("<h2>Variables</h2>\n<table><tr><th>name</th><th>causality</th><th>variability</th><th>type</th><th>unit</th><th>start</th><th>min</th><th>max</th><th>description</th></tr>\n");
    if let Ok(doc) = roxmltree::Document::parse(card.xml) {
        let types: std::collections::HashMap<&str, roxmltree::Node> = doc
            .descendants()
            .filter(|n| n.has_tag_name("SimpleType"))
            .filter_map(|n| Some((n.attribute("name")?, n.children().find(|c| c.is_element())?)))
            .collect();
        for sv in doc.descendants().filter(|n| n.has_tag_name("ScalarVariable")) {
            let Some(ty) = sv.children().find(|n| n.is_element()) else { continue };
            let declared = ty.attribute("declaredType").and_then(|d| types.get(d));
            let attr = |a: &str| ty.attribute(a).or_else(|| declared.and_then(|d| d.attribute(a))).unwrap_or("");
            let kind = match ty.attribute("declaredType") {
                Some(d) if ty.has_tag_name("Enumeration") => format!("Enumeration {d}"),
                _ => ty.tag_name().name().to_string(),
            };
            let _ = writeln!(
                h,
                "<tr><td><code>{}</code></td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                esc(sv.attribute("name").unwrap_or("")),
                esc(sv.attribute("causality").unwrap_or("local")),
                esc(sv.attribute("variability").unwrap_or("continuous")),
                esc(&kind),
                esc(attr("unit")),
                esc(attr("start")),
                esc(attr("min")),
                esc(attr("max")),
                esc(sv.attribute("description").unwrap_or(""))
            );
        }
    }
    h.push_str("</table>\n<h2>Licences</h2>\n<p>The binary links these crates; their licence texts are in <code>documentation/licenses/</code>.</p>\n<table><tr><th>crate</th><th>version</th><th>licence</th></tr>\n");
    if let Some((_, index)) = card.licenses.iter().find(|(n, _)| n == "index.tsv") {
        for line in String::from_utf8_lossy(index).lines().skip(1) {
            let cols: Vec<&str> = line.split('\t').collect();
            if cols.len() >= 3 {
                let _ = writeln!(h, "<tr><td>{}</td><td>{}</td><td>{}</td></tr>", esc(cols[0]), esc(cols[1]), esc(cols[2]));
            }
        }
    }
    h.push_str("</table>\n</body></html>\n");
    h
}
