//! The tree construction: split the worst local model, keep the best split, refit locally.

use crate::kernels::{self, Gauss, Halving, Sums};
use crate::{nrmse, Dataset, LolimotError, Termination, ValidLolimotParams};
use loli_model::model::{LocalModel, LoliModel, MAX_INPUTS, MIN_SIGMA};
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

#[derive(Debug, Clone, PartialEq)]
pub struct HistoryEntry {
    pub models: usize,
    pub nrmse_train: f64,
    pub nrmse_validation: Option<f64>,
    pub aicc: Option<f64>,
}

#[derive(Debug, Clone)]
pub struct Fitted {
    model: LoliModel,
    history: Vec<HistoryEntry>,
    k_sigma: f64,
    /// the tree at every count, 1 … grown (the growth is greedy: the tree at m is the tree a
    /// fit with `max_models = m` returns)
    snapshots: Vec<Vec<Leaf>>,
    lo: Vec<f64>,
    hi: Vec<f64>,
}

impl Fitted {
    pub fn model(&self) -> &LoliModel {
        &self.model
    }
    pub fn into_model(self) -> LoliModel {
        self.model
    }
    /// One entry per model count, 1 … final.
    pub fn history(&self) -> &[HistoryEntry] {
        &self.history
    }
    pub fn k_sigma(&self) -> f64 {
        self.k_sigma
    }
    /// The model with `models` local models as the growth passed it (`None` beyond the grown
    /// count): one fit to the largest count gives every smaller one.
    pub fn model_at(&self, models: usize) -> Option<LoliModel> {
        let leaves = self.snapshots.iter().find(|s| s.len() == models)?;
        Some(build_model(leaves, &self.lo, &self.hi, self.k_sigma))
    }
    /// The fit as if the growth had stopped at `models` (`None` beyond the grown count).
    pub fn truncated(&self, models: usize) -> Option<Fitted> {
        let i = self.snapshots.iter().position(|s| s.len() == models)?;
        Some(Fitted {
            model: build_model(&self.snapshots[i], &self.lo, &self.hi, self.k_sigma),
            history: self.history[..=i].to_vec(),
            k_sigma: self.k_sigma,
            snapshots: self.snapshots[..=i].to_vec(),
            lo: self.lo.clone(),
            hi: self.hi.clone(),
        })
    }
}

fn build_model(leaves: &[Leaf], lo: &[f64], hi: &[f64], k_sigma: f64) -> LoliModel {
    let locals = leaves
        .iter()
        .map(|l| {
            let (centre, sigma) = l.centre_sigma(k_sigma);
            LocalModel { centre, sigma, weights: l.w.clone() }
        })
        .collect();
    LoliModel::new(lo.to_vec(), hi.to_vec(), locals).expect("trainer builds consistent models")
}

/// Points per parallel task: one chunk's arrays stay in a core's L2 cache through the passes of
/// a trial split. A fixed partition makes the result independent of the number of threads.
const CHUNK: usize = 2048;
/// Points per block of the drift bound (a divisor of `CHUNK`): consecutive samples of a record
/// lie close together in input space, so a local model's Gaussian and a split's change of the
/// errors share few blocks unless their regions meet.
const BLOCK: usize = 32;

/// The largest value in each block of `BLOCK` points.
fn block_peaks(mu: &[f64]) -> Vec<f64> {
    mu.chunks(BLOCK).map(|b| b.iter().copied().fold(0.0, f64::max)).collect()
}

#[derive(Debug, Clone)]
struct Leaf {
    lo: Vec<f64>,
    hi: Vec<f64>,
    w: Vec<f64>,
    splittable: bool,
}

impl Leaf {
    fn centre_sigma(&self, k_sigma: f64) -> (Vec<f64>, Vec<f64>) {
        let c = self.lo.iter().zip(&self.hi).map(|(l, h)| 0.5 * (l + h)).collect();
        let s = self.lo.iter().zip(&self.hi).map(|(l, h)| k_sigma * (h - l)).collect();
        (c, s)
    }
    fn gauss<const D: usize>(&self, k_sigma: f64) -> Gauss<D> {
        Gauss {
            c: std::array::from_fn(|j| 0.5 * (self.lo[j] + self.hi[j])),
            h: std::array::from_fn(|j| {
                let s = k_sigma * (self.hi[j] - self.lo[j]);
                0.5 / (s * s)
            }),
        }
    }
    fn halves(&self, dim: usize) -> [Leaf; 2] {
        let mid = 0.5 * (self.lo[dim] + self.hi[dim]);
        let (mut a, mut b) = (self.clone(), self.clone());
        a.hi[dim] = mid;
        b.lo[dim] = mid;
        [a, b]
    }
}

struct Trainer<'a> {
    d: usize,
    n: usize,
    /// Inputs scaled to [0, 1], one column per input.
    z: Vec<Vec<f64>>,
    y: &'a [f64],
    k: f64,
    ridge: f64,
    ranges: Vec<std::ops::Range<usize>>,
    /// compute only the local losses that may be the largest ([`worst_leaf`]); the tests
    /// compare against computing all of them after every split
    lazy: bool,
}

/// Weighted normal equations of an affine model in z.
struct Gram {
    p: usize,
    g: [f64; (MAX_INPUTS + 1) * (MAX_INPUTS + 1)],
    r: [f64; MAX_INPUTS + 1],
    sw: f64,
}

impl Gram {
    fn new(d: usize) -> Self {
        Gram { p: d + 1, g: [0.0; (MAX_INPUTS + 1) * (MAX_INPUTS + 1)], r: [0.0; MAX_INPUTS + 1], sw: 0.0 }
    }
    fn from_sums<const P: usize>(s: &Sums<P>) -> Self {
        let mut out = Gram::new(P - 1);
        for i in 0..P {
            out.r[i] = s.r[i];
            for j in i..P {
                out.g[i * P + j] = s.g[i][j];
            }
        }
        out.sw = s.g[0][0];
        out
    }
    #[inline]
    fn add(&mut self, z: &[f64], y: f64, w: f64) {
        let p = self.p;
        self.sw += w;
        let mut x = [1.0; MAX_INPUTS + 1];
        x[1..p].copy_from_slice(z);
        for a in 0..p {
            let wa = w * x[a];
            self.r[a] += wa * y;
            for b in a..p {
                self.g[a * p + b] += wa * x[b];
            }
        }
    }
    fn solve(&self, ridge: f64) -> Vec<f64> {
        let p = self.p;
        let m = DMatrix::<f64>::from_fn(p, p, |a, b| if a <= b { self.g[a * p + b] } else { self.g[b * p + a] });
        let rhs = DVector::from_column_slice(&self.r[..p]);
        // A singular system (e.g. a dead input in a small region) gets a growing ridge.
        let mut lam = ridge * self.sw.max(1e-300);
        for _ in 0..8 {
            let mut mm = m.clone();
            for j in 1..p {
                mm[(j, j)] += lam;
            }
            if let Some(ch) = mm.cholesky() {
                return ch.solve(&rhs).iter().cloned().collect();
            }
            lam = if lam == 0.0 { 1e-12 * self.sw.max(1.0) } else { lam * 1e3 };
        }
        // Degenerate beyond repair: constant model at the weighted mean.
        let mut w = vec![0.0; p];
        w[0] = if self.sw > 0.0 { self.r[0] / self.sw } else { 0.0 };
        w
    }
}

