//! A proof, not a sample: a certified lower bound of the well-posedness margin
//! m(x) = 1 + μ·∂F/∂a over the whole training box of a LOLI model.
//!
//! In scaled coordinates, with normalized validities φ_i, local outputs y_i(z) and
//! g_i = −(z_a − c_ia)/σ_ia² (so that ∂φ_i/∂z_a = φ_i (g_i − Σ_k φ_k g_k)), the margin is a
//! weighted mean over pairs of local models,
//!
//! m = Σ_i Σ_k φ_i φ_k t_ik,   t_ik = 1 + κ/2 · (w_ia + w_ka + (g_i − g_k)(y_i − y_k)),
//!
//! κ = μ/(hi_a − lo_a). On a sub-box every factor has an exact interval (the Gaussians are
//! monotone per axis, g and y are affine), so the margin is bounded below by the smallest weighted
//! mean that the weight intervals allow: a fractional knapsack that fills the lightest weights
//! first onto the lowest t. Branch and bound refines the box with the lowest bound until the bound
//! meets the worst margin evaluated at a box centre, or finds a point below the threshold.
//!
//! Only models whose Gaussian can matter on a box are visited (a k-d tree over the centres finds
//! them); the rest are lumped, with a global floor of t, into a weight below e^−36 of the largest.

use crate::line::{lowest_mean, normalized_bounds, Line, Proof};
use crate::model::LoliModel;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// Exponent gap below which a model's validity is lumped with the negligible rest.
const CUT: f64 = 36.0;
/// Models per k-d tree leaf.
const LEAF: usize = 8;
/// Above this many models that matter on a box, its bound is not worth the O(n²) pairs: the
/// box is split first.
const MAX_ACTIVE: usize = 64;

/// The outcome of [`certify`].
#[derive(Debug, Clone, PartialEq)]
pub struct Certificate {
    /// a lower bound of the margin that holds at every point of the box
    pub bound: f64,
    /// the smallest margin evaluated (at the centre of a refined box)
    pub worst: f64,
    /// where `worst` was found, in physical units (one value per model input)
    pub worst_point: Vec<f64>,
    /// boxes examined
    pub boxes: usize,
    /// `bound` > the threshold: the implicit equation has a unique root over the whole box
    pub proven: bool,
}

#[derive(Debug)]
struct Node {
    /// bounding box of the centres in this node
    cmin: Vec<f64>,
    cmax: Vec<f64>,
    /// largest width per axis in this node
    smax: Vec<f64>,
    /// models perm[start..end]
    start: usize,
    end: usize,
    children: Option<(usize, usize)>,
}

/// Centres, widths and weights in flat arrays, and a k-d tree over the centres.
#[derive(Debug)]
struct Index {
    d: usize,
    m: LoliModel,
    perm: Vec<usize>,
    nodes: Vec<Node>,
}

impl Index {
    fn new(m: &LoliModel) -> Self {
        let d = m.n_inputs();
        let mut ix = Index { d, m: m.clone(), perm: (0..m.n_models()).collect(), nodes: Vec::new() };
        ix.build(0, m.n_models());
        ix
    }

    fn build(&mut self, start: usize, end: usize) -> usize {
        let d = self.d;
        let locals = self.m.locals();
        let mut cmin = vec![f64::INFINITY; d];
        let mut cmax = vec![f64::NEG_INFINITY; d];
        let mut smax = vec![0.0f64; d];
        for &i in &self.perm[start..end] {
            for j in 0..d {
                cmin[j] = cmin[j].min(locals[i].centre[j]);
                cmax[j] = cmax[j].max(locals[i].centre[j]);
                smax[j] = smax[j].max(locals[i].sigma[j]);
            }
        }
        let id = self.nodes.len();
        self.nodes.push(Node { cmin: cmin.clone(), cmax: cmax.clone(), smax, start, end, children: None });
        if end - start > LEAF {
            let axis = (0..d).max_by(|&a, &b| (cmax[a] - cmin[a]).total_cmp(&(cmax[b] - cmin[b]))).unwrap_or(0);
            let mid = (start + end) / 2;
            self.perm[start..end].select_nth_unstable_by(mid - start, |&a, &b| locals[a].centre[axis].total_cmp(&locals[b].centre[axis]));
            let l = self.build(start, mid);
            let r = self.build(mid, end);
            self.nodes[id].children = Some((l, r));
        }
        id
    }

