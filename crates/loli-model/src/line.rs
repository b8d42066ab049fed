//! The model along one input with the others held: the quarter car's implicit acceleration
//! moves only l̈ while Newton iterates, so every Gaussian's and every local model's share of
//! the other inputs is summed once per solve, and the models whose validity stays below
//! e^−[`DROP`] of the largest everywhere on the line are left out (together they change F by
//! less than a rounding error). An iteration then costs one exponential per model that matters
//! on the line, not a pass over every model and input. The solve itself passes only over the
//! members that can matter while the other inputs stay near where they were ([`Live`]), with
//! an exponential that vectorizes ([`exp_neg`]).
//!
//! Along the line the well-posedness margin m(z) = 1 + κ·∂F/∂z has the pair form of
//! [`crate::wellposed`], m = Σ_p Σ_q φ_p φ_q t_pq with t_pq = 1 + κ/2 (w_p + w_q +
//! (g_p − g_q)(y_p − y_q)); in one dimension (g_p − g_q)(y_p − y_q) is a quadratic in z, so each
//! pair has its exact range on an interval, and a short branch and bound over the acceleration
//! proves m > threshold on the whole line, or finds a point where it is not.

use crate::model::{LoliModel, MAX_INPUTS};
use std::cell::{Cell, RefCell};

/// Exponent gap below which a model is left out of the line (e^−50 ≈ 2·10⁻²²).
pub const DROP: f64 = 50.0;
/// Exponent gap below which a model's validity is lumped with the negligible rest in a bound
/// (e^−25 ≈ 10⁻¹¹: their pairs, at the floor of t, cannot move the bound's first digits).
const CUT: f64 = 25.0;

/// The model along input `a`, the other inputs fixed: the local models that share their
/// Gaussian along a blended into one (their relative validities do not change along a, so the
/// blend is exact), the groups negligible everywhere on the line left out.
#[derive(Debug, Clone, Default)]
pub struct Line {
    lo: f64,
    span: f64,
    /// per kept group: the other inputs' log-validity, its centre and 1/σ² along a, its output
    /// without the a term, its weight on a (scaled coordinates)
    e: Vec<f64>,
    c: Vec<f64>,
    is2: Vec<f64>,
    y0: Vec<f64>,
    wa: Vec<f64>,
    /// groups left out
    pub dropped: usize,
    /// for a floor of the pair terms: max |g| over every group; max |y| and min(0, w_a) over
    /// the kept groups, and where any is dropped, over every model's weights
    floor_parts: (f64, f64, f64),
    /// scratch: each model's exponent and output without the a term (in group order), each
    /// group's largest exponent on the line
    ex: Vec<f64>,
    ym: Vec<f64>,
    top: Vec<f64>,
    /// scratch: each live member's group's largest exponent, then its validity relative to it
    gx: Vec<f64>,
    mu: Vec<f64>,
    /// what the held inputs' share of the live members' sums is for (see
    /// [`Line::rebuild_held`]): model, line input, mask, values
    held_key: Option<(u64, usize, u32, [u64; MAX_INPUTS])>,
    /// the members that may matter while the other inputs stay near their last values
    live: Live,
    /// the proof's buffers, reused from solve to solve, and how many equal parts of the range
    /// the last proof needed (lines from solve to solve are alike: a line that needed the
    /// branch and bound is likely followed by one that does)
    scratch: RefCell<Scratch>,
    pieces: Cell<usize>,
    /// the pair term that kept the last line from a proof without validities
    short: Cell<(usize, usize)>,
}

/// Scaled inputs, as they are and clamped to the box (the validities see the clamped ones).
fn scaled(m: &LoliModel, x: &[f64]) -> ([f64; MAX_INPUTS], [f64; MAX_INPUTS]) {
    let mut z = [0.0; MAX_INPUTS];
    let mut zc = [0.0; MAX_INPUTS];
    for j in 0..m.n_inputs() {
        z[j] = (x[j] - m.lo()[j]) / (m.hi()[j] - m.lo()[j]);
        zc[j] = z[j].clamp(0.0, 1.0);
    }
    (z, zc)
}

/// How far, in scaled units, the inputs other than a may move from where a [`Live`] set was
/// built before it is built again. It decides the cost alone, never the result: a wider reach keeps
/// more members, a narrower one builds the set more often. Of 1/16, 1/32, 1/64 and 1/128, 1/32
/// came within 0.2 % of the fewest instructions for both models of the main job's loops (the
/// measured MR damper, 8 inputs, and the semi-active rig model, 6) in the quarter car; again
/// among 1/16, 1/32 and 1/64 once the set also left out whole groups (MR 197, 189, 198 M
/// instructions over 2 s; semi-active 772, 765, 764 M).
const REACH: f64 = 1.0 / 32.0;

/// The members of every group along a that can come within e^−[`DROP`] of their group's largest
/// for any value of the other inputs in a box around where the set was built, gathered with
/// their columns (and the held inputs' share of their sums, kept while those inputs stay). A
/// member left out is below e^−DROP of a group mate at every point of that box, and inside a
/// solve such a member counts exactly 0 either way, so the sums over the live members are the
/// sums over all, bit for bit.
#[derive(Debug, Clone, Default)]
struct Live {
    /// what the set is for (model, line input, held inputs) and, per other input, its box
    /// (clamped scaled coordinates)
    key: Option<(u64, usize, u32)>,
    lo: [f64; MAX_INPUTS],
    hi: [f64; MAX_INPUTS],
    /// per group: where its live members start (one past the last group: their number)
    start: Vec<usize>,
    /// per live member: the held inputs' exponent sum and output, w_0, the weight on a
    es: Vec<f64>,
    ys: Vec<f64>,
    w0: Vec<f64>,
    wa: Vec<f64>,
    /// per other input, the held ones first (a column of live members each): centre, 1/σ², weight
    c: Vec<f64>,
    is2: Vec<f64>,
    w: Vec<f64>,
    /// the live members (in group order), and scratch: each model's exponent bounds over the box
    members: Vec<usize>,
    up: Vec<f64>,
    dn: Vec<f64>,
    /// per group, for the model and line input in `consts_for`: half its exponent's fall to the
    /// farthest and to the nearest end of the line, and the logarithm of its size (above that of
    /// its validities' sum, each validity at most 1); over all groups the largest |∂ exponent /
    /// ∂z|, and over all models max |w_0|, max |w_a| (in `w_abs[0]`, `w_abs[a + 1]`), max |w_j|
    /// and min(0, w_a) (for the floor of the pair terms)
    consts_for: Option<(u64, usize)>,
    far_drop: Vec<f64>,
    near_drop: Vec<f64>,
    ln_size: Vec<f64>,
    gm: f64,
    w_abs: [f64; MAX_INPUTS + 1],
    wa_lo: f64,
    /// per group: left out of every line through the box (no member within DROP of the floor),
    /// and scratch: its largest exponent there, with its size's logarithm
    out: Vec<bool>,
    tops: Vec<f64>,
    /// the groups not left out, in order
    inside: Vec<Inside>,
}

/// A group a [`Live`] set keeps: its live members, and its constants along a.
#[derive(Debug, Clone, Copy, Default)]
struct Inside {
    members: (usize, usize),
    far_drop: f64,
    near_drop: f64,
    c: f64,
    is2: f64,
}