/// Per-point sums over all local models, kept current split by split.
struct State {
    /// S = Σ μ_i.
    s: Vec<f64>,
    /// Σ μ_i ŷ_i.
    num: Vec<f64>,
    /// e² / S, so that the local loss of model i is Σ μ_i w.
    w: Vec<f64>,
    sse: f64,
    /// Σ Φ_i e² per model as last computed; −1 for a model that cannot be split.
    local: Vec<f64>,
    /// per model, how far its loss may have moved since it was computed: 0 when `local` is
    /// current (see [`worst_leaf`])
    drift: Vec<f64>,
}

/// Point buffers recycled between splits, so that trial validities are written, never zeroed.
struct Pool {
    n: usize,
    free: Vec<Vec<f64>>,
}

impl Pool {
    fn take(&mut self) -> Vec<f64> {
        self.free.pop().unwrap_or_else(|| vec![0.0; self.n])
    }
    fn give(&mut self, v: Vec<f64>) {
        self.free.push(v);
    }
}

struct Split {
    leaves: [Leaf; 2],
    mus: [Vec<f64>; 2],
}

/// Calls `f::<D, D + 1>` for the trainer's input count, so the point loops unroll over inputs.
macro_rules! by_inputs {
    ($d:expr, $f:ident ( $($a:expr),* )) => {
        match $d {
            1 => $f::<1, 2>($($a),*),
            2 => $f::<2, 3>($($a),*),
            3 => $f::<3, 4>($($a),*),
            4 => $f::<4, 5>($($a),*),
            5 => $f::<5, 6>($($a),*),
            6 => $f::<6, 7>($($a),*),
            7 => $f::<7, 8>($($a),*),
            _ => $f::<8, 9>($($a),*),
        }
    };
}

/// Evaluates a model on columns: chunk by chunk on the threads, each local model's Gaussian in
/// SIMD vectors over the chunk (the point loops' own kernel), the sums as the trainer keeps
/// them. A point whose validities all underflow falls back to `LoliModel::eval`, which shifts
/// the exponents; so the result equals the scalar evaluation to rounding.
pub fn predict(model: &LoliModel, x: &[&[f64]]) -> Vec<f64> {
    let d = x.len();
    if d == 0 || d > MAX_INPUTS || d != model.n_inputs() {
        let n = x.first().map_or(0, |c| c.len());
        return (0..n).map(|k| model.eval(&x.iter().map(|c| c[k]).collect::<Vec<_>>())).collect();
    }
    by_inputs!(d, predict_n(model, x))
}

fn predict_n<const D: usize, const P: usize>(model: &LoliModel, x: &[&[f64]]) -> Vec<f64> {
    let n = x[0].len();
    let (lo, hi) = (model.lo(), model.hi());
    let locals: Vec<(Gauss<D>, [f64; P])> = model
        .locals()
        .iter()
        .map(|m| {
            (
                Gauss { c: std::array::from_fn(|j| m.centre[j]), h: std::array::from_fn(|j| 0.5 / (m.sigma[j] * m.sigma[j])) },
                weights(&m.weights),
            )
        })
        .collect();
    let mut out = vec![0.0; n];
    out.par_chunks_mut(CHUNK).enumerate().for_each(|(c, o)| {
        let r = c * CHUNK..c * CHUNK + o.len();
        let z: [Vec<f64>; D] = std::array::from_fn(|j| x[j][r.clone()].iter().map(|v| (v - lo[j]) / (hi[j] - lo[j])).collect());
        let zc: [Vec<f64>; D] = std::array::from_fn(|j| z[j].iter().map(|v| v.clamp(0.0, 1.0)).collect());
        let len = o.len();
        let (mut s, mut num, mut mu) = (vec![0.0; len], vec![0.0; len], vec![0.0; len]);
        for (g, w) in &locals {
            kernels::gaussian::<D>(std::array::from_fn(|j| zc[j].as_slice()), g, &mut mu);
            for k in 0..len {
                let mut yi = w[0];
                for j in 0..D {
                    yi += w[j + 1] * z[j][k];
                }
                s[k] += mu[k];
                num[k] += mu[k] * yi;
            }
        }
        for k in 0..len {
            let y = num[k] / s[k];
            o[k] = if s[k] > 1e-200 && y.is_finite() { y } else { model.eval(&std::array::from_fn::<f64, D, _>(|j| x[j][r.start + k])) };
        }
    });
    out
}

impl<'a> Trainer<'a> {
    fn row(&self, k: usize) -> [f64; MAX_INPUTS] {
        let mut r = [0.0; MAX_INPUTS];
        for j in 0..self.d {
            r[j] = self.z[j][k];
        }
        r
    }
    fn cols<const D: usize>(&self, r: &std::ops::Range<usize>) -> [&[f64]; D] {
        std::array::from_fn(|j| &self.z[j][r.clone()])
    }
}

fn weights<const P: usize>(w: &[f64]) -> [f64; P] {
    w.try_into().expect("P weights")
}

/// Least squares over all points, chunk by chunk on the threads.
fn root_weights<const D: usize, const P: usize>(tr: &Trainer) -> Vec<f64> {
    let parts: Vec<Sums<P>> = tr.ranges.par_iter().map(|r| kernels::normal_equations::<D, P>(tr.cols::<D>(r), &tr.y[r.clone()])).collect();
    let mut tot = Sums::<P>::zero();
    for s in &parts {
        tot.add(s);
    }
    Gram::from_sums(&tot).solve(tr.ridge)
}

/// The Gaussian of one local model at every point.
fn gaussian_n<const D: usize, const P: usize>(tr: &Trainer, leaf: &Leaf, out: &mut [f64]) {
    kernels::gaussian::<D>(tr.cols::<D>(&(0..tr.n)), &leaf.gauss::<D>(tr.k), out);
}