    /// Upper bound of any model's exponent in node `n` over the box.
    fn node_hi(&self, n: &Node, zl: &[f64], zh: &[f64]) -> f64 {
        let mut e = 0.0;
        for j in 0..self.d {
            let dist = (n.cmin[j] - zh[j]).max(zl[j] - n.cmax[j]).max(0.0);
            e += (dist / n.smax[j]).powi(2);
        }
        -0.5 * e
    }

    /// (min, max) of model i's exponent over the box.
    fn exponents(&self, i: usize, zl: &[f64], zh: &[f64]) -> (f64, f64) {
        let lm = &self.m.locals()[i];
        let (mut lo, mut hi) = (0.0, 0.0);
        for j in 0..self.d {
            let c = lm.centre[j];
            let near = (c - zh[j]).max(zl[j] - c).max(0.0);
            let far = (c - zl[j]).abs().max((zh[j] - c).abs());
            let s2 = lm.sigma[j] * lm.sigma[j];
            hi += near * near / s2;
            lo += far * far / s2;
        }
        (-0.5 * lo, -0.5 * hi)
    }

    /// Depth-first over the tree: `prune(node bound)` skips a node (it is told the node's
    /// upper exponent bound and its size), `leaf(model)` sees every model of the rest.
    fn walk(&self, zl: &[f64], zh: &[f64], mut prune: impl FnMut(f64, usize) -> bool, mut leaf: impl FnMut(usize)) {
        let mut stack = vec![0usize];
        while let Some(n) = stack.pop() {
            let node = &self.nodes[n];
            if prune(self.node_hi(node, zl, zh), node.end - node.start) {
                continue;
            }
            match node.children {
                Some((l, r)) => {
                    stack.push(l);
                    stack.push(r);
                }
                None => self.perm[node.start..node.end].iter().for_each(|&i| leaf(i)),
            }
        }
    }

    /// The largest guaranteed exponent E* = max_i min_box e_i, found with pruning.
    fn best_floor(&self, zl: &[f64], zh: &[f64]) -> f64 {
        let best = std::cell::Cell::new(f64::NEG_INFINITY);
        self.walk(zl, zh, |hi, _| hi <= best.get(), |i| best.set(best.get().max(self.exponents(i, zl, zh).0)));
        best.get()
    }

    /// Models whose exponent can come within CUT of E*, with their exponent intervals; and the
    /// summed upper validity (relative to e^E*) of all the others.
    fn active(&self, zl: &[f64], zh: &[f64], e_star: f64) -> (Vec<(usize, f64, f64)>, f64) {
        let mut out = Vec::new();
        let rest = std::cell::Cell::new(0.0);
        let prune = |hi: f64, count: usize| {
            let far = hi < e_star - CUT;
            if far {
                rest.set(rest.get() + count as f64 * (hi - e_star).exp());
            }
            far
        };
        self.walk(zl, zh, prune, |i| {
            let (lo, hi) = self.exponents(i, zl, zh);
            if hi < e_star - CUT {
                rest.set(rest.get() + (hi - e_star).exp());
            } else {
                out.push((i, lo - e_star, hi - e_star));
            }
        });
        (out, rest.get())
    }
}

/// Interval of an affine function w0 + Σ w_j z_j over the box.
fn affine(w0: f64, w: impl Iterator<Item = f64>, zl: &[f64], zh: &[f64]) -> (f64, f64) {
    let (mut lo, mut hi) = (w0, w0);
    for (j, wj) in w.enumerate() {
        let (a, b) = (wj * zl[j], wj * zh[j]);
        lo += a.min(b);
        hi += a.max(b);
    }
    (lo, hi)
}