impl Live {
    fn consts(&mut self, g: &crate::model::Grouping, a: usize) {
        let (st, n) = (g.stride, g.start[g.c.len()]);
        let d = g.cols_w.len() / st - 1;
        for v in [&mut self.far_drop, &mut self.near_drop, &mut self.ln_size] {
            v.clear();
        }
        self.gm = 0.0;
        for k in 0..g.c.len() {
            let (far, near) = reach(g.c[k], 0.0, 1.0);
            self.far_drop.push(0.5 * far * far * g.is2[k]);
            self.near_drop.push(0.5 * near * near * g.is2[k]);
            self.gm = self.gm.max(far * g.is2[k]);
            self.ln_size.push(((g.start[k + 1] - g.start[k]) as f64).ln());
        }
        self.w_abs = [0.0; MAX_INPUTS + 1];
        for j in 0..=d {
            self.w_abs[j] = g.cols_w[j * st..j * st + n].iter().fold(0.0, |m: f64, &w| m.max(w.abs()));
        }
        self.wa_lo = g.cols_w[(a + 1) * st..(a + 1) * st + n].iter().fold(0.0, |m: f64, &w| m.min(w));
    }

    fn covers(&self, key: (u64, usize, u32), boxed: &[usize], zc: &[f64; MAX_INPUTS]) -> bool {
        self.key == Some(key) && boxed.iter().enumerate().all(|(jj, &j)| self.lo[jj] <= zc[j] && zc[j] <= self.hi[jj])
    }

    fn build(&mut self, g: &crate::model::Grouping, a: usize, key: (u64, usize, u32), boxed: &[usize], zc: &[f64; MAX_INPUTS]) {
        let st = g.stride;
        self.key = Some(key);
        // every model's exponent sum at its nearest and its farthest over the box
        self.up.clear();
        self.up.resize(st, 0.0);
        self.dn.clear();
        self.dn.resize(st, 0.0);
        for (jj, &j) in boxed.iter().enumerate() {
            let (p, q) = ((zc[j] - REACH).max(0.0), (zc[j] + REACH).min(1.0));
            (self.lo[jj], self.hi[jj]) = (p, q);
            add_reach(&mut self.up, &mut self.dn, &g.cols_c[j * st..(j + 1) * st], &g.cols_is2[j * st..(j + 1) * st], p, q);
        }
        if self.consts_for != Some((key.0, a)) {
            self.consts(g, a);
            self.consts_for = Some((key.0, a));
        }
        // A group whose largest exponent anywhere in the box, with its size's logarithm, stays
        // below the line's floor there (each group's largest exponent is at least its best
        // member's farthest) by DROP is left out of every line through the box: it is not
        // gathered at all.
        let ng = g.c.len();
        self.out.clear();
        let mut floor_lo = f64::NEG_INFINITY;
        self.tops.clear();
        for k in 0..ng {
            let members = g.start[k]..g.start[k + 1];
            let near = -0.5 * self.up[members.clone()].iter().fold(f64::INFINITY, |m, &d| if d < m { d } else { m });
            let far = -0.5 * self.dn[members].iter().fold(f64::INFINITY, |m, &d| if d < m { d } else { m });
            floor_lo = floor_lo.max(far - self.far_drop[k]);
            self.tops.push(near + self.ln_size[k] - self.near_drop[k]);
        }
        for &top in &self.tops {
            self.out.push(top < floor_lo - DROP - 1e-9 * (1.0 + top.abs() + floor_lo.abs()));
        }
        self.start.clear();
        self.members.clear();
        for k in 0..ng {
            self.start.push(self.members.len());
            if self.out[k] {
                continue;
            }
            let members = g.start[k]..g.start[k + 1];
            // the group's largest is at least its best member's farthest; a member whose
            // nearest stays below that by DROP (and by a rounding margin) is never added
            let sure = -0.5 * self.dn[members.clone()].iter().fold(f64::INFINITY, |m, &d| if d < m { d } else { m });
            for r in members {
                let up = -0.5 * self.up[r];
                if !(up < sure - DROP - 1e-9 * (1.0 + up.abs() + sure.abs())) {
                    self.members.push(r);
                }
            }
        }
        self.start.push(self.members.len());
        self.inside.clear();
        for k in (0..ng).filter(|&k| !self.out[k]) {
            let (far_drop, near_drop) = (self.far_drop[k], self.near_drop[k]);
            self.inside.push(Inside { members: (self.start[k], self.start[k + 1]), far_drop, near_drop, c: g.c[k], is2: g.is2[k] });
        }
        let (live, n) = (&self.members, self.members.len());
        for v in [&mut self.w0, &mut self.wa] {
            v.resize(n, 0.0);
        }
        for v in [&mut self.c, &mut self.is2, &mut self.w] {
            v.resize(n * boxed.len(), 0.0);
        }
        gather(&mut self.w0, &g.cols_w[..st], live);
        gather(&mut self.wa, &g.cols_w[(a + 1) * st..(a + 2) * st], live);
        for (jj, &j) in boxed.iter().enumerate() {
            let col = jj * n..(jj + 1) * n;
            gather(&mut self.c[col.clone()], &g.cols_c[j * st..(j + 1) * st], live);
            gather(&mut self.is2[col.clone()], &g.cols_is2[j * st..(j + 1) * st], live);
            gather(&mut self.w[col], &g.cols_w[(j + 1) * st..(j + 2) * st], live);
        }
    }
}

// The hot loops, each a function of its own: LLVM knows that slices passed as arguments do not
// overlap (Rust marks them noalias), and only then vectorizes them without run-time checks.

/// One input's share of the exponent sums (z − c)²/σ² and of the outputs w·z.
fn add_share(ex: &mut [f64], ym: &mut [f64], c: &[f64], is2: &[f64], w: &[f64], zc: f64, z: f64) {
    pulp::Arch::new().dispatch(
        #[inline(always)]
        || {
            let n = ex.len();
            let (ym, c, is2, w) = (&mut ym[..n], &c[..n], &is2[..n], &w[..n]);
            for i in 0..n {
                let dz = zc - c[i];
                ex[i] += dz * dz * is2[i];
                ym[i] += w[i] * z;
            }
        },
    )
}

/// One input's share of the exponent sums at their nearest (`up`) and farthest (`dn`) over
/// [p, q].
fn add_reach(up: &mut [f64], dn: &mut [f64], c: &[f64], is2: &[f64], p: f64, q: f64) {
    pulp::Arch::new().dispatch(
        #[inline(always)]
        || {
            let n = up.len();
            let (dn, c, is2) = (&mut dn[..n], &c[..n], &is2[..n]);
            for i in 0..n {
                let (far, near) = reach(c[i], p, q);
                up[i] += near * near * is2[i];
                dn[i] += far * far * is2[i];
            }
        },
    )
}

/// `out[i] = col[idx[i]]`.
fn gather(out: &mut [f64], col: &[f64], idx: &[usize]) {
    for (o, &r) in out.iter_mut().zip(idx) {
        *o = col[r];
    }
}

/// Validities relative to the group's largest exponent `gx`: below e^−DROP exactly nothing,
/// so which members a [`Live`] set keeps changes no bit.
fn validities(mu: &mut [f64], ex: &[f64], gx: &[f64]) {
    pulp::Arch::new().dispatch(
        #[inline(always)]
        || {
            let n = mu.len();
            let (ex, gx) = (&ex[..n], &gx[..n]);
            for i in 0..n {
                let rel = ex[i] - gx[i];
                mu[i] = if rel < -DROP { 0.0 } else { exp_neg(rel) };
            }
        },
    )
}

/// Taylor's coefficients of e^r from r¹³ down to r⁰, for Horner's scheme on |r| ≤ ln 2 / 2 (the
/// rest below 2·10⁻¹⁷): [`exp_neg`]'s, and lolimot's vector exponential's.
pub const EXP_SERIES: [f64; 14] = [
    1.0 / 6_227_020_800.0,
    1.0 / 479_001_600.0,
    1.0 / 39_916_800.0,
    1.0 / 3_628_800.0,
    1.0 / 362_880.0,
    1.0 / 40_320.0,
    1.0 / 5_040.0,
    1.0 / 720.0,
    1.0 / 120.0,
    1.0 / 24.0,
    1.0 / 6.0,
    0.5,
    1.0,
    1.0,
];