/// Tries halving `leaf` along every input and returns the split with the lowest global loss.
/// First the halves' sample counts, so that only halvings that may be kept are tried; then two
/// passes per chunk of points: the children's validities and normal equations for every such
/// input at once, then, with their weights solved, each trial's loss.
fn best_split_n<const D: usize, const P: usize>(tr: &Trainer, leaf: &Leaf, mu_p: &[f64], st: &State, pool: &mut Pool) -> Option<Split> {
    // Each half must hold at least P samples inside its own box, not just validity spilled over
    // from its neighbours: otherwise samples piled on one value (a held control input, a
    // saturated sign) let the same leaf be halved again and again, down to a width whose
    // validity underflows. And no half narrower than a parameter file may hold.
    let inside: Vec<[usize; 2]> = tr
        .ranges
        .par_iter()
        .map(|r| {
            // column by column, so that the comparisons run in SIMD vectors
            let mut inside = vec![1u8; r.len()];
            for j in 0..D {
                let (lo, hi) = (leaf.lo[j], leaf.hi[j]);
                for (m, &z) in inside.iter_mut().zip(&tr.z[j][r.clone()]) {
                    *m &= u8::from(z >= lo && z <= hi);
                }
            }
            let total: usize = inside.iter().map(|&m| usize::from(m)).sum();
            (0..D)
                .map(|dim| {
                    let mid = 0.5 * (leaf.lo[dim] + leaf.hi[dim]);
                    let upper: usize = inside.iter().zip(&tr.z[dim][r.clone()]).map(|(&m, &z)| usize::from(m & u8::from(z >= mid))).sum();
                    [total - upper, upper]
                })
                .collect::<Vec<_>>()
        })
        .reduce(|| vec![[0usize; 2]; D], |a, b| a.iter().zip(&b).map(|(x, y)| [x[0] + y[0], x[1] + y[1]]).collect());
    let active: Vec<usize> = (0..D)
        .filter(|&dim| tr.k * 0.5 * (leaf.hi[dim] - leaf.lo[dim]) >= MIN_SIGMA && inside[dim][0] >= P && inside[dim][1] >= P)
        .collect();
    if active.is_empty() {
        return None;
    }
    let mut kids: Vec<[Leaf; 2]> = active.iter().map(|&dim| leaf.halves(dim)).collect();
    let gp = leaf.gauss::<D>(tr.k);
    let halves: Vec<(usize, Halving)> = active
        .iter()
        .zip(&kids)
        .map(|(&j, [a, b])| {
            let (a, b) = (a.gauss::<D>(tr.k), b.gauss::<D>(tr.k));
            (j, Halving { cp: gp.c[j], hp: gp.h[j], c: [a.c[j], b.c[j]], h: [a.h[j], b.h[j]] })
        })
        .collect();
    let mut bufs: Vec<[Vec<f64>; 2]> = active.iter().map(|_| [pool.take(), pool.take()]).collect();
    let sums: Vec<Vec<[Sums<P>; 2]>> = {
        let mut outs: Vec<Vec<(&mut [f64], &mut [f64])>> = tr.ranges.iter().map(|_| Vec::with_capacity(active.len())).collect();
        for [a, b] in bufs.iter_mut() {
            for (o, pair) in outs.iter_mut().zip(a.chunks_mut(CHUNK).zip(b.chunks_mut(CHUNK))) {
                o.push(pair);
            }
        }
        outs.into_par_iter()
            .zip(tr.ranges.par_iter())
            .map(|(mut o, r)| {
                kernels::children::<D, P>(tr.cols::<D>(r), [&tr.y[r.clone()], &mu_p[r.clone()], &st.s[r.clone()]], &halves, &mut o)
            })
            .collect()
    };
    let need = P as f64;
    let solved: Vec<Option<[[f64; P]; 2]>> = (0..active.len())
        .map(|i| {
            let mut tot = [Sums::<P>::zero(); 2];
            for c in &sums {
                tot[0].add(&c[i][0]);
                tot[1].add(&c[i][1]);
            }
            (tot[0].g[0][0] >= need && tot[1].g[0][0] >= need).then(|| {
                let solve = |s: &Sums<P>| weights::<P>(&Gram::from_sums(s).solve(tr.ridge));
                [solve(&tot[0]), solve(&tot[1])]
            })
        })
        .collect();
    let vp = weights::<P>(&leaf.w);
    let losses: Vec<Vec<f64>> = tr
        .ranges
        .par_iter()
        .map(|r| {
            let z = tr.cols::<D>(r);
            let y = &tr.y[r.clone()];
            let (mut rest, mut base) = (vec![0.0; r.len()], vec![0.0; r.len()]);
            kernels::without_parent::<D, P>(z, [&mu_p[r.clone()], &st.s[r.clone()], &st.num[r.clone()]], &vp, &mut rest, &mut base);
            solved
                .iter()
                .zip(&bufs)
                .map(|(sv, [ma, mb])| match sv {
                    Some(v) => kernels::trial_loss::<D, P>(z, [y, &rest, &base, &ma[r.clone()], &mb[r.clone()]], v),
                    None => 0.0,
                })
                .collect()
        })
        .collect();
    let mut best: Option<(usize, f64)> = None;
    for (i, sv) in solved.iter().enumerate() {
        if sv.is_some() {
            let loss: f64 = losses.iter().map(|c| c[i]).sum();
            if best.is_none_or(|(_, b)| loss < b) {
                best = Some((i, loss));
            }
        }
    }
    let mut won = None;
    for (i, [a, b]) in bufs.into_iter().enumerate() {
        if best.is_some_and(|(bi, _)| bi == i) {
            won = Some([a, b]);
        } else {
            pool.give(a);
            pool.give(b);
        }
    }
    let (i, _) = best?;
    let [va, vb] = solved[i].expect("the best split was solved");
    let [mut a, mut b] = kids.swap_remove(i);
    a.w = va.to_vec();
    b.w = vb.to_vec();
    Some(Split { leaves: [a, b], mus: won.expect("buffers of the best split") })
}