fn mul(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    let p = [a.0 * b.0, a.0 * b.1, a.1 * b.0, a.1 * b.1];
    (p.iter().cloned().fold(f64::INFINITY, f64::min), p.iter().cloned().fold(f64::NEG_INFINITY, f64::max))
}

#[derive(Debug)]
struct Problem {
    ix: Index,
    a: usize,
    kappa: f64,
    /// lower bound of t over every pair and the whole box (for the lumped negligible models)
    t_floor: f64,
}

/// A box with its bound and its centre's margin.
struct Cell {
    zl: Vec<f64>,
    zh: Vec<f64>,
    bound: f64,
}

impl PartialEq for Cell {
    fn eq(&self, o: &Self) -> bool {
        self.bound == o.bound
    }
}
impl Eq for Cell {}
impl PartialOrd for Cell {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Cell {
    /// The heap pops the lowest bound first.
    fn cmp(&self, o: &Self) -> Ordering {
        o.bound.total_cmp(&self.bound)
    }
}

impl Problem {
    /// (lower bound over the box, margin at its centre, work: the pairs weighed).
    /// `shift`: added to z where the local models are evaluated (not the Gaussians): an input
    /// outside the box sits on its edge for the validities and extrapolates linearly.
    fn bound(&self, zl: &[f64], zh: &[f64], shift: &[f64]) -> (f64, f64, f64) {
        let locals = self.ix.m.locals();
        let a = self.a;
        let e_star = self.ix.best_floor(zl, zh);
        let (mut act, mut rest) = self.ix.active(zl, zh, e_star);
        let zc: Vec<f64> = zl.iter().zip(zh).map(|(l, h)| 0.5 * (l + h)).collect();
        let centre = self.point_margin(&zc, &act, shift);
        if act.len() > MAX_ACTIVE {
            // Beyond MAX_ACTIVE the models that can weigh least are lumped with the negligible
            // rest (their validity at its upper bound, their pairs at the global floor of t): a
            // bound that stays sound, and tightens as the box shrinks, where in many inputs
            // wide local models all overlap and no box would ever hold few enough of them.
            act.sort_by(|x, y| y.2.total_cmp(&x.2));
            for &(_, _, hi) in &act[MAX_ACTIVE..] {
                rest += hi.exp();
            }
            act.truncate(MAX_ACTIVE);
        }
        // Validities relative to the largest possible one, so none overflows (a lower one that
        // underflows to 0 only makes the bound more cautious).
        let top = act.iter().map(|&(_, _, hi)| hi).fold(f64::NEG_INFINITY, f64::max);
        let mu_lo: Vec<f64> = act.iter().map(|&(_, lo, _)| (lo - top).exp()).collect();
        let mu_hi: Vec<f64> = act.iter().map(|&(_, _, hi)| (hi - top).exp()).collect();
        let rest = rest * (-top).exp().min(1.0);
        let s_lo: f64 = mu_lo.iter().sum();
        let n = act.len();
        let (phi_lo, phi_hi) = normalized_bounds(&mu_lo, &mu_hi, rest);
        // (t_lo, w_lo, w_hi) per pair
        let mut items: Vec<(f64, f64, f64)> = Vec::with_capacity(n * n + 1);
        // the box where the local models are evaluated
        let yl: Vec<f64> = zl.iter().zip(shift).map(|(z, s)| z + s).collect();
        let yh: Vec<f64> = zh.iter().zip(shift).map(|(z, s)| z + s).collect();
        // per model, the terms of g's slope and offset (the pairs' loop then divides nothing)
        let g_terms: Vec<(f64, f64)> = act
            .iter()
            .map(|&(i, _, _)| {
                let (c, s) = (locals[i].centre[a], locals[i].sigma[a].powi(2));
                (1.0 / s, c / s)
            })
            .collect();
        for p in 0..n {
            let wp = &locals[act[p].0].weights;
            items.push((1.0 + self.kappa * wp[a + 1], phi_lo[p] * phi_lo[p], phi_hi[p] * phi_hi[p]));
            let (inv_p, cs_p) = g_terms[p];
            for q in p + 1..n {
                let wq = &locals[act[q].0].weights;
                // g_p − g_q is affine in z_a; y_p − y_q is affine in z.
                let (inv_q, cs_q) = g_terms[q];
                let slope = inv_q - inv_p;
                let off = cs_p - cs_q;
                let dg = {
                    let (u, v) = (slope * zl[a] + off, slope * zh[a] + off);
                    (u.min(v), u.max(v))
                };
                let dy = affine(wp[0] - wq[0], (0..self.ix.d).map(|j| wp[j + 1] - wq[j + 1]), &yl, &yh);
                let prod = mul(dg, dy);
                let t_lo = 1.0 + 0.5 * self.kappa * (wp[a + 1] + wq[a + 1] + prod.0);
                // The pair (p, q) and (q, p): twice the weight.
                items.push((t_lo, 2.0 * phi_lo[p] * phi_lo[q], 2.0 * phi_hi[p] * phi_hi[q]));
            }
        }
        let rest_w = if s_lo > 0.0 { (2.0 * rest / s_lo).min(1.0) } else { 1.0 };
        items.push((self.t_floor, 0.0, rest_w));
        let base = lowest_mean(&mut items);
        // A NaN anywhere proves nothing.
        let bound = if base.is_nan() { f64::NEG_INFINITY } else { base.min(centre) };
        (bound, centre, items.len() as f64)
    }