/// e^x for x ≤ 0 to within a few ulp (below −708, e^−708: a validity that small only ever
/// adds to a sum that holds a 1), branch-free so that a loop over it vectorizes: Cody and
/// Waite's reduction x = k·ln 2 + r, |r| ≤ ln 2 / 2, Taylor's series of e^r to r¹³ (the rest
/// below 2·10⁻¹⁷), and 2^k put into the exponent bits. NaN stays NaN. (lolimot's kernels have
/// one with fused multiply-adds where the machine has them; this one keeps to plain operations,
/// so that the FMU gives the same bits on every machine.)
#[inline(always)]
pub(crate) fn exp_neg(x: f64) -> f64 {
    // adding 1.5·2⁵² rounds to an integer, which then sits in the low mantissa bits
    const ROUND: f64 = 6755399441055744.0;
    const LN2_HI: f64 = 0.693_147_180_369_123_8;
    const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
    let x = if x < -708.0 { -708.0 } else { x };
    let t = x * std::f64::consts::LOG2_E + ROUND;
    let k = t - ROUND;
    let r = (x - k * LN2_HI) - k * LN2_LO;
    let mut p = EXP_SERIES[0];
    for c in &EXP_SERIES[1..] {
        p = p * r + c;
    }
    // the low 12 bits of t's mantissa hold k + 2⁵¹ ≡ k (mod 2¹²): k + 1023 is 2^k's biased exponent
    p * f64::from_bits(t.to_bits().wrapping_add(1023) << 52)
}

/// e^x for x ≤ 0, 0 below −708 (a bound's validities relative to the largest: one that small
/// changes no sum it is in), without a call into libm.
#[inline(always)]
fn exp_le0(x: f64) -> f64 {
    if x < -708.0 {
        0.0
    } else {
        exp_neg(x)
    }
}

/// The farthest and the nearest distance from c to [p, q].
#[inline(always)]
fn reach(c: f64, p: f64, q: f64) -> (f64, f64) {
    // (comparisons rather than f64::max, whose NaN rule costs a vector loop three instructions)
    let (dp, dq) = ((c - p).abs(), (q - c).abs());
    let (above, below) = (c - q, p - c);
    let near = if above > below { above } else { below };
    (if dp > dq { dp } else { dq }, if near > 0.0 { near } else { 0.0 })
}

impl Line {
    /// The line through `x` (physical units; `x[a]` is ignored) along input `a`.
    pub fn new(m: &LoliModel, x: &[f64], a: usize) -> Line {
        let mut line = Line { lo: m.lo()[a], span: m.hi()[a] - m.lo()[a], ..Default::default() };
        line.rebuild(m, x, a);
        line
    }

    /// [`Line::new`] into the same buffers.
    pub fn rebuild(&mut self, m: &LoliModel, x: &[f64], a: usize) {
        self.rebuild_held(m, x, a, 0);
    }

    /// [`Line::rebuild`] for a caller that holds the inputs in the bit mask `held` between
    /// rebuilds (an integrator holds the lags and the external inputs over a step and moves the
    /// velocity at every stage): their share of the live members' sums is kept and reused while
    /// their values stay the same. The sums add the held inputs first, then the others, whether
    /// or not the held share was kept, so a line depends on its inputs alone.
    pub fn rebuild_held(&mut self, m: &LoliModel, x: &[f64], a: usize, held: u32) {
        let d = m.n_inputs();
        let held = held & !(1u32 << a) & ((1u32 << d) - 1);
        let (z, zc) = scaled(m, x);
        self.lo = m.lo()[a];
        self.span = m.hi()[a] - m.lo()[a];
        let g = m.grouping(a);
        let ng = g.c.len();
        let (mut held_j, mut vary_j) = ([0usize; MAX_INPUTS], [0usize; MAX_INPUTS]);
        let (mut nh, mut nv) = (0, 0);
        for j in (0..d).filter(|&j| j != a) {
            if held & (1 << j) != 0 {
                held_j[nh] = j;
                nh += 1;
            } else {
                vary_j[nv] = j;
                nv += 1;
            }
        }
        // the inputs other than a, the held ones first: the order the sums add them in
        let mut boxed = [0usize; MAX_INPUTS];
        boxed[..nh].copy_from_slice(&held_j[..nh]);
        boxed[nh..nh + nv].copy_from_slice(&vary_j[..nv]);
        let boxed = &boxed[..nh + nv];
        let mut key = [0u64; MAX_INPUTS];
        for &j in &held_j[..nh] {
            key[j] = x[j].to_bits();
        }
        let key = (m.id(), a, held, key);
        let gathered = !self.live.covers((m.id(), a, held), boxed, &zc);
        if gathered {
            self.live.build(g, a, (m.id(), a, held), boxed, &zc);
        }
        let lv = &mut self.live;
        let n = lv.wa.len();
        // the held inputs' share of the live members' sums: their exponent sums, and their
        // outputs from w_0 on, kept while the held inputs stay
        if gathered || self.held_key != Some(key) {
            lv.es.clear();
            lv.es.resize(n, 0.0);
            lv.ys.clear();
            lv.ys.extend_from_slice(&lv.w0);
            for (jj, &j) in boxed[..nh].iter().enumerate() {
                let col = jj * n..(jj + 1) * n;
                add_share(&mut lv.es, &mut lv.ys, &lv.c[col.clone()], &lv.is2[col.clone()], &lv.w[col], zc[j], z[j]);
            }
            self.held_key = Some(key);
        }
        // then the moving inputs' share (a's own left out)
        let lv = &self.live;
        self.ex.clear();
        self.ex.extend_from_slice(&lv.es);
        self.ym.clear();
        self.ym.extend_from_slice(&lv.ys);
        for (jj, &j) in boxed.iter().enumerate().skip(nh) {
            let col = jj * n..(jj + 1) * n;
            add_share(&mut self.ex, &mut self.ym, &lv.c[col.clone()], &lv.is2[col.clone()], &lv.w[col], zc[j], z[j]);
        }
        for e in &mut self.ex {
            *e *= -0.5;
        }
        // every member's validity relative to its group's largest, in one pass that vectorizes
        // (libm's exp is a call per member)
        self.gx.resize(n, 0.0);
        self.mu.resize(n, 0.0);
        let inside = &lv.inside;
        for gi in inside {
            let members = gi.members.0..gi.members.1;
            let mut gmax = f64::NEG_INFINITY;
            for &e in &self.ex[members.clone()] {
                if e > gmax {
                    gmax = e;
                }
            }
            self.gx[members].fill(gmax);
        }
        validities(&mut self.mu, &self.ex, &self.gx);
        let ni = inside.len();
        for v in [&mut self.e, &mut self.y0, &mut self.wa, &mut self.top] {
            v.resize(ni, 0.0);
        }
        // each group's blend (only the groups some line through the box may keep): validity-
        // weighted output and a-weight; the largest exponent the line is sure to reach
        // somewhere, and each group's largest (comparisons rather than f64::max, whose NaN rule
        // is the same here and costs more)
        let mut floor = f64::NEG_INFINITY;
        for (r, gi) in inside.iter().enumerate() {
            let members = gi.members.0..gi.members.1;
            let gmax = self.gx[members.start];
            let [mut sw, mut sy, mut swa] = [0.0f64; 3];
            let mu = &self.mu[members.clone()];
            let (y, wa) = (&self.ym[members.clone()][..mu.len()], &lv.wa[members][..mu.len()]);
            for i in 0..mu.len() {
                sw += mu[i];
                sy += mu[i] * y[i];
                swa += mu[i] * wa[i];
            }
            // (a group of one, or whose members but one are negligible, needs no logarithm)
            let (e, y0, wa) = (if sw == 1.0 { gmax } else { gmax + sw.ln() }, sy / sw, swa / sw);
            let sure = e - gi.far_drop;
            if sure > floor {
                floor = sure;
            }
            self.top[r] = e - gi.near_drop;
            (self.e[r], self.y0[r], self.wa[r]) = (e, y0, wa);
        }
        // keep the groups that come within DROP of the floor somewhere on the line
        self.c.clear();
        self.is2.clear();
        let (mut kept, mut ym, mut wmin) = (0, 0.0f64, 0.0f64);
        for (r, gi) in inside.iter().enumerate() {
            if self.top[r] < floor - DROP {
                continue;
            }
            let (y0, wa) = (self.y0[r], self.wa[r]);
            let big = y0.abs().max((y0 + wa).abs());
            if big > ym {
                ym = big;
            }
            if wa < wmin {
                wmin = wa;
            }
            (self.e[kept], self.y0[kept], self.wa[kept]) = (self.e[r], y0, wa);
            self.c.push(gi.c);
            self.is2.push(gi.is2);
            kept += 1;
        }
        self.dropped = ng - kept;
        if self.dropped > 0 {
            // the dropped groups' outputs and a-weights, bounded by every model's weights (the
            // same bound whichever groups a live set left out): |y| ≤ max|w_0| + Σ_j max|w_j|·|z_j|
            let mut big = lv.w_abs[0] + lv.w_abs[a + 1];
            for j in (0..d).filter(|&j| j != a) {
                big += lv.w_abs[j + 1] * z[j].abs();
            }
            ym = ym.max(big);
            wmin = wmin.min(lv.wa_lo);
        }
        self.floor_parts = (lv.gm, ym, wmin);
        for v in [&mut self.e, &mut self.y0, &mut self.wa] {
            v.truncate(kept);
        }
    }