/// Replaces the validities `mu[2]` (weights `v[2]`) by `mu[0]` and `mu[1]` in the per-point
/// sums and computes the local losses of the leaves in `fresh`. Every other leaf keeps its
/// loss, and its drift grows by a bound on how far the split moved it: the loss Σ μ_i w
/// changes by Σ μ_i Δw, at most (μ_i's largest value on `near`) × Σ_near |Δw| plus
/// Σ_far |Δw| (a Gaussian is at most 1), twice that for the kernel's rounding. `near` is a
/// box around the parent, where a split changes w; far from it the change vanishes.
#[allow(clippy::too_many_arguments)]
fn apply_n<const D: usize, const P: usize>(
    tr: &Trainer,
    leaves: &[Leaf],
    mus: &[Vec<f64>],
    mu: [&[f64]; 3],
    v: [&[f64]; 3],
    near: (&[f64], &[f64]),
    fresh: &[usize],
    peaks: &[Vec<f64>],
    st: &mut State,
) {
    let v = [weights::<P>(v[0]), weights::<P>(v[1]), weights::<P>(v[2])];
    let (nlo, nhi): ([f64; D], [f64; D]) = (std::array::from_fn(|j| near.0[j]), std::array::from_fn(|j| near.1[j]));
    let per_chunk: Vec<([f64; 3], Vec<f64>)> =
        st.s.par_chunks_mut(CHUNK)
            .zip(st.num.par_chunks_mut(CHUNK))
            .zip(st.w.par_chunks_mut(CHUNK))
            .zip(tr.ranges.par_iter())
            .map(|(((s, num), w), r)| {
                let z = tr.cols::<D>(r);
                let mut old = [0.0; CHUNK];
                let old = &mut old[..w.len()];
                old.copy_from_slice(w);
                let sse =
                    kernels::update::<D, P>(z, [&tr.y[r.clone()], &mu[0][r.clone()], &mu[1][r.clone()], &mu[2][r.clone()]], &v, s, num, w);
                let (mut dn, mut df) = (0.0, 0.0);
                let mut blocks = vec![0.0; w.len().div_ceil(BLOCK)];
                for (k, (new, old)) in w.iter().zip(old.iter()).enumerate() {
                    let d = (new - old).abs();
                    blocks[k / BLOCK] += d;
                    if (0..D).all(|j| z[j][k] >= nlo[j] && z[j][k] <= nhi[j]) {
                        dn += d;
                    } else {
                        df += d;
                    }
                }
                ([sse, dn, df], blocks)
            })
            .collect();
    st.sse = per_chunk.iter().map(|c| c.0[0]).sum();
    let (dn, df): (f64, f64) = (per_chunk.iter().map(|c| c.0[1]).sum(), per_chunk.iter().map(|c| c.0[2]).sum());
    let blocks: Vec<f64> = per_chunk.into_iter().flat_map(|c| c.1).collect();
    st.local.resize(leaves.len(), -1.0);
    st.drift.resize(leaves.len(), f64::INFINITY);
    // Σ μ_i |Δw| is also at most Σ over blocks of μ_i's peak there times Σ |Δw| there: far
    // tighter where the record visits the split's region in few blocks, as a time series does
    let by_blocks: Vec<f64> = (0..leaves.len())
        .into_par_iter()
        .map(|i| {
            let relevant = leaves[i].splittable && !fresh.contains(&i) && st.drift[i] < f64::INFINITY;
            if relevant {
                peaks[i].iter().zip(&blocks).map(|(p, b)| p * b).sum()
            } else {
                f64::INFINITY
            }
        })
        .collect();
    for (i, leaf) in leaves.iter().enumerate() {
        if !leaf.splittable {
            st.local[i] = -1.0;
        } else if !fresh.contains(&i) && st.drift[i] < f64::INFINITY {
            let g = leaf.gauss::<D>(tr.k);
            let mut e = 0.0;
            for j in 0..D {
                let gap = (nlo[j] - g.c[j]).max(g.c[j] - nhi[j]).max(0.0);
                e += g.h[j] * gap * gap;
            }
            // a NaN (a non-finite w) makes the drift infinite: the loss is computed again
            let step = 2.0 * ((-e).exp() * dn + df).min(by_blocks[i]);
            st.drift[i] = if step >= 0.0 { st.drift[i] + step } else { f64::INFINITY };
        }
    }
    let fresh: Vec<usize> = fresh.iter().copied().filter(|&i| leaves[i].splittable).collect();
    recompute(tr, mus, &fresh, st);
}

/// The local losses Σ μ_i w of `which`, chunk by chunk in a fixed order (so that a loss is the
/// same number whenever it is computed from the same w).
fn recompute(tr: &Trainer, mus: &[Vec<f64>], which: &[usize], st: &mut State) {
    let parts: Vec<Vec<f64>> =
        tr.ranges.par_iter().map(|r| which.iter().map(|&i| kernels::dot(&mus[i][r.clone()], &st.w[r.clone()])).collect()).collect();
    for (t, &i) in which.iter().enumerate() {
        st.local[i] = parts.iter().map(|c| c[t]).sum();
        st.drift[i] = 0.0;
    }
}

/// The leaf with the largest local loss, as if every loss were computed anew after each split,
/// but computing only those that may be largest: a loss computed before is at most its drift
/// (plus the rounding of two sums of positive terms) from what it would be now, and only a
/// leaf whose bound reaches the largest current loss is computed again. The pick is the one a
/// full recomputation makes, ties included.
fn worst_leaf(tr: &Trainer, mus: &[Vec<f64>], st: &mut State) -> Option<usize> {
    let round = 2.0 * tr.n as f64 * f64::EPSILON;
    if !tr.lazy {
        let all: Vec<usize> = (0..st.local.len()).filter(|&i| st.local[i] >= 0.0).collect();
        let before: Vec<(f64, f64)> = all.iter().map(|&i| (st.local[i], st.drift[i])).collect();
        recompute(tr, mus, &all, st);
        // the bound the lazy pick relies on: no loss moved further than its drift
        for (&i, (old, drift)) in all.iter().zip(before) {
            assert!(
                st.local[i] <= (old + drift) * (1.0 + round) && st.local[i] >= old - drift - round * old,
                "leaf {i}: {old} -> {} beyond {drift}",
                st.local[i]
            );
        }
    }
    loop {
        let top =
            st.local.iter().zip(&st.drift).filter(|(l, d)| **l >= 0.0 && **d == 0.0).map(|(l, _)| *l).fold(f64::NEG_INFINITY, f64::max);
        let mut pending: Vec<(usize, f64)> = (0..st.local.len())
            .filter(|&i| st.local[i] >= 0.0 && st.drift[i] != 0.0)
            .map(|i| (i, (st.local[i] + st.drift[i]) * (1.0 + round)))
            .filter(|(_, up)| !(*up < top))
            .collect();
        if pending.is_empty() {
            break;
        }
        // the likeliest first, a few at a time so that the threads share the work
        pending.sort_by(|a, b| b.1.total_cmp(&a.1));
        let which: Vec<usize> = pending.iter().take(8).map(|p| p.0).collect();
        recompute(tr, mus, &which, st);
    }
    st.local
        .iter()
        .zip(&st.drift)
        .enumerate()
        .filter(|(_, (l, d))| **l >= 0.0 && **d == 0.0)
        .max_by(|a, b| a.1 .0.partial_cmp(b.1 .0).unwrap())
        .map(|(i, _)| i)
}