    /// The margin at z from the models `act` that matter around it (the others weigh below
    /// e^−36 of the largest): O(n) instead of a full evaluation over every model.
    fn point_margin(&self, z: &[f64], act: &[(usize, f64, f64)], shift: &[f64]) -> f64 {
        let locals = self.ix.m.locals();
        let (d, a) = (self.ix.d, self.a);
        let e: Vec<f64> = act
            .iter()
            .map(|&(i, _, _)| -0.5 * (0..d).map(|j| ((z[j] - locals[i].centre[j]) / locals[i].sigma[j]).powi(2)).sum::<f64>())
            .collect();
        let emax = e.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let (mut s, mut sw, mut sgy, mut sg, mut sy) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for (k, &(i, _, _)) in act.iter().enumerate() {
            let mu = (e[k] - emax).exp();
            let w = &locals[i].weights;
            let y = w[0] + (0..d).map(|j| w[j + 1] * (z[j] + shift[j])).sum::<f64>();
            let g = -(z[a] - locals[i].centre[a]) / locals[i].sigma[a].powi(2);
            s += mu;
            sw += mu * w[a + 1];
            sgy += mu * g * y;
            sg += mu * g;
            sy += mu * y;
        }
        1.0 + self.kappa * (sw / s + sgy / s - (sg / s) * (sy / s))
    }