    /// Groups kept on the line.
    pub fn len(&self) -> usize {
        self.e.len()
    }

    pub fn is_empty(&self) -> bool {
        self.e.is_empty()
    }

    /// F and ∂F/∂x_a (physical units) at x_a.
    pub fn eval_grad(&self, xa: f64) -> (f64, f64) {
        let z = (xa - self.lo) / self.span;
        let (f, dfz) = self.eval_scaled(z);
        (f, dfz / self.span)
    }

    /// F and ∂F/∂z at scaled z (outside [0, 1] the validities stay at the edge's).
    fn eval_scaled(&self, z: f64) -> (f64, f64) {
        let zc = z.clamp(0.0, 1.0);
        let inside = z == zc;
        let ex = |i: usize| {
            let dz = zc - self.c[i];
            self.e[i] - 0.5 * dz * dz * self.is2[i]
        };
        let n = self.len();
        let mut emax = f64::NEG_INFINITY;
        for i in 0..n {
            emax = emax.max(ex(i));
        }
        let (mut s, mut num, mut sa, mut sgy, mut sg) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for i in 0..n {
            let e = ex(i) - emax;
            // below e^−DROP of the largest a model changes F by less than a rounding error
            if e < -DROP {
                continue;
            }
            let mu = e.exp();
            let y = self.y0[i] + self.wa[i] * z;
            s += mu;
            num += mu * y;
            sa += mu * self.wa[i];
            if inside {
                let g = -(zc - self.c[i]) * self.is2[i];
                sgy += mu * g * y;
                sg += mu * g;
            }
        }
        let f = num / s;
        (f, (sa + sgy - f * sg) / s)
    }

    /// The well-posedness margin 1 + κ·∂F/∂z at scaled z.
    fn margin(&self, kappa: f64, z: f64) -> f64 {
        1.0 + kappa * self.eval_scaled(z).1
    }
}

impl Line {
    /// Proves `1 + mu·∂F/∂x_a ≥ threshold` for every x_a on the line: inside the box by a
    /// branch and bound over the pair form, beyond it (validities frozen at the edge, the
    /// margin constant) by the edge's convex combination. `work` caps the pairs weighed.
    pub fn certify(&self, mu: f64, threshold: f64, work: f64) -> LineCertificate {
        let kappa = mu / self.span;
        let floor = self.floor(kappa);
        if let Some(b) = self.weightless_bound(kappa, threshold, floor) {
            let pairs = self.len() * (self.len() + 1) / 2;
            return LineCertificate { outcome: Proof::Proven, bound: b, worst: f64::INFINITY, worst_at: f64::NAN, work: pairs as f64 };
        }
        let scratch = &mut *self.scratch.borrow_mut();
        let (b, mut spent) = self.bound(0.0, 1.0, kappa, threshold, floor, scratch);
        // most lines are proven by one bound over the whole range: then no point is evaluated
        let outside = self.outside_bound(kappa);
        spent += 2.0 * self.len() as f64;
        if b > threshold && outside > threshold {
            return LineCertificate {
                outcome: Proof::Proven,
                bound: b.min(outside),
                worst: f64::INFINITY,
                worst_at: f64::NAN,
                work: spent,
            };
        }
        // then the partition the last branch and bound ended with, as bounds alone (a proof all
        // the same: each part's bound holds on it); where a part falls short, the whole search
        let pieces = self.pieces.get();
        if pieces > 1 && outside > threshold {
            let mut lb = f64::INFINITY;
            for i in 0..pieces {
                let (p, q) = (i as f64 / pieces as f64, (i + 1) as f64 / pieces as f64);
                let (bp, w) = self.bound(p, q, kappa, threshold, floor, scratch);
                spent += w;
                lb = lb.min(bp.max(b));
                if !(lb > threshold) {
                    break;
                }
            }
            if lb > threshold {
                return LineCertificate {
                    outcome: Proof::Proven,
                    bound: lb.min(outside),
                    worst: f64::INFINITY,
                    worst_at: f64::NAN,
                    work: spent,
                };
            }
        }
        let mut worst = (f64::INFINITY, 0.0);
        for z in [-1.0, 2.0, 0.0, 1.0, 0.5] {
            let v = self.margin(kappa, z);
            if !(v >= worst.0) {
                worst = (v, z);
            }
        }
        // intervals still open: (bound, p, q)
        let mut open: Vec<(f64, f64, f64)> = vec![(b, 0.0, 1.0)];
        let outcome = loop {
            if !(worst.0 >= threshold) {
                break Proof::Refuted;
            }
            let Some(k) = (0..open.len()).min_by(|&x, &y| open[x].0.total_cmp(&open[y].0)) else { break Proof::Proven };
            let (b, p, q) = open[k];
            if b > threshold {
                break Proof::Proven;
            }
            if spent >= work || q - p < 1e-9 {
                break Proof::Unproven;
            }
            open.swap_remove(k);
            let mid = 0.5 * (p + q);
            for (l, h) in [(p, mid), (mid, q)] {
                let (bl, w) = self.bound(l, h, kappa, threshold, floor, scratch);
                spent += w;
                let v = self.margin(kappa, 0.5 * (l + h));
                if v < worst.0 {
                    worst = (v, 0.5 * (l + h));
                }
                open.push((bl.max(b), l, h));
            }
        };
        let mut bound = open.iter().map(|o| o.0).fold(f64::INFINITY, f64::min);
        let mut outcome = outcome;
        if outcome == Proof::Proven {
            // the finest part of the partition that proved it, in equal parts (at most 16)
            let finest = open.iter().map(|o| o.2 - o.1).fold(1.0, f64::min);
            self.pieces.set(((1.0 / finest).round() as usize).clamp(1, 16));
            bound = bound.min(outside);
            if !(bound > threshold) {
                outcome = Proof::Unproven;
            }
        }
        LineCertificate { outcome, bound: bound.min(worst.0), worst: worst.0, worst_at: self.lo + self.span * worst.1, work: spent }
    }