impl ValidLolimotParams {
    pub fn fit(&self, data: &Dataset, validation: Option<&Dataset>) -> Result<Fitted, LolimotError> {
        self.fit_with_progress(data, validation, |_| {})
    }

    /// `progress(models)` is called after each split.
    pub fn fit_with_progress(
        &self,
        data: &Dataset,
        validation: Option<&Dataset>,
        progress: impl FnMut(usize) + Send,
    ) -> Result<Fitted, LolimotError> {
        // The loop runs on a pool thread, so that each of its many short parallel passes starts
        // without handing work to the pool from outside and sleeping until it is done.
        rayon::scope(|_| self.fit_in_pool(data, validation, progress, true))
    }

    /// [`Self::fit`] with every local loss computed anew after each split, as the growth is
    /// defined: the same tree, the reference the tests and `loli bench` hold the lazy pick
    /// against (it also checks, split by split, the bound the lazy pick trusts).
    pub fn fit_eager(&self, data: &Dataset) -> Result<Fitted, LolimotError> {
        rayon::scope(|_| self.fit_in_pool(data, None, |_| {}, false))
    }

    fn fit_in_pool(
        &self,
        data: &Dataset,
        validation: Option<&Dataset>,
        mut progress: impl FnMut(usize),
        lazy: bool,
    ) -> Result<Fitted, LolimotError> {
        data.check()?;
        if let Some(v) = validation {
            v.check()?;
            if v.x.len() != data.x.len() {
                return Err(LolimotError::Length { input: v.x.len(), got: v.x.len(), expected: data.x.len() });
            }
        }
        let p = &self.0;
        let d = data.x.len();
        let n = data.y.len();
        let mut lo = vec![0.0; d];
        let mut hi = vec![0.0; d];
        for j in 0..d {
            let (mn, mx) = data.x[j].iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
            if !(mx > mn) {
                return Err(LolimotError::ConstantInput { input: j, name: data.name(j) });
            }
            // the scaling divides by the range: it must be a number
            if !(mx - mn).is_finite() {
                return Err(LolimotError::RangeOverflow { input: j, name: data.name(j), lo: mn, hi: mx });
            }
            lo[j] = mn;
            hi[j] = mx;
        }
        let z = (0..d).map(|j| data.x[j].iter().map(|x| (x - lo[j]) / (hi[j] - lo[j])).collect()).collect();
        let ranges = (0..n.div_ceil(CHUNK)).map(|c| c * CHUNK..((c + 1) * CHUNK).min(n)).collect();
        let tr = Trainer { d, n, z, y: data.y, k: p.k_sigma, ridge: p.ridge, ranges, lazy };
        let var = {
            let mean = data.y.iter().sum::<f64>() / n as f64;
            data.y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64
        };

        // One model over the whole box.
        let mut root = Leaf { lo: vec![0.0; d], hi: vec![1.0; d], w: vec![0.0; d + 1], splittable: true };
        root.w = by_inputs!(d, root_weights(&tr));
        let mut mu0 = vec![0.0; n];
        by_inputs!(d, gaussian_n(&tr, &root, &mut mu0));
        let mut leaves = vec![root];
        let mut peaks = vec![block_peaks(&mu0)];
        let mut mus = vec![mu0];
        let mut pool = Pool { n, free: Vec::new() };
        let mut st = State { s: vec![0.0; n], num: vec![0.0; n], w: vec![0.0; n], sse: 0.0, local: Vec::new(), drift: Vec::new() };
        {
            // The sums start at zero: "replace" a zero-validity model by the root.
            let zeros = vec![0.0; n];
            let wz = vec![0.0; d + 1];
            by_inputs!(
                d,
                apply_n(
                    &tr,
                    &leaves,
                    &mus,
                    [&mus[0], &zeros, &zeros],
                    [&leaves[0].w, &wz, &wz],
                    (&leaves[0].lo, &leaves[0].hi),
                    &[0],
                    &peaks,
                    &mut st
                )
            );
        }

        // The validation points' sums Σμ and Σμŷ, kept split by split as the training points'
        // are: each count's validation error costs three Gaussians a point, not a prediction
        // over every local model (which made a 240-model size scan quadratic in the count).
        let mut val = validation.map(|v| ValSums::new(v, &lo, &hi, &tr, &leaves[0]));

        let make_model = |leaves: &[Leaf]| build_model(leaves, &lo, &hi, p.k_sigma);
        let mut history = Vec::new();
        let mut snapshots: Vec<Vec<Leaf>> = Vec::new();
        let record = |leaves: &[Leaf], mus: &[Vec<f64>], st: &State, val: Option<&ValSums>, history: &mut Vec<HistoryEntry>| {
            let nrmse_train = (st.sse / n as f64 / var).sqrt();
            let nrmse_validation = val.map(|v| v.nrmse(|| make_model(leaves)));
            let aicc = (p.termination == Termination::Aicc).then(|| {
                let pe = tr_effective_parameters(&tr, mus, &st.s, p.ridge);
                let nf = n as f64;
                nf * (st.sse / nf).max(1e-300).ln() + 2.0 * pe + 2.0 * pe * (pe + 1.0) / (nf - pe - 1.0).max(1.0)
            });
            history.push(HistoryEntry { models: leaves.len(), nrmse_train, nrmse_validation, aicc });
        };
        record(&leaves, &mus, &st, val.as_ref(), &mut history);
        snapshots.push(leaves.clone());
        progress(1);

        while leaves.len() < p.max_models {
            let Some(worst) = worst_leaf(&tr, &mus, &mut st) else { break };
            let Some(Split { leaves: [a, b], mus: [mu_a, mu_b] }) =
                by_inputs!(d, best_split_n(&tr, &leaves[worst], &mus[worst], &st, &mut pool))
            else {
                leaves[worst].splittable = false;
                st.local[worst] = -1.0;
                continue;
            };
            let parent = std::mem::replace(&mut leaves[worst], a);
            // the box where the split changes w: the parent's, one width wider on every side
            let near: (Vec<f64>, Vec<f64>) = (
                parent.lo.iter().zip(&parent.hi).map(|(l, h)| l - (h - l)).collect(),
                parent.lo.iter().zip(&parent.hi).map(|(l, h)| h + (h - l)).collect(),
            );
            let mu_parent = std::mem::replace(&mut mus[worst], mu_a);
            leaves.push(b);
            mus.push(mu_b);
            let last = leaves.len() - 1;
            peaks[worst] = block_peaks(&mus[worst]);
            peaks.push(block_peaks(&mus[last]));
            // Only the parent and its two children change the per-point sums.
            by_inputs!(
                d,
                apply_n(
                    &tr,
                    &leaves,
                    &mus,
                    [&mus[worst], &mus[last], &mu_parent],
                    [&leaves[worst].w, &leaves[last].w, &parent.w],
                    (&near.0, &near.1),
                    &[worst, last],
                    &peaks,
                    &mut st
                )
            );
            pool.give(mu_parent);
            if let Some(v) = val.as_mut() {
                v.replace(&parent, [&leaves[worst], &leaves[last]]);
            }
            record(&leaves, &mus, &st, val.as_ref(), &mut history);
            snapshots.push(leaves.clone());
            progress(leaves.len());
        }

        let pick = match p.termination {
            Termination::MaxModels => history.len() - 1,
            Termination::Aicc => argmin(history.iter().map(|h| h.aicc.unwrap_or(f64::INFINITY))),
            Termination::Validation => match validation {
                Some(_) => argmin(history.iter().map(|h| h.nrmse_validation.unwrap_or(f64::INFINITY))),
                None => history.len() - 1,
            },
        };
        Ok(Fitted { model: make_model(&snapshots[pick]), history, k_sigma: p.k_sigma, snapshots, lo, hi })
    }
}