    /// The margin at z, with the models that matter there.
    fn margin_at(&self, z: &[f64], shift: &[f64]) -> f64 {
        let e_star = self.ix.best_floor(z, z);
        let (act, _) = self.ix.active(z, z, e_star);
        self.point_margin(z, &act, shift)
    }
}

/// What a branch and bound is after.
#[derive(Debug, Clone, Copy)]
struct Aim {
    threshold: f64,
    budget: Budget,
    /// evaluate the box's corners first (extreme accelerations are where a negative ∂F/∂a is
    /// largest)
    corners: bool,
    /// refine the bound close to the worst margin (to report it); otherwise stop as soon as it
    /// clears the threshold (a per-solve proof needs no more)
    tight: bool,
}

/// Proves (or refutes) `1 + mu·∂F/∂x_a ≥ threshold` over the whole training box of `m`.
/// `budget` caps the boxes examined; an unproven result is not a proof.
pub fn certify(m: &LoliModel, a: usize, mu: f64, threshold: f64, budget: usize) -> Certificate {
    certify_within(m, a, mu, threshold, Budget { boxes: budget, work: f64::INFINITY })
}

/// What one proof may spend: boxes examined, and work (the pairs of local models weighed, a
/// box costing the square of the models that matter on it).
#[derive(Debug, Clone, Copy)]
pub struct Budget {
    pub boxes: usize,
    pub work: f64,
}

/// [`certify`] with a budget of boxes and work.
pub fn certify_within(m: &LoliModel, a: usize, mu: f64, threshold: f64, budget: Budget) -> Certificate {
    whole_box(m, a, mu, threshold, budget, true)
}

/// [`certify_within`] that stops as soon as the bound clears the threshold (or a point breaks
/// it): the same yes or no, without refining the bound to report it.
pub fn prove_within(m: &LoliModel, a: usize, mu: f64, threshold: f64, budget: Budget) -> Certificate {
    whole_box(m, a, mu, threshold, budget, false)
}

fn whole_box(m: &LoliModel, a: usize, mu: f64, threshold: f64, budget: Budget, tight: bool) -> Certificate {
    let p = Problem::new(m, a, mu);
    let d = m.n_inputs();
    let mut c = p.branch_and_bound(vec![0.0; d], vec![1.0; d], &vec![0.0; d], Aim { threshold, budget, corners: true, tight });
    c.worst_point = p.to_phys(&c.worst_point);
    c
}

impl Problem {
    fn new(m: &LoliModel, a: usize, mu: f64) -> Self {
        let kappa = mu / (m.hi()[a] - m.lo()[a]);
        let locals = m.locals();
        let gmax = locals.iter().map(|l| 1.0 / l.sigma[a].powi(2)).fold(0.0, f64::max);
        let ymax = locals
            .iter()
            .map(|l| {
                let up: f64 = l.weights[1..].iter().map(|w| w.max(0.0)).sum();
                let dn: f64 = l.weights[1..].iter().map(|w| w.min(0.0)).sum();
                (l.weights[0] + up).abs().max((l.weights[0] + dn).abs())
            })
            .fold(0.0, f64::max);
        let wmin = locals.iter().map(|l| l.weights[a + 1]).fold(f64::INFINITY, f64::min);
        let t_floor = 1.0 + kappa * wmin - 2.0 * kappa * gmax * ymax;
        Problem { ix: Index::new(m), a, kappa, t_floor }
    }

    fn to_phys(&self, z: &[f64]) -> Vec<f64> {
        let m = &self.ix.m;
        (0..self.ix.d).map(|j| m.lo()[j] + (m.hi()[j] - m.lo()[j]) * z[j]).collect()
    }