    /// A lower bound of every pair term t_pq (the dropped groups' included): |g| ≤ max |g|,
    /// |y| ≤ max |y| and w ≥ min(0, w) over all groups.
    fn floor(&self, kappa: f64) -> f64 {
        let (gmax, ymax, wmin) = self.floor_parts;
        1.0 + kappa * wmin - 2.0 * kappa * gmax * ymax
    }

    /// A bound that needs no validities: when every pair term t_pq of the kept groups clears θ on
    /// the whole range, m − θ = Σ φ_p φ_q (t_pq − θ) is positive whatever the weights, up to the
    /// dropped groups' share r ≤ dropped·e^−DROP (their pairs at the floor): m − θ ≥ (1 − r)²
    /// (min t − θ) + (2r + r²)·min(floor − θ, 0). Beyond the range the margin is a convex
    /// combination of the groups' 1 + κ w_k, the dropped ones' within r. Half of the measured MR damper's
    /// lines in the car are proven so, without an exponential. None when a term falls short.
    fn weightless_bound(&self, kappa: f64, theta: f64, floor: f64) -> Option<f64> {
        let n = self.len();
        let t = |i: usize, j: usize| if i == j { 1.0 + kappa * self.wa[i] } else { self.pair_t(i, j, 0.0, 1.0, kappa) };
        // the term that fell short on the last line first: lines from solve to solve are alike
        let (i0, j0) = self.short.get();
        if i0 <= j0 && j0 < n && !(t(i0, j0) > theta) {
            return None;
        }
        let (mut t_min, mut diag_min) = (f64::INFINITY, f64::INFINITY);
        for i in 0..n {
            for j in i..n {
                let t = t(i, j);
                if !(t > theta) {
                    self.short.set((i, j));
                    return None;
                }
                t_min = t_min.min(t);
                if j == i {
                    diag_min = diag_min.min(t);
                }
            }
        }
        let r = self.dropped as f64 * (-DROP).exp();
        let inside = theta + (1.0 - r) * (1.0 - r) * (t_min - theta) + (2.0 * r + r * r) * (floor - theta).min(0.0);
        // beyond the range: the kept groups' 1 + κ w_k, the dropped ones' share r at the floor
        // of every w
        let beyond = (1.0 - r) * diag_min + r * (1.0 + kappa * self.floor_parts.2).min(diag_min);
        (inside > theta && beyond > theta).then_some(inside.min(beyond))
    }

    /// A lower bound of the margin beyond the a-range: 1 + κ Σ φ_k w_k with the validities at
    /// either edge, a convex combination of the groups' 1 + κ w_k (the negligible ones lumped at
    /// the smallest weight of all).
    fn outside_bound(&self, kappa: f64) -> f64 {
        let mut b = f64::INFINITY;
        for edge in [0.0, 1.0] {
            let ex = |k: usize| {
                let dz = edge - self.c[k];
                self.e[k] - 0.5 * dz * dz * self.is2[k]
            };
            let mut e_star = f64::NEG_INFINITY;
            for k in 0..self.len() {
                let e = ex(k);
                if e > e_star {
                    e_star = e;
                }
            }
            let (mut m, mut rest) = (f64::INFINITY, self.dropped as f64 * (-DROP).exp());
            for k in 0..self.len() {
                let e = ex(k);
                if e < e_star - CUT {
                    rest += (e - e_star).exp();
                } else {
                    m = m.min(1.0 + kappa * self.wa[k]);
                }
            }
            // the lumped groups' share is below rest / (1 + rest)
            let share = rest / (1.0 + rest);
            b = b.min((1.0 - share) * m + share * (1.0 + kappa * self.floor_parts.2).min(m));
        }
        b
    }

    /// A lower bound of t_ij over a ∈ [p, q]: (g_i − g_j)(y_i − y_j) is the quadratic
    /// (α1 z + β1)(α2 z + β2), whose minimum on an interval is at an end or at its vertex.
    fn pair_t(&self, i: usize, j: usize, p: f64, q: f64, kappa: f64) -> f64 {
        let (a1, b1) = (self.is2[j] - self.is2[i], self.c[i] * self.is2[i] - self.c[j] * self.is2[j]);
        let (a2, b2) = (self.wa[i] - self.wa[j], self.y0[i] - self.y0[j]);
        let f = |z: f64| (a1 * z + b1) * (a2 * z + b2);
        let mut lo = f(p).min(f(q));
        let lead = a1 * a2;
        if lead > 0.0 {
            let v = -(a1 * b2 + a2 * b1) / (2.0 * lead);
            if v > p && v < q {
                lo = lo.min(f(v));
            }
        }
        1.0 + 0.5 * kappa * (self.wa[i] + self.wa[j] + lo)
    }

    /// (lower bound of the margin on a ∈ [p, q], pairs weighed). First the sign form,
    /// m − θ = Σ_pq μ_p μ_q (t_pq − θ) / S² with each term at the end of its weight range that
    /// lowers it (no sorting); where that does not clear θ, the knapsack form.
    fn bound(&self, p: f64, q: f64, kappa: f64, theta: f64, floor: f64, sc: &mut Scratch) -> (f64, f64) {
        let n = self.len();
        let range = |k: usize| {
            let (far, near) = reach(self.c[k], p, q);
            (self.e[k] - 0.5 * far * far * self.is2[k], self.e[k] - 0.5 * near * near * self.is2[k])
        };
        // each group's exponent range on [p, q], the largest lower and upper ends; validities
        // are taken relative to the largest possible one, so that none overflows (one that
        // underflows to 0 only makes the bound more cautious)
        sc.rng.clear();
        let (mut e_star, mut top) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        for k in 0..n {
            let (lo, hi) = range(k);
            if lo > e_star {
                e_star = lo;
            }
            if hi > top {
                top = hi;
            }
            sc.rng.push((lo, hi));
        }
        sc.act.clear();
        let mut rest = self.dropped as f64 * (-DROP).exp();
        for k in 0..n {
            let (lo, hi) = sc.rng[k];
            if hi < e_star - CUT {
                rest += (hi - e_star).exp();
            } else {
                sc.act.push((k, exp_le0(lo - top), exp_le0(hi - top)));
            }
        }
        let rest = rest * (e_star - top).exp();
        let act = &sc.act;
        let s_lo: f64 = act.iter().map(|a| a.1).sum();
        let s_hi: f64 = act.iter().map(|a| a.2).sum::<f64>() + rest;
        // t_pq − θ per pair (p ≤ q), in the order of act
        sc.ts.clear();
        let mut lb = 2.0 * rest * s_hi * (floor - theta).min(0.0);
        for (r, &(i, mlo_i, mhi_i)) in act.iter().enumerate() {
            let t = 1.0 + kappa * self.wa[i] - theta;
            sc.ts.push(t);
            lb += if t >= 0.0 { mlo_i * mlo_i * t } else { mhi_i * mhi_i * t };
            for &(j, mlo_j, mhi_j) in &act[r + 1..] {
                let t = self.pair_t(i, j, p, q, kappa) - theta;
                sc.ts.push(t);
                lb += 2.0 * if t >= 0.0 { mlo_i * mlo_j * t } else { mhi_i * mhi_j * t };
            }
        }
        let work = sc.ts.len() as f64;
        let s2 = if lb > 0.0 { s_hi * s_hi } else { s_lo * s_lo };
        let b = theta + lb / s2;
        if b > theta || sc.ts.is_empty() {
            return (if b.is_nan() { f64::NEG_INFINITY } else { b }, work);
        }
        // The knapsack form, tighter where the weights' ranges are wide: normalized weights
        // φ_p φ_q sum to one, so the mass their lower bounds leave goes onto the lowest t first.
        let k = act.len();
        let lo: Vec<f64> = act.iter().map(|a| a.1).collect();
        let hi: Vec<f64> = act.iter().map(|a| a.2).collect();
        let (phi_lo, phi_hi) = normalized_bounds(&lo, &hi, rest);
        sc.items.clear();
        let mut it = sc.ts.iter();
        for r in 0..k {
            for s in r..k {
                let t = *it.next().unwrap_or(&f64::NEG_INFINITY);
                let twice = if s == r { 1.0 } else { 2.0 };
                sc.items.push((t, twice * phi_lo[r] * phi_lo[s], twice * phi_hi[r] * phi_hi[s]));
            }
        }
        let rest_w = if s_lo > 0.0 { (2.0 * rest / s_lo).min(1.0) } else { 1.0 };
        sc.items.push((floor - theta, 0.0, rest_w));
        let base = lowest_mean(&mut sc.items);
        let b = if b.is_nan() { theta + base } else { b.max(theta + base) };
        (if b.is_nan() { f64::NEG_INFINITY } else { b }, work)
    }
}