/// A validation record's per-point sums over the current local models (see `fit_in_pool`).
struct ValSums<'a> {
    /// the Gaussians' points: inputs scaled by the training box and clamped to it, as
    /// `LoliModel::eval` takes them
    tr: Trainer<'a>,
    /// the local models' points: scaled, not clamped (they extrapolate linearly)
    z: Vec<Vec<f64>>,
    s: Vec<f64>,
    num: Vec<f64>,
    mu: Vec<f64>,
}

impl<'a> ValSums<'a> {
    fn new(v: &Dataset<'a>, lo: &[f64], hi: &[f64], train: &Trainer, root: &Leaf) -> Self {
        let d = lo.len();
        let n = v.y.len();
        let z: Vec<Vec<f64>> = (0..d).map(|j| v.x[j].iter().map(|x| (x - lo[j]) / (hi[j] - lo[j])).collect()).collect();
        let zc = z.iter().map(|c| c.iter().map(|x| x.clamp(0.0, 1.0)).collect()).collect();
        let ranges = (0..n.div_ceil(CHUNK)).map(|c| c * CHUNK..((c + 1) * CHUNK).min(n)).collect();
        let tr = Trainer { d, n, z: zc, y: v.y, k: train.k, ridge: train.ridge, ranges, lazy: train.lazy };
        let mut out = ValSums { tr, z, s: vec![0.0; n], num: vec![0.0; n], mu: vec![0.0; n] };
        out.add(root, 1.0);
        out
    }
    /// Adds `sign` times the leaf's validity and weighted output to the sums.
    fn add(&mut self, leaf: &Leaf, sign: f64) {
        by_inputs!(self.tr.d, gaussian_n(&self.tr, leaf, &mut self.mu));
        let d = self.tr.d;
        let (z, mu, w) = (&self.z, &self.mu, &leaf.w);
        self.s.par_iter_mut().zip(self.num.par_iter_mut()).enumerate().with_min_len(CHUNK).for_each(|(k, (s, num))| {
            let mut yi = w[0];
            for j in 0..d {
                yi += w[j + 1] * z[j][k];
            }
            *s += sign * mu[k];
            *num += sign * mu[k] * yi;
        });
    }
    fn replace(&mut self, parent: &Leaf, children: [&Leaf; 2]) {
        self.add(parent, -1.0);
        for c in children {
            self.add(c, 1.0);
        }
    }
    /// The NRMSE of the current model; where a point's validities have all underflowed (a
    /// point far outside every Gaussian), the model itself evaluates it.
    fn nrmse(&self, model: impl FnOnce() -> LoliModel) -> f64 {
        let tiny = 1e-200;
        let mut yhat: Vec<f64> = self.num.iter().zip(&self.s).map(|(n, s)| n / s).collect();
        let far: Vec<usize> = (0..yhat.len()).filter(|&k| !(self.s[k] > tiny && yhat[k].is_finite())).collect();
        if !far.is_empty() {
            let m = model();
            let lo = m.lo().to_vec();
            let hi = m.hi().to_vec();
            for k in far {
                let x: Vec<f64> = (0..self.tr.d).map(|j| lo[j] + self.z[j][k] * (hi[j] - lo[j])).collect();
                yhat[k] = m.eval(&x);
            }
        }
        nrmse(self.tr.y, &yhat)
    }
}

fn argmin(it: impl Iterator<Item = f64>) -> usize {
    it.enumerate().fold((0, f64::INFINITY), |(bi, bv), (i, v)| if v < bv { (i, v) } else { (bi, bv) }).0
}