    /// Branch and bound over the box [zl, zh] (scaled coordinates; a degenerate side is a fixed
    /// input). `worst_point` comes back scaled.
    fn branch_and_bound(&self, zl: Vec<f64>, zh: Vec<f64>, shift: &[f64], aim: Aim) -> Certificate {
        let Aim { threshold, budget, corners, tight } = aim;
        let d = self.ix.d;
        let mut heap = BinaryHeap::new();
        let (b, c, mut work) = self.bound(&zl, &zh, shift);
        let mut worst = (c, zl.iter().zip(&zh).map(|(l, h)| 0.5 * (l + h)).collect::<Vec<f64>>());
        if corners {
            // the corners of the sides that are not a fixed input
            let free: Vec<usize> = (0..d).filter(|&j| zh[j] > zl[j]).take(8).collect();
            for k in 0..(1usize << free.len()) {
                let mut z = zl.clone();
                for (bit, &j) in free.iter().enumerate() {
                    if (k >> bit) & 1 == 1 {
                        z[j] = zh[j];
                    }
                }
                let v = self.margin_at(&z, shift);
                if v < worst.0 {
                    worst = (v, z);
                }
            }
        }
        heap.push(Cell { zl, zh, bound: b });
        let mut boxes = 1;
        let bound = loop {
            let Some(cell) = heap.pop() else { break worst.0 };
            // Refine until the bound is within a tenth of the way from the worst value found down
            // to the threshold (or 1e-3): tight enough to report, without chasing the last digit.
            let tol = (1e-3 * (1.0 + worst.0.abs())).max(0.1 * (worst.0 - threshold));
            let done = cell.bound >= worst.0 - tol || (!tight && cell.bound > threshold);
            if worst.0 < threshold || done || boxes >= budget.boxes || work >= budget.work {
                break cell.bound;
            }
            let j = (0..d).max_by(|&x, &y| (cell.zh[x] - cell.zl[x]).total_cmp(&(cell.zh[y] - cell.zl[y]))).unwrap_or(0);
            let mid = 0.5 * (cell.zl[j] + cell.zh[j]);
            for half in 0..2 {
                let (mut zl, mut zh) = (cell.zl.clone(), cell.zh.clone());
                if half == 0 {
                    zh[j] = mid;
                } else {
                    zl[j] = mid;
                }
                let (b, c, w) = self.bound(&zl, &zh, shift);
                boxes += 1;
                work += w;
                if c < worst.0 {
                    worst = (c, zl.iter().zip(&zh).map(|(l, h)| 0.5 * (l + h)).collect());
                }
                heap.push(Cell { zl, zh, bound: b.max(cell.bound) });
            }
        };
        let bound = bound.min(worst.0);
        Certificate { bound, worst: worst.0, worst_point: worst.1, boxes, proven: bound > threshold }
    }
}

/// The guarantee at every solve, for models whose whole box is beyond the proof's budget: the
/// other inputs are known when the implicit acceleration is solved, so the margin need only be
/// proven along the acceleration's whole range at those inputs, which is the statement the
/// solve needs. The proof is [`Line::certify`] on the very line Newton iterates on, where the
/// local models that share their Gaussian along the acceleration blend exactly into a few.
#[derive(Debug)]
pub struct SolveCertifier {
    m: LoliModel,
    a: usize,
    mu: f64,
    threshold: f64,
    pub stats: SolveStats,
}

/// What the per-solve certificate did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SolveStats {
    pub checks: u64,
    /// checks whose other inputs were outside the training box (the validities at the box's
    /// edge, the local models extrapolating)
    pub outside: u64,
    /// the smallest certified bound
    pub min_bound: f64,
    /// pairs of blended models weighed, in all
    pub work: f64,
    /// blended models on a line, the most of any check
    pub max_line_models: usize,
    /// wall seconds spent in the checks (every [`CLOCKED`]th timed, for as many)
    pub seconds: f64,
}

/// One check in this many is timed for [`SolveStats::seconds`].
pub const CLOCKED: u64 = 16;

/// Work (pairs weighed) one line's proof may spend.
pub const LINE_WORK: f64 = 2e6;

impl SolveCertifier {
    pub fn new(m: &LoliModel, a: usize, mu: f64, threshold: f64) -> Self {
        SolveCertifier { m: m.clone(), a, mu, threshold, stats: SolveStats { min_bound: f64::INFINITY, ..Default::default() } }
    }

    /// Proves `1 + μ·∂F/∂a ≥ threshold` for every acceleration, the other model inputs at `x`
    /// (physical units; x's own acceleration is ignored). Err: the line's certificate, with a
    /// point below the threshold (physical units) or an unproven bound.
    pub fn check(&mut self, x: &[f64]) -> Result<(), Certificate> {
        let line = Line::new(&self.m, x, self.a);
        self.check_line(&line, x)
    }