/// Bounds of the normalized weights φ_k = μ_k / Σ μ from bounds of the μ (and the lumped rest,
/// whose upper bound counts against every φ_k's lower one).
pub(crate) fn normalized_bounds(lo: &[f64], hi: &[f64], rest: f64) -> (Vec<f64>, Vec<f64>) {
    let (others_lo, others_hi) = (sums_without_each(lo), sums_without_each(hi));
    let phi_lo = (0..lo.len()).map(|k| lo[k] / (lo[k] + others_hi[k] + rest)).collect();
    let phi_hi = (0..hi.len()).map(|k| (hi[k] / (hi[k] + others_lo[k])).min(1.0)).collect();
    (phi_lo, phi_hi)
}

/// The smallest mean Σ w·t over weights w ∈ [w_lo, w_hi] that sum to one, for items (t, w_lo,
/// w_hi): the lower bounds at their t, the rest of the unit mass onto the lowest t first (a
/// fractional knapsack). Reorders `items`. No sort: the mass is placed by selection, the few
/// lowest first (the lower bounds usually leave little mass and a few items take it all), then
/// by halves — a part whose room the mass fills is taken whole, otherwise it is halved again —
/// so a wide box, where hundreds of pairs share the mass, costs O(n) and not the rounds of a
/// fixed few that made the selection quadratic (71 % of a car-safe proof's time).
pub(crate) fn lowest_mean(items: &mut [(f64, f64, f64)]) -> f64 {
    const FEW: usize = 8;
    let mut base = 0.0;
    let mut left = 1.0;
    for &(t, wl, _) in items.iter() {
        base += wl * t;
        left -= wl;
    }
    // where the upper bounds cannot hold the mass, the rest goes at the lowest t
    let lowest = items.iter().map(|x| x.0).min_by(f64::total_cmp).unwrap_or(f64::NAN);
    let by_t = |x: &(f64, f64, f64), y: &(f64, f64, f64)| x.0.total_cmp(&y.0);
    let mut rest = &mut items[..];
    let mut k = FEW;
    while left > 0.0 && !rest.is_empty() {
        if rest.len() <= FEW {
            rest.sort_unstable_by(by_t);
            for &(t, wl, wh) in rest.iter() {
                if left <= 0.0 {
                    break;
                }
                let take = (wh - wl).min(left);
                base += take * t;
                left -= take;
            }
            break;
        }
        let r = std::mem::take(&mut rest);
        let k_now = k.min(r.len() - 1);
        r.select_nth_unstable_by(k_now - 1, by_t);
        let (head, tail) = r.split_at_mut(k_now);
        let room: f64 = head.iter().map(|&(_, wl, wh)| wh - wl).sum();
        if room < left {
            for &(t, wl, wh) in head.iter() {
                base += (wh - wl) * t;
            }
            left -= room;
            rest = tail;
            k = rest.len().div_ceil(2);
        } else {
            k = head.len().div_ceil(2);
            rest = head;
        }
    }
    if left > 0.0 {
        base += left * lowest;
    }
    base
}

/// Σ_{j≠k} x_j for every k, without the cancellation of (Σ x) − x_k: where x_k dominates, that
/// difference rounds to 0 and a weight's bound would claim the whole mass.
fn sums_without_each(x: &[f64]) -> Vec<f64> {
    let n = x.len();
    let mut out = vec![0.0; n];
    let mut acc = 0.0;
    for k in 0..n {
        out[k] = acc;
        acc += x[k];
    }
    acc = 0.0;
    for k in (0..n).rev() {
        out[k] += acc;
        acc += x[k];
    }
    out
}

/// Buffers one proof reuses from bound to bound.
#[derive(Debug, Clone, Default)]
struct Scratch {
    rng: Vec<(f64, f64)>,
    act: Vec<(usize, f64, f64)>,
    ts: Vec<f64>,
    items: Vec<(f64, f64, f64)>,
}

/// What a line's proof found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Proof {
    Proven,
    /// a point below the threshold
    Refuted,
    /// the work ran out first
    Unproven,
}