/// Σ_i tr((XᵀQ_iX + R)⁻¹ XᵀQ_i²X): the trace of the global smoother matrix (LMN-Tool's
/// effective number of parameters).
fn tr_effective_parameters(tr: &Trainer, mus: &[Vec<f64>], s: &[f64], ridge: f64) -> f64 {
    let d = tr.d;
    let p = d + 1;
    mus.par_iter()
        .map(|mu| {
            let mut g1 = Gram::new(d);
            let mut g2 = Gram::new(d);
            for k in 0..tr.n {
                let phi = mu[k] / s[k];
                let row = tr.row(k);
                g1.add(&row[..d], 0.0, phi);
                g2.add(&row[..d], 0.0, phi * phi);
            }
            let full = |g: &Gram| DMatrix::<f64>::from_fn(p, p, |a, b| if a <= b { g.g[a * p + b] } else { g.g[b * p + a] });
            let mut a = full(&g1);
            for j in 1..p {
                a[(j, j)] += ridge * g1.sw.max(1e-300);
            }
            match a.clone().cholesky() {
                Some(ch) => (ch.solve(&full(&g2))).trace(),
                None => p as f64,
            }
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::LolimotParams;
    use approx::assert_relative_eq;

    #[test]
    fn an_input_whose_range_overflows_is_refused_by_name() {
        // ±9e307: every value finite, the range 1.8e308 not
        let x: Vec<f64> = (0..200).map(|i| if i % 2 == 0 { 9e307 } else { -9e307 }).collect();
        let v: Vec<f64> = (0..200).map(|i| i as f64 / 200.0).collect();
        let y: Vec<f64> = v.iter().map(|v| 2.0 * v).collect();
        let data = Dataset::new(vec!["v".into(), "X".into()], vec![&v, &x], &y);
        let err = LolimotParams::new().max_models(3).check().unwrap().fit(&data, None).unwrap_err();
        assert!(matches!(err, LolimotError::RangeOverflow { input: 1, .. }), "{err:?}");
        assert!(err.to_string().contains("input 1 ('X') spans"), "{err}");
    }

    #[test]
    fn rejects_bad_hyperparameters_before_fitting() {
        assert_eq!(LolimotParams::new().max_models(0).check().unwrap_err(), LolimotError::InvalidMaxModels(0));
        assert_eq!(LolimotParams::new().k_sigma(-1.0).check().unwrap_err(), LolimotError::InvalidKSigma(-1.0));
        assert!(matches!(LolimotParams::new().ridge(f64::NAN).check().unwrap_err(), LolimotError::InvalidRidge(_)));
    }

    #[test]
    fn the_tree_at_a_smaller_count_is_the_smaller_fit() {
        let n = 3000;
        let x0: Vec<f64> = (0..n).map(|k| (k as f64 * 0.37).sin()).collect();
        let x1: Vec<f64> = (0..n).map(|k| (k as f64 * 0.011).cos()).collect();
        let y: Vec<f64> = x0.iter().zip(&x1).map(|(a, b)| (3.0 * a).tanh() * (1.0 + b * b)).collect();
        let ds = Dataset::new(vec!["x0".into(), "x1".into()], vec![&x0, &x1], &y);
        let big = LolimotParams::new().max_models(30).check().unwrap().fit(&ds, None).unwrap();
        for m in [1, 7, 18] {
            let small = LolimotParams::new().max_models(m).check().unwrap().fit(&ds, None).unwrap();
            let at = big.model_at(m).unwrap();
            assert_eq!(at.n_models(), m);
            for k in (0..n).step_by(97) {
                assert_eq!(at.eval(&[x0[k], x1[k]]), small.model().eval(&[x0[k], x1[k]]), "m {m}, k {k}");
            }
        }
        assert!(big.model_at(31).is_none());
        let cut = big.truncated(7).unwrap();
        assert_eq!(cut.model(), &big.model_at(7).unwrap());
        assert_eq!(cut.history(), &big.history()[..7]);
        assert_eq!(cut.model_at(5), big.model_at(5));
        assert!(cut.model_at(8).is_none() && big.truncated(31).is_none());
    }

    #[test]
    fn recomputing_only_the_losses_that_may_be_largest_grows_the_same_tree() {
        // a sharp kink, a smooth bump and noise, in 2, 3 and 5 inputs: deep trees with many
        // leaves of similar loss; the eager fit also checks, leaf by leaf and split by split,
        // that no loss moved further than the bound the lazy fit trusts
        let n = 6000;
        let mut s = 7u64;
        let mut rnd = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        for d in [2usize, 3, 5] {
            let x: Vec<Vec<f64>> =
                (0..d).map(|j| (0..n).map(|k| (k as f64 * 0.0021 * (j + 1) as f64).sin() + 0.05 * rnd()).collect()).collect();
            let y: Vec<f64> = (0..n)
                .map(|k| (x[0][k] - 0.3).abs() + (-(4.0 * x[d - 1][k]).powi(2)).exp() + 0.2 * x[1][k] * x[0][k] + 0.01 * rnd())
                .collect();
            let names = (0..d).map(|j| format!("x{j}")).collect();
            let ds = Dataset::new(names, x.iter().map(|c| c.as_slice()).collect(), &y);
            let p = LolimotParams::new().max_models(90).check().unwrap();
            let (lazy, eager) = (p.fit(&ds, None).unwrap(), p.fit_eager(&ds).unwrap());
            assert_eq!(lazy.history().len(), 90, "d {d}");
            assert_eq!(lazy.history(), eager.history(), "d {d}");
            assert_eq!(lazy.model(), eager.model(), "d {d}");
        }
    }

    #[test]
    fn one_model_equals_ordinary_least_squares() {
        // y = 3 + 2 x0 − x1 + noise-free: one local model recovers it exactly in physical units.
        let n = 500;
        let x0: Vec<f64> = (0..n).map(|k| (k as f64 * 0.37).sin()).collect();
        let x1: Vec<f64> = (0..n).map(|k| (k as f64 * 0.11).cos() * 5.0).collect();
        let y: Vec<f64> = x0.iter().zip(&x1).map(|(a, b)| 3.0 + 2.0 * a - b).collect();
        let ds = Dataset::new(vec!["x0".into(), "x1".into()], vec![&x0, &x1], &y);
        let f = LolimotParams::new().max_models(1).ridge(0.0).check().unwrap().fit(&ds, None).unwrap();
        let mut g = [0.0; 2];
        let y0 = f.model().eval_grad(&[0.2, 1.0], &mut g);
        assert_relative_eq!(y0, 3.0 + 0.4 - 1.0, epsilon = 1e-9);
        assert_relative_eq!(g[0], 2.0, epsilon = 1e-9);
        assert_relative_eq!(g[1], -1.0, epsilon = 1e-9);
    }

    #[test]
    fn weighted_least_squares_matches_a_direct_qr_solve() {
        let n = 300;
        let z: Vec<f64> = (0..n).map(|k| k as f64 / n as f64).collect();
        let y: Vec<f64> = z.iter().map(|z| (6.0 * z).sin() + 0.1 * z * z).collect();
        let w: Vec<f64> = z.iter().map(|z| (-((z - 0.3) / 0.2f64).powi(2)).exp()).collect();
        let mut g = Gram::new(1);
        for k in 0..n {
            g.add(&[z[k]], y[k], w[k]);
        }
        let ours = g.solve(0.0);
        // √w-weighted rows, solved by QR: minimises Σ w e².
        let a = DMatrix::from_fn(n, 2, |r, c| w[r].sqrt() * if c == 0 { 1.0 } else { z[r] });
        let b = DVector::from_fn(n, |r, _| w[r].sqrt() * y[r]);
        let qr = a.qr();
        let sol = qr.r().solve_upper_triangular(&(qr.q().transpose() * b)).unwrap();
        assert_relative_eq!(ours[0], sol[0], epsilon = 1e-9);
        assert_relative_eq!(ours[1], sol[1], epsilon = 1e-9);
    }

    #[test]
    fn finds_the_kink_of_a_piecewise_linear_function() {
        // y = |x0 − 0.5| depends on x0 only: every split must be along x0, the first at its kink.
        let n = 4000;
        let x0: Vec<f64> = (0..n).map(|k| ((k * 7919) % n) as f64 / n as f64).collect();
        let x1: Vec<f64> = (0..n).map(|k| ((k * 104729) % n) as f64 / n as f64).collect();
        let y: Vec<f64> = x0.iter().map(|x| (x - 0.5).abs()).collect();
        let ds = Dataset::new(vec!["x0".into(), "x1".into()], vec![&x0, &x1], &y);
        let f = LolimotParams::new().max_models(2).check().unwrap().fit(&ds, None).unwrap();
        let locals = f.model().locals();
        let mut c0: Vec<f64> = locals.iter().map(|m| m.centre[0]).collect();
        c0.sort_by(|a, b| a.partial_cmp(b).unwrap());
        assert_relative_eq!(c0[0], 0.25, epsilon = 0.01);
        assert_relative_eq!(c0[1], 0.75, epsilon = 0.01);
        assert!(locals.iter().all(|m| (m.centre[1] - 0.5).abs() < 1e-9), "no split along x1");
        // Slopes ≈ ∓1 on either side.
        let mut g = [0.0; 2];
        f.model().eval_grad(&[0.1, 0.5], &mut g);
        assert!(g[0] < -0.8 && g[1].abs() < 0.05, "{g:?}");
        f.model().eval_grad(&[0.9, 0.5], &mut g);
        assert!(g[0] > 0.8, "{g:?}");
        // More models: the error falls by an order of magnitude.
        let f = LolimotParams::new().max_models(8).check().unwrap().fit(&ds, None).unwrap();
        let h = f.history();
        assert_eq!(h.len(), 8);
        assert!(h[7].nrmse_train < 0.1 * h[0].nrmse_train, "{h:?}");
    }

    #[test]
    fn recovers_a_piecewise_linear_function_in_two_inputs() {
        // Continuous, with kinks along x1 at 0.5 and along x0 at 0.25: the tree must find both.
        let n = 6000;
        let x0: Vec<f64> = (0..n).map(|k| ((k * 7919) % n) as f64 / n as f64).collect();
        let x1: Vec<f64> = (0..n).map(|k| ((k * 104729 + 17) % n) as f64 / n as f64).collect();
        let f = |a: f64, b: f64| a + 2.0 * (b - 0.5).max(0.0) - 3.0 * (0.25 - a).max(0.0);
        let y: Vec<f64> = x0.iter().zip(&x1).map(|(a, b)| f(*a, *b)).collect();
        let ds = Dataset::new(vec!["x0".into(), "x1".into()], vec![&x0, &x1], &y);
        let fit = LolimotParams::new().max_models(12).check().unwrap().fit(&ds, None).unwrap();
        assert!(fit.history()[11].nrmse_train < 0.05, "{:?}", fit.history().last());
        // Far from the kinks the model is close to the local planes (range of y ≈ 2).
        for (a, b) in [(0.1, 0.15), (0.1, 0.85), (0.85, 0.85), (0.85, 0.15)] {
            assert_relative_eq!(fit.model().eval(&[a, b]), f(a, b), epsilon = 0.05);
        }
        let splits_x1 = fit.model().locals().iter().filter(|m| (m.centre[1] - 0.5).abs() > 1e-9).count();
        let splits_x0 = fit.model().locals().iter().filter(|m| (m.centre[0] - 0.5).abs() > 1e-9).count();
        assert!(splits_x1 > 0 && splits_x0 > 0);
    }

    #[test]
    fn aicc_and_validation_termination_pick_from_history() {
        let n = 2000;
        let x: Vec<f64> = (0..n).map(|k| k as f64 / n as f64).collect();
        let y: Vec<f64> = x.iter().map(|x| (8.0 * x).sin()).collect();
        let ds = Dataset::new(vec!["x".into()], vec![&x], &y);
        let f = LolimotParams::new().max_models(15).termination(Termination::Aicc).check().unwrap().fit(&ds, None).unwrap();
        let best = f.history().iter().map(|h| h.aicc.unwrap()).fold(f64::INFINITY, f64::min);
        let chosen = f.history().iter().find(|h| h.models == f.model().n_models()).unwrap();
        assert_eq!(chosen.aicc.unwrap(), best);
        let f = LolimotParams::new().max_models(15).termination(Termination::Validation).check().unwrap().fit(&ds, Some(&ds)).unwrap();
        let chosen = f.history().iter().find(|h| h.models == f.model().n_models()).unwrap();
        let best = f.history().iter().map(|h| h.nrmse_validation.unwrap()).fold(f64::INFINITY, f64::min);
        assert_eq!(chosen.nrmse_validation.unwrap(), best);
    }

    #[test]
    fn the_kept_validation_error_equals_a_prediction_at_every_model_count() {
        // a validation record that reaches outside the training box (the Gaussians see it
        // clamped, the local models extrapolate)
        let n = 3000;
        let x1: Vec<f64> = (0..n).map(|k| (k as f64 * 0.37).sin()).collect();
        let x2: Vec<f64> = (0..n).map(|k| (k as f64 * 0.11).cos()).collect();
        let y: Vec<f64> = x1.iter().zip(&x2).map(|(a, b)| (3.0 * a).tanh() * b + 0.3 * a * a).collect();
        let v1: Vec<f64> = (0..700).map(|k| 1.3 * (k as f64 * 0.53).sin()).collect();
        let v2: Vec<f64> = (0..700).map(|k| 1.2 * (k as f64 * 0.29).cos()).collect();
        let vy: Vec<f64> = v1.iter().zip(&v2).map(|(a, b)| (3.0 * a).tanh() * b + 0.3 * a * a).collect();
        let names = vec!["a".to_string(), "b".to_string()];
        let ds = Dataset::new(names.clone(), vec![&x1, &x2], &y);
        let vs = Dataset::new(names, vec![&v1, &v2], &vy);
        for m in [1, 2, 7, 30] {
            let f = LolimotParams::new().max_models(m).check().unwrap().fit(&ds, Some(&vs)).unwrap();
            let direct = nrmse(&vy, &predict(f.model(), &[&v1, &v2]));
            let kept = f.history().last().unwrap().nrmse_validation.unwrap();
            assert_relative_eq!(kept, direct, max_relative = 1e-9);
            // the vectorized prediction is the model's own scalar evaluation
            for k in (0..700).step_by(13) {
                let p = predict(f.model(), &[&v1[k..k + 1], &v2[k..k + 1]])[0];
                assert_relative_eq!(p, f.model().eval(&[v1[k], v2[k]]), max_relative = 1e-12, epsilon = 1e-12);
            }
        }
    }

    #[test]
    fn data_errors_name_the_input() {
        let x = vec![1.0; 100];
        let y: Vec<f64> = (0..100).map(|k| k as f64).collect();
        let ds = Dataset::new(vec!["v".into()], vec![&x], &y);
        let e = LolimotParams::new().check().unwrap().fit(&ds, None).unwrap_err();
        assert_eq!(e.to_string(), "input 0 ('v') is constant over the training data: it cannot be scaled");
        let mut x2 = y.clone();
        x2[42] = f64::NAN;
        let ds = Dataset::new(vec!["a".into()], vec![&x2], &y);
        let e = LolimotParams::new().check().unwrap().fit(&ds, None).unwrap_err();
        assert!(e.to_string().contains("sample 42"));
    }
}