    /// [`SolveCertifier::check`] with the line through `x` already built.
    pub fn check_line(&mut self, line: &Line, x: &[f64]) -> Result<(), Certificate> {
        // the clock costs a tenth of a check: every 16th is timed, for 16
        let t0 = (self.stats.checks % CLOCKED == 0).then(std::time::Instant::now);
        let (m, a) = (&self.m, self.a);
        self.stats.checks += 1;
        if (0..m.n_inputs()).any(|j| j != a && !(x[j] >= m.lo()[j] && x[j] <= m.hi()[j])) {
            self.stats.outside += 1;
        }
        let c = line.certify(self.mu, self.threshold, LINE_WORK);
        self.stats.work += c.work;
        self.stats.max_line_models = self.stats.max_line_models.max(line.len());
        if let Some(t0) = t0 {
            self.stats.seconds += CLOCKED as f64 * t0.elapsed().as_secs_f64();
        }
        if c.outcome == Proof::Proven {
            self.stats.min_bound = self.stats.min_bound.min(c.bound);
            return Ok(());
        }
        let mut at = x.to_vec();
        at[a] = c.worst_at;
        Err(Certificate { bound: c.bound, worst: c.worst, worst_point: at, boxes: 0, proven: false })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::LocalModel;

    /// The margin on a fine grid (a sampled minimum: the certified bound must lie below it).
    fn grid_min(m: &LoliModel, a: usize, mu: f64, n: usize) -> f64 {
        let mut worst = f64::INFINITY;
        let mut g = [0.0; 2];
        for i in 0..=n {
            for k in 0..=n {
                let x =
                    [m.lo()[0] + (m.hi()[0] - m.lo()[0]) * i as f64 / n as f64, m.lo()[1] + (m.hi()[1] - m.lo()[1]) * k as f64 / n as f64];
                m.eval_grad(&x, &mut g);
                worst = worst.min(1.0 + mu * g[a]);
            }
        }
        worst
    }

    fn model(sigma_a: f64, slope_a: f64) -> LoliModel {
        let locals = vec![
            LocalModel { centre: vec![0.25, 0.5], sigma: vec![0.5 / 3.0, 1.0 / 3.0], weights: vec![100.0, 800.0, -2.0] },
            LocalModel { centre: vec![0.7625, 0.3125], sigma: vec![0.5 / 3.0, sigma_a], weights: vec![-50.0, 300.0, slope_a] },
            LocalModel { centre: vec![0.75, 0.8], sigma: vec![0.5 / 3.0, 0.4 / 3.0], weights: vec![30.0, 500.0, -5.0] },
        ];
        LoliModel::new(vec![-1.0, -50.0], vec![1.0, 50.0], locals).unwrap()
    }

    #[test]
    fn the_bound_holds_and_is_tight_on_a_smooth_model() {
        let m = model(0.2, -4.0);
        let mu = 1.0 / 40.0 + 1.0 / 300.0;
        let c = certify(&m, 1, mu, 0.02, 100_000);
        let sampled = grid_min(&m, 1, mu, 400);
        assert!(c.proven, "{c:?}");
        assert!(c.bound <= sampled + 1e-12, "bound {} above the sampled minimum {sampled}", c.bound);
        // Refined to within a tenth of the way down to the threshold.
        assert!(c.bound >= sampled - 0.1 * (sampled - 0.02) - 2e-3, "bound {} far below the sampled minimum {sampled}", c.bound);
        // The true minimum lies in [bound, worst], and that interval is as narrow as promised.
        assert!(c.worst - c.bound <= 0.1 * (c.worst - 0.02) + 1e-3 * (1.0 + c.worst), "{c:?}");
    }

    #[test]
    fn a_narrow_model_that_a_grid_misses_is_found() {
        // σ_a = 0.002 of the box, centred between the lines of a 41×41 grid: the blend's
        // a-derivative swings hard there, and nowhere near a grid point.
        let m = model(0.002, -4.0);
        let mu = 1.0 / 40.0 + 1.0 / 300.0;
        let coarse = grid_min(&m, 1, mu, 40);
        let c = certify(&m, 1, mu, 0.02, 100_000);
        assert!(coarse > 0.02, "the 41×41 grid would accept the model: {coarse}");
        assert!(!c.proven && c.worst < 0.0, "{c:?}");
        // The reported point really is ill-posed.
        let mut g = [0.0; 2];
        m.eval_grad(&c.worst_point, &mut g);
        assert!((1.0 + mu * g[1] - c.worst).abs() < 1e-9 * (1.0 + c.worst.abs()));
    }

    /// A hundred local models that all overlap (wide Gaussians on a 10 × 10 grid): more than
    /// MAX_ACTIVE matter on every box, so the proof must lump the least of them and stay sound.
    fn crowded() -> LoliModel {
        let mut locals = Vec::new();
        for i in 0..10 {
            for k in 0..10 {
                let (cv, ca) = ((i as f64 + 0.5) / 10.0, (k as f64 + 0.5) / 10.0);
                let wobble = ((i * 7 + k * 3) % 5) as f64 - 2.0;
                locals.push(LocalModel {
                    centre: vec![cv, ca],
                    sigma: vec![0.1, 0.1],
                    weights: vec![100.0 * wobble, 800.0 + 50.0 * wobble, -4.0 + 0.5 * wobble],
                });
            }
        }
        LoliModel::new(vec![-1.0, -50.0], vec![1.0, 50.0], locals).unwrap()
    }

    #[test]
    fn a_crowded_model_is_bounded_soundly_and_proven() {
        let m = crowded();
        let mu = 1.0 / 40.0 + 1.0 / 300.0;
        let c = certify(&m, 1, mu, 0.02, 200_000);
        let sampled = grid_min(&m, 1, mu, 400);
        assert!(c.bound <= sampled + 1e-12, "bound {} above the sampled minimum {sampled}", c.bound);
        assert!(c.proven, "{c:?} (sampled minimum {sampled})");
    }

    /// The margin along the acceleration at a fixed velocity, sampled finely.
    fn line_min(m: &LoliModel, mu: f64, v: f64, n: usize) -> f64 {
        let mut g = [0.0; 2];
        (0..=n)
            .map(|k| {
                m.eval_grad(&[v, m.lo()[1] + (m.hi()[1] - m.lo()[1]) * k as f64 / n as f64], &mut g);
                1.0 + mu * g[1]
            })
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn the_per_solve_certificate_passes_only_lines_that_hold_and_names_a_point_on_the_others() {
        let mu = 1.0 / 40.0 + 1.0 / 300.0;
        for m in [model(0.002, -4.0), model(0.2, -4.0), crowded()] {
            let mut sc = SolveCertifier::new(&m, 1, mu, 0.02);
            let (mut ok, mut refused) = (0, 0);
            // beyond the box too: the validities at its edge, the local models extrapolating
            for k in -4..=44 {
                let v = m.lo()[0] + (m.hi()[0] - m.lo()[0]) * k as f64 / 40.0;
                let sampled = line_min(&m, mu, v, 20_000);
                match sc.check(&[v, 0.0]) {
                    Ok(()) => {
                        ok += 1;
                        assert!(sampled >= 0.02, "v = {v}: passed, but the sampled margin falls to {sampled}");
                    }
                    Err(c) => {
                        refused += 1;
                        // a refusal names a point on this very line whose margin is below the threshold
                        assert!(!c.proven && c.worst < 0.02, "{c:?}");
                        assert!((c.worst_point[0] - v).abs() < 1e-12, "{c:?}");
                        let mut g = [0.0; 2];
                        m.eval_grad(&c.worst_point, &mut g);
                        assert!((1.0 + mu * g[1] - c.worst).abs() < 1e-9 * (1.0 + c.worst.abs()));
                    }
                }
            }
            assert_eq!((sc.stats.checks, sc.stats.outside), (49, 8));
            assert!(sc.stats.work > 0.0 && sc.stats.max_line_models > 0);
            assert!(ok > 0, "{:?}", sc.stats);
            // the narrow model spoils the lines near its centre, the smooth ones none
            assert_eq!(refused > 0, m.locals()[1].sigma[1] < 0.01, "{:?}", sc.stats);
        }
    }

    #[test]
    fn a_linear_damper_has_its_exact_margin() {
        // F = 1500 v − 10 a: the margin is 1 − 10 μ everywhere.
        let m = LoliModel::new(
            vec![-2.0, -200.0],
            vec![2.0, 200.0],
            vec![LocalModel { centre: vec![0.5, 0.5], sigma: vec![0.33, 0.33], weights: vec![-3000.0 + 2000.0, 6000.0, -4000.0] }],
        )
        .unwrap();
        let mu = 1.0 / 40.0 + 1.0 / 300.0;
        let c = certify(&m, 1, mu, 0.02, 1000);
        assert!((c.bound - (1.0 - 10.0 * mu)).abs() < 1e-12 && c.proven, "{c:?}");
    }
}