/// The outcome of [`Line::certify`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineCertificate {
    pub outcome: Proof,
    /// a lower bound of the margin on the line (when proven)
    pub bound: f64,
    /// the smallest margin evaluated, and where (x_a, physical units); a line proven by its
    /// first bound evaluates none (∞, NaN)
    pub worst: f64,
    pub worst_at: f64,
    /// pairs weighed
    pub work: f64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::LocalModel;

    /// A 4-input model of 3 × 3 × 2 × 2 local models on a grid, with uneven widths and weights
    /// (a deterministic generator, so a failure reproduces).
    fn grid_model(sigma_a: f64) -> LoliModel {
        let mut seed = 7u64;
        let mut r = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut locals = Vec::new();
        for i in 0..3 {
            for k in 0..3 {
                for p in 0..2 {
                    for q in 0..2 {
                        let c = vec![(i as f64 + 0.5) / 3.0, (k as f64 + 0.5) / 3.0, (p as f64 + 0.5) / 2.0, (q as f64 + 0.5) / 2.0];
                        // along a, the Gaussian of the a-cell (siblings of splits along the other inputs share it)
                        let sigma = vec![0.33 / 3.0 * (0.7 + 0.6 * r()), sigma_a * (0.8 + 0.2 * k as f64), 0.33 / 2.0, 0.33 / 2.0];
                        let weights =
                            vec![200.0 * (r() - 0.5), 3000.0 * (0.5 + r()), -60.0 * r(), 400.0 * (r() - 0.5), 100.0 * (r() - 0.5)];
                        locals.push(LocalModel { centre: c, sigma, weights });
                    }
                }
            }
        }
        LoliModel::new(vec![-1.0, -150.0, 0.0, -0.02], vec![1.0, 150.0, 2.5, 0.02], locals).unwrap()
    }

    fn points() -> Vec<[f64; 4]> {
        // inside, on the edges, and outside the box in every input
        vec![[0.1, 5.0, 1.0, 0.0], [-0.93, -140.0, 0.1, 0.019], [1.0, 150.0, 2.5, -0.02], [1.7, -400.0, -0.5, 0.05], [0.0, 0.0, 3.0, -0.1]]
    }

    #[test]
    fn the_vectorizable_exponential_is_libms_to_a_few_ulp() {
        let mut worst = 0.0f64;
        for k in 0..=200_000 {
            let x = -720.0 * (k as f64 / 200_000.0).powi(3);
            let (got, want) = (exp_neg(x), x.max(-708.0).exp());
            worst = worst.max(((got - want) / want).abs());
        }
        for x in [0.0, -0.0, -1e-300, -0.5 * std::f64::consts::LN_2, -std::f64::consts::LN_2, -50.0, -708.0] {
            let want = x.exp();
            assert!(((exp_neg(x) - want) / want).abs() <= 4.0 * f64::EPSILON, "x = {x}: {} against {want}", exp_neg(x));
        }
        assert_eq!(exp_neg(0.0), 1.0);
        assert!(exp_neg(f64::NAN).is_nan());
        assert!((exp_neg(-1e6) / (-708.0f64).exp() - 1.0).abs() <= 4.0 * f64::EPSILON);
        assert!(worst <= 4.0 * f64::EPSILON, "worst relative error {worst:e}");
    }

    /// A line certified after another starts from the partition the last proof needed: the
    /// same verdicts as a fresh line's, and a proven bound still below the sampled margin.
    #[test]
    fn a_proof_that_starts_from_the_last_partition_reaches_the_same_verdicts() {
        let mu = 1.0 / 40.0 + 1.0 / 300.0;
        let mut reused = Line::default();
        let mut from_parts = 0;
        for sigma_a in [0.11, 0.004, 0.05, 0.07, 0.11] {
            let m = grid_model(sigma_a);
            for x in points().into_iter().chain(points()) {
                let fresh = Line::new(&m, &x, 1).certify(mu, 0.02, 2e6);
                reused.rebuild(&m, &x, 1);
                let c = reused.certify(mu, 0.02, 2e6);
                assert_eq!(c.outcome, fresh.outcome, "{x:?}, sigma_a {sigma_a}: {c:?} against {fresh:?}");
                if c.outcome == Proof::Proven {
                    let sampled = sampled_min(&m, &x, mu);
                    assert!(c.bound > 0.02 && c.bound <= sampled + 1e-9, "{x:?}: bound {} against sampled {sampled}", c.bound);
                    // the fresh line needed the search (it evaluated points), the reused one not
                    from_parts += usize::from(fresh.worst.is_finite() && c.worst == f64::INFINITY);
                }
            }
        }
        // some lines were proven from the last partition alone
        assert!(from_parts > 0, "no line was proven from the last partition");
    }

    /// The loops compiled for the machine's widest vectors give the bits the same loops give
    /// one element at a time: the FMU's results do not depend on the machine.
    #[test]
    fn the_vectorized_passes_are_the_scalar_ones_bit_for_bit() {
        let mut seed = 3u64;
        let mut r = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for n in [1, 3, 4, 7, 8, 77, 200] {
            let col = |r: &mut dyn FnMut() -> f64, s: f64| (0..n).map(|_| s * r()).collect::<Vec<f64>>();
            let (c, is2, w) = (col(&mut r, 1.0), col(&mut r, 4000.0), col(&mut r, 300.0));
            let (ex0, ym0, gx) = (col(&mut r, 60.0), col(&mut r, 50.0), col(&mut r, 0.0));
            let (zc, z, p, q) = (0.3 + 0.2 * r(), 1.2 * r() - 0.1, 0.25, 0.28);
            let (mut ex, mut ym) = (ex0.clone(), ym0.clone());
            add_share(&mut ex, &mut ym, &c, &is2, &w, zc, z);
            let (mut up, mut dn) = (ex0.clone(), ex0.clone());
            add_reach(&mut up, &mut dn, &c, &is2, p, q);
            let rel: Vec<f64> = ex.iter().map(|e| -0.5 * e).collect();
            let mut mu = vec![0.0; n];
            validities(&mut mu, &rel, &gx);
            for i in 0..n {
                let dz = zc - c[i];
                assert_eq!(ex[i].to_bits(), (ex0[i] + dz * dz * is2[i]).to_bits());
                assert_eq!(ym[i].to_bits(), (ym0[i] + w[i] * z).to_bits());
                let (far, near) = reach(c[i], p, q);
                assert_eq!(
                    (up[i].to_bits(), dn[i].to_bits()),
                    ((ex0[i] + near * near * is2[i]).to_bits(), (ex0[i] + far * far * is2[i]).to_bits())
                );
                let want = if rel[i] - gx[i] < -DROP { 0.0 } else { exp_neg(rel[i] - gx[i]) };
                assert_eq!(mu[i].to_bits(), want.to_bits(), "n = {n}, i = {i}");
            }
        }
    }

    /// The selection by parts against the fractional knapsack over a full sort, on item counts
    /// a proof's boxes have (up to 64 models' 2080 pairs) and masses a few or most items take.
    #[test]
    fn the_lowest_mean_is_the_knapsack_over_all_items() {
        let mut seed = 11u64;
        let mut r = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for n in [1, 3, 8, 9, 17, 40, 200, 2080] {
            // rooms that a few items fill, and rooms so small that about a third of the items
            // or all of them are needed (a wide box)
            for (spare, room) in [0.0, 0.05, 0.6, 0.95, 1.0].into_iter().flat_map(|s| [(s, 0.3), (s, 3.0 / n as f64)]) {
                // lower bounds that leave `spare` of the mass, upper bounds above them
                let wl: Vec<f64> = (0..n).map(|_| r()).collect();
                let sum: f64 = wl.iter().sum();
                let mut items: Vec<(f64, f64, f64)> =
                    wl.iter().map(|w| (2.0 * r() - 0.5, w / sum * (1.0 - spare), w / sum * (1.0 - spare) + room * r())).collect();
                let mut sorted = items.clone();
                sorted.sort_by(|x, y| x.0.total_cmp(&y.0));
                let (mut base, mut left) = (0.0, 1.0);
                for &(t, lo, _) in &sorted {
                    base += lo * t;
                    left -= lo;
                }
                for &(t, lo, hi) in &sorted {
                    let take = (hi - lo).min(left.max(0.0));
                    base += take * t;
                    left -= take;
                }
                if left > 0.0 {
                    base += left * sorted[0].0;
                }
                let got = lowest_mean(&mut items);
                assert!((got - base).abs() <= 1e-12, "n = {n}, spare = {spare}, room = {room}: {got} against {base}");
            }
        }
    }

    #[test]
    fn the_line_is_the_model_along_its_input() {
        let m = grid_model(0.11);
        let mut g = [0.0; 4];
        // one line rebuilt from point to point (the quarter car's buffers), the other new
        let mut reused = Line::new(&grid_model(0.004), &points()[0], 2);
        for x in points() {
            let line = Line::new(&m, &x, 1);
            reused.rebuild(&m, &x, 1);
            for a in [-500.0, -150.0, -37.5, 0.0, 12.0, 149.0, 150.0, 900.0] {
                assert_eq!(reused.eval_grad(a), line.eval_grad(a));
                let mut xa = x;
                xa[1] = a;
                let f = m.eval_grad(&xa, &mut g);
                let (lf, ldf) = line.eval_grad(a);
                assert!((lf - f).abs() <= 1e-12 * (1.0 + f.abs()), "{x:?} a = {a}: {lf} against {f}");
                assert!((ldf - g[1]).abs() <= 1e-12 * (1.0 + g[1].abs()), "{x:?} a = {a}: {ldf} against {}", g[1]);
            }
        }
    }

    /// The held inputs' share kept from rebuild to rebuild gives the line a fresh one gives,
    /// bit for bit, and is not taken for another model or other held values.
    /// A tree over (v, a, u): v split into eight cells, each split along a into two to four
    /// cells of its own, u (held) into two. Along a at one v, the groups of the far v-cells are
    /// negligible on every line through the live set's box, so the set leaves them out.
    fn tree_model() -> LoliModel {
        let mut locals = Vec::new();
        for i in 0..8 {
            let na = 2 + i % 3;
            for k in 0..na {
                for p in 0..2 {
                    let c = vec![(i as f64 + 0.5) / 8.0, (k as f64 + 0.5) / na as f64 + 0.01 * i as f64, (p as f64 + 0.5) / 2.0];
                    let sigma = vec![0.33 / 8.0, 0.33 / na as f64, 0.33 / 2.0];
                    let (i, k, p) = (i as f64, k as f64, p as f64);
                    let weights = vec![100.0 * (i - 3.5), 900.0 + 40.0 * k, -5.0 - 3.0 * i - k, 60.0 * (p - 0.5)];
                    locals.push(LocalModel { centre: c, sigma, weights });
                }
            }
        }
        LoliModel::new(vec![-1.0, -100.0, 0.0], vec![1.0, 100.0, 1.0], locals).unwrap()
    }

    /// Groups left out of a live set's lines change nothing: the line kept from solve to solve
    /// is the line built afresh (its values, and its certificate to the bit), and the model.
    #[test]
    fn the_groups_a_live_set_leaves_out_change_no_line() {
        let m = tree_model();
        let mu = 1.0 / 40.0 + 1.0 / 300.0;
        let mut kept = Line::default();
        let mut g = [0.0; 3];
        let mut left_out = 0;
        for v in [0.82, 0.8201, 0.83, 0.78, 0.7, 0.1, 0.11, -0.6, 1.4] {
            for u in [0.3, 0.3, 0.9] {
                let x = [v, 0.0, u];
                kept.rebuild_held(&m, &x, 1, 0b100);
                let mut fresh = Line::default();
                fresh.rebuild_held(&m, &x, 1, 0b100);
                left_out += kept.live.out.iter().filter(|&&o| o).count();
                assert_eq!((kept.len(), kept.dropped), (fresh.len(), fresh.dropped), "{x:?}");
                let (ck, cf) = (kept.certify(mu, 0.02, 2e6), fresh.certify(mu, 0.02, 2e6));
                assert_eq!((ck.outcome, ck.bound.to_bits()), (cf.outcome, cf.bound.to_bits()), "{x:?}");
                for a in [-300.0, -99.0, -10.0, 0.0, 37.0, 100.0, 250.0] {
                    assert_eq!(kept.eval_grad(a), fresh.eval_grad(a), "{x:?} a = {a}");
                    let f = m.eval_grad(&[v, a, u], &mut g);
                    let (lf, ldf) = kept.eval_grad(a);
                    assert!((lf - f).abs() <= 1e-12 * (1.0 + f.abs()), "{x:?} a = {a}: {lf} against {f}");
                    assert!((ldf - g[1]).abs() <= 1e-12 * (1.0 + g[1].abs()), "{x:?} a = {a}: {ldf} against {}", g[1]);
                }
            }
        }
        assert!(left_out > 0, "no group was left out of a live set");
    }

    #[test]
    fn a_line_with_held_inputs_is_the_line_built_afresh() {
        let (m, narrow) = (grid_model(0.11), grid_model(0.004));
        let held = 0b1100;
        let mut kept = Line::default();
        let mut g = [0.0; 4];
        for (k, x) in points().into_iter().enumerate() {
            // the velocity moves at every stage while the held inputs stay; then the model changes
            for (stage, dv) in [0.0, 0.01, -0.2].into_iter().enumerate() {
                let model = if stage == 2 && k % 2 == 1 { &narrow } else { &m };
                let mut y = x;
                y[0] += dv;
                kept.rebuild_held(model, &y, 1, held);
                let mut fresh = Line::default();
                fresh.rebuild_held(model, &y, 1, held);
                for a in [-500.0, -37.5, 0.0, 149.0, 900.0] {
                    assert_eq!(kept.eval_grad(a), fresh.eval_grad(a), "{y:?} a = {a}");
                    if std::ptr::eq(model, &narrow) {
                        // (its slopes of 1/σ² ≈ 6·10⁴ cancel in ∂F/∂a beyond a tolerance of 10⁻¹²)
                        continue;
                    }
                    let mut xa = y;
                    xa[1] = a;
                    let f = model.eval_grad(&xa, &mut g);
                    let (lf, ldf) = kept.eval_grad(a);
                    assert!((lf - f).abs() <= 1e-12 * (1.0 + f.abs()), "{y:?} a = {a}: {lf} against {f}");
                    assert!((ldf - g[1]).abs() <= 1e-12 * (1.0 + g[1].abs()), "{y:?} a = {a}: {ldf} against {}", g[1]);
                }
            }
        }
    }

    /// The margin along the line through x, sampled at 40001 accelerations, and beyond the box.
    fn sampled_min(m: &LoliModel, x: &[f64; 4], mu: f64) -> f64 {
        let mut g = [0.0; 4];
        let mut y = *x;
        (-1..=40001)
            .map(|k| {
                y[1] = m.lo()[1] + (m.hi()[1] - m.lo()[1]) * k as f64 / 40000.0;
                m.eval_grad(&y, &mut g);
                1.0 + mu * g[1]
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// The bound without validities holds wherever it is given (below the sampled margin), and
    /// it is given for some lines and not for others, whose proof then needs the weights.
    #[test]
    fn a_bound_without_validities_holds_on_the_lines_it_proves() {
        let (mut given, mut withheld) = (0, 0);
        for sigma_a in [0.3, 0.11, 0.004] {
            let m = grid_model(sigma_a);
            for scale in [1.0, 0.2, 0.02] {
                let mu = scale * (1.0 / 40.0 + 1.0 / 300.0);
                for x in points() {
                    let line = Line::new(&m, &x, 1);
                    let kappa = mu / line.span;
                    match line.weightless_bound(kappa, 0.02, line.floor(kappa)) {
                        Some(b) => {
                            given += 1;
                            let sampled = sampled_min(&m, &x, mu);
                            assert!(b > 0.02 && b <= sampled + 1e-9, "{x:?}, σ_a {sigma_a}, μ {mu}: bound {b} against sampled {sampled}");
                            // the certificate is then that bound
                            let c = line.certify(mu, 0.02, 2e6);
                            assert_eq!((c.outcome, c.bound.to_bits()), (Proof::Proven, b.to_bits()));
                        }
                        None => withheld += 1,
                    }
                }
            }
        }
        assert!(given > 0 && withheld > 0, "given {given}, withheld {withheld}");
    }

    #[test]
    fn a_line_proof_holds_where_it_is_sampled_and_a_refusal_names_a_true_point() {
        let mu = 1.0 / 40.0 + 1.0 / 300.0;
        let (mut proven, mut refused) = (0, 0);
        for sigma_a in [0.11, 0.004] {
            let m = grid_model(sigma_a);
            for x in points() {
                let line = Line::new(&m, &x, 1);
                // the 36 models blend into 3 groups along a (one per a-cell)
                assert_eq!(line.len() + line.dropped, 3);
                let c = line.certify(mu, 0.02, 2e6);
                let sampled = sampled_min(&m, &x, mu);
                match c.outcome {
                    Proof::Proven => {
                        proven += 1;
                        assert!(c.bound > 0.02 && c.bound <= sampled + 1e-9, "{x:?}: bound {} against sampled {sampled}", c.bound);
                    }
                    Proof::Refuted => {
                        refused += 1;
                        let mut g = [0.0; 4];
                        let mut y = x;
                        y[1] = c.worst_at;
                        m.eval_grad(&y, &mut g);
                        assert!(c.worst < 0.02 && (1.0 + mu * g[1] - c.worst).abs() < 1e-9, "{c:?}");
                        assert!(sampled < 0.02 + 1e-9, "{x:?}: refused, yet sampled {sampled}");
                    }
                    Proof::Unproven => panic!("{x:?}: unproven with the line's budget, {c:?}"),
                }
            }
        }
        // the narrow model is ill-posed on some lines, the wide one on none
        assert!(proven > 0 && refused > 0, "{proven} proven, {refused} refused");
    }
}
