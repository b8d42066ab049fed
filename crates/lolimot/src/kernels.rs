//! The point loops of LOLIMOT training, safe and free of FMI.
//!
//! Each loop works on one chunk of points in structure-of-arrays layout, one SIMD vector of
//! points at a time, through `pulp`: it is compiled for AVX-512 (8 lanes), AVX2+FMA (4 lanes)
//! and the baseline, and the widest the CPU has is picked at run time. The points that do not
//! fill a vector go through the same code with pulp's scalar backend. Lane counts change only
//! the order of additions, never which points are summed.

use pulp::{bytemuck, Arch, Scalar, Simd, WithSimd};

/// Weighted normal equations of an affine model [1, z]: upper triangle of XᵀWX (g[0][0] = Σ w)
/// and XᵀWy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Sums<const P: usize> {
    pub g: [[f64; P]; P],
    pub r: [f64; P],
}

impl<const P: usize> Sums<P> {
    pub fn zero() -> Self {
        Sums { g: [[0.0; P]; P], r: [0.0; P] }
    }
    pub fn add(&mut self, o: &Self) {
        for i in 0..P {
            self.r[i] += o.r[i];
            for k in i..P {
                self.g[i][k] += o.g[i][k];
            }
        }
    }
}

/// [`Sums`] in SIMD lanes: the accumulation loop shared by the children's weighted normal
/// equations and the root's unweighted ones.
struct LaneSums<S: Simd, const P: usize> {
    g: [[S::f64s; P]; P],
    r: [S::f64s; P],
}

impl<S: Simd, const P: usize> LaneSums<S, P> {
    #[inline(always)]
    fn new(sd: S) -> Self {
        let zero = sd.splat_f64s(0.0);
        LaneSums { g: [[zero; P]; P], r: [zero; P] }
    }
    /// Adds w·x·xᵀ and w·x·y, for regressors x = [1, z…].
    #[inline(always)]
    fn add(&mut self, sd: S, w: S::f64s, x: &[S::f64s; P], y: S::f64s) {
        for a in 0..P {
            let wx = if a == 0 { w } else { sd.mul_f64s(w, x[a]) };
            self.r[a] = sd.mul_add_e_f64s(wx, y, self.r[a]);
            for b in a..P {
                self.g[a][b] = if b == 0 { sd.add_f64s(wx, self.g[a][b]) } else { sd.mul_add_e_f64s(wx, x[b], self.g[a][b]) };
            }
        }
    }
    #[inline(always)]
    fn reduce(&self, sd: S) -> Sums<P> {
        let mut o = Sums::zero();
        for a in 0..P {
            o.r[a] = sd.reduce_sum_f64s(self.r[a]);
            for b in a..P {
                o.g[a][b] = sd.reduce_sum_f64s(self.g[a][b]);
            }
        }
        o
    }
}

/// Regressors [1, z] of point `i`.
#[inline(always)]
fn regressors<S: Simd, const D: usize, const P: usize>(one: S::f64s, z: &[&[S::f64s]; D], i: usize) -> [S::f64s; P] {
    let mut x = [one; P];
    for k in 1..P {
        x[k] = z[k - 1][i];
    }
    x
}

/// Point `i` of every input. A loop, not `std::array::from_fn`: a closure handed to a generic
/// function is compiled without the SIMD target features, so its intrinsics become calls.
#[inline(always)]
fn row<S: Simd, const D: usize>(z: &[&[S::f64s]; D], i: usize) -> [S::f64s; D] {
    let mut r = [bytemuck::Zeroable::zeroed(); D];
    for j in 0..D {
        r[j] = z[j][i];
    }
    r
}

/// A Gaussian as centre and 1/(2σ²) per input.
#[derive(Debug, Clone, Copy)]
pub(super) struct Gauss<const D: usize> {
    pub c: [f64; D],
    pub h: [f64; D],
}

/// exp(x) by range reduction and a degree-13 Taylor polynomial (relative error < 2e-16 on
/// |r| ≤ ln2/2), branch-free; clamped to [−700, 700] (e^−700 ≈ 1e−304, still normal).
#[inline(always)]
fn exp_v<S: Simd>(sd: S, x: S::f64s) -> S::f64s {
    let x = sd.min_f64s(sd.max_f64s(x, sd.splat_f64s(-700.0)), sd.splat_f64s(700.0));
    // Round to nearest by the 1.5·2^52 trick: an add and a subtract, no libm call.
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    let shifted = sd.mul_add_e_f64s(x, sd.splat_f64s(std::f64::consts::LOG2_E), sd.splat_f64s(MAGIC));
    let k = sd.sub_f64s(shifted, sd.splat_f64s(MAGIC));
    // Cody–Waite: ln 2 in two parts keeps r exact to the last bit for |k| up to ~1000.
    let r = sd.mul_add_e_f64s(k, sd.splat_f64s(-6.931_471_803_691_238e-1), x);
    let r = sd.mul_add_e_f64s(k, sd.splat_f64s(-1.908_214_929_270_587_7e-10), r);
    let mut p = sd.splat_f64s(loli_model::line::EXP_SERIES[0]);
    for &q in &loli_model::line::EXP_SERIES[1..] {
        p = sd.mul_add_e_f64s(p, r, sd.splat_f64s(q));
    }
    // 2^k from the exponent bits: k sits in the low mantissa bits of k + MAGIC (k ≥ −1010).
    let mut bits = sd.transmute_u64s_f64s(shifted);
    for b in bytemuck::cast_slice_mut::<S::u64s, u64>(std::slice::from_mut(&mut bits)) {
        *b = b.wrapping_sub(MAGIC.to_bits()).wrapping_add(1023) << 52;
    }
    sd.mul_f64s(p, sd.transmute_f64s_u64s(bits))
}

#[inline(always)]
fn gauss_v<S: Simd, const D: usize>(sd: S, g: &Gauss<D>, z: &[S::f64s; D]) -> S::f64s {
    let mut e = sd.splat_f64s(0.0);
    for j in 0..D {
        let d = sd.sub_f64s(z[j], sd.splat_f64s(g.c[j]));
        e = sd.mul_add_e_f64s(sd.mul_f64s(d, d), sd.splat_f64s(-g.h[j]), e);
    }
    exp_v(sd, e)
}

/// w₀ + Σ w_j z_j.
#[inline(always)]
fn affine_v<S: Simd, const D: usize, const P: usize>(sd: S, w: &[f64; P], z: &[S::f64s; D]) -> S::f64s {
    let mut y = sd.splat_f64s(w[0]);
    for j in 0..D {
        y = sd.mul_add_e_f64s(z[j], sd.splat_f64s(w[j + 1]), y);
    }
    y
}

/// Number of lanes of `S`.
fn lanes<S: Simd>() -> usize {
    std::mem::size_of::<S::f64s>() / std::mem::size_of::<f64>()
}

/// The vector part and the scalar tail of each slice, split at the same point.
fn split<S: Simd, const N: usize>(v: [&[f64]; N], head: usize) -> ([&[S::f64s]; N], [&[f64]; N]) {
    (std::array::from_fn(|j| S::as_simd_f64s(&v[j][..head]).0), std::array::from_fn(|j| &v[j][head..]))
}

fn split_mut<S: Simd>(v: &mut [f64], head: usize) -> (&mut [S::f64s], &mut [f64]) {
    let (a, b) = v.split_at_mut(head);
    (S::as_mut_simd_f64s(a).0, b)
}

/// A trial halving along one input, in that input alone: the parent's centre and 1/(2σ²), and
/// each child's. The children share the parent's Gaussian in every other input, so a child's
/// validity is the parent's times exp(h_p (z − c_p)² − h (z − c)²).
#[derive(Debug, Clone, Copy)]
pub(super) struct Halving {
    pub cp: f64,
    pub hp: f64,
    pub c: [f64; 2],
    pub h: [f64; 2],
}

/// Normal-equation terms of one point, padded to a multiple of 8 (any lane count): the upper
/// triangle of x·xᵀ row by row, then x·y.
const fn terms(p: usize) -> usize {
    (p * (p + 1) / 2 + p).div_ceil(8) * 8
}
const MAX_TERMS: usize = terms(loli_model::model::MAX_INPUTS + 1);
/// Points per block: a block's terms, weights and accumulators stay in L1.
const BLOCK: usize = 32;
/// Accumulator rows: two children per input, padded for the widest row block.
const ROWS: usize = 2 * loli_model::model::MAX_INPUTS + 8;

struct ChildrenOp<'a, 'b, const D: usize, const P: usize> {
    z: [&'a [f64]; D],
    cols: [&'a [f64]; 3],
    halves: &'a [(usize, Halving)],
    mu: &'a mut [(&'b mut [f64], &'b mut [f64])],
}

impl<const D: usize, const P: usize> WithSimd for ChildrenOp<'_, '_, D, P> {
    type Output = Vec<[Sums<P>; 2]>;
    #[inline(always)]
    fn with_simd<S: Simd>(self, sd: S) -> Self::Output {
        children_body::<S, D, P>(sd, self.z, self.cols, self.halves, self.mu)
    }
}

/// Both children of every trial halving of one parent (`halves`: the input and its halving):
/// writes their
/// validities into `mu` and returns their normal equations, rows weighted by the renormalized
/// validity Φ = μ / (S − μ_parent + μ_a + μ_b). `cols` = y, μ_parent, S.
pub(super) fn children<'a, 'b, const D: usize, const P: usize>(
    z: [&'a [f64]; D],
    cols: [&'a [f64]; 3],
    halves: &'a [(usize, Halving)],
    mu: &'a mut [(&'b mut [f64], &'b mut [f64])],
) -> Vec<[Sums<P>; 2]> {
    Arch::new().dispatch(ChildrenOp::<D, P> { z, cols, halves, mu })
}

/// The 2·D children's normal equations are one product W·X of their weights (2D × points)
/// with the points' terms (points × terms). It runs along the terms, one weight broadcast to a
/// row of term vectors, so a block of accumulator rows stays in registers across the points
/// (the per-point layout needs 2D × terms accumulators, which spill).
#[inline(always)]
fn children_body<S: Simd, const D: usize, const P: usize>(
    sd: S,
    z: [&[f64]; D],
    [y, mp, s]: [&[f64]; 3],
    hv: &[(usize, Halving)],
    mu: &mut [(&mut [f64], &mut [f64])],
) -> Vec<[Sums<P>; 2]> {
    let q = terms(P);
    let rows = 2 * hv.len();
    let n = y.len();
    let mut acc = [[0.0f64; MAX_TERMS]; ROWS];
    let mut w = [[0.0f64; BLOCK]; ROWS];
    let mut x = [[0.0f64; MAX_TERMS]; BLOCK];
    let mut start = 0;
    while start < n {
        let len = BLOCK.min(n - start);
        let r = start..start + len;
        let zb: [&[f64]; D] = std::array::from_fn(|j| &z[j][r.clone()]);
        let head = len / lanes::<S>() * lanes::<S>();
        weights_into::<S, D>(sd, &zb, &mp[r.clone()], &s[r.clone()], hv, mu, start, 0..head, &mut w);
        weights_into::<Scalar, D>(Scalar::new(), &zb, &mp[r.clone()], &s[r.clone()], hv, mu, start, head..len, &mut w);
        for (i, xi) in x.iter_mut().enumerate().take(len) {
            let mut v = [1.0; P];
            for k in 1..P {
                v[k] = zb[k - 1][i];
            }
            let mut t = 0;
            for a in 0..P {
                for b in a..P {
                    xi[t] = v[a] * v[b];
                    t += 1;
                }
            }
            for a in 0..P {
                xi[t] = v[a] * y[start + i];
                t += 1;
            }
        }
        // Column and row blocks sized so the accumulators stay in registers: 32 vector
        // registers where a vector holds 8 lanes (AVX-512), 16 where it holds 4 (AVX2), where
        // the wide blocks spilled (on AVX2, 3 × 4 accumulators with their 3 term vectors and
        // the broadcast weight take all 16 and spill one, whose chain then runs through the
        // stack: 2 × 6 leaves one free, 5–8 % faster fits). The tiling never changes an
        // element's order of additions.
        let qv = q / lanes::<S>();
        let mut v0 = 0;
        while v0 < qv {
            let take = if lanes::<S>() >= 8 {
                match qv - v0 {
                    1 => product::<S, 1, 8>(sd, &x, len, v0, &w, &mut acc, rows),
                    2 => product::<S, 2, 8>(sd, &x, len, v0, &w, &mut acc, rows),
                    3 => product::<S, 3, 6>(sd, &x, len, v0, &w, &mut acc, rows),
                    4 => product::<S, 4, 6>(sd, &x, len, v0, &w, &mut acc, rows),
                    5 => product::<S, 5, 4>(sd, &x, len, v0, &w, &mut acc, rows),
                    6 => product::<S, 6, 3>(sd, &x, len, v0, &w, &mut acc, rows),
                    _ => product::<S, 7, 3>(sd, &x, len, v0, &w, &mut acc, rows),
                }
            } else {
                match qv - v0 {
                    1 => product::<S, 1, 8>(sd, &x, len, v0, &w, &mut acc, rows),
                    _ => product::<S, 2, 6>(sd, &x, len, v0, &w, &mut acc, rows),
                }
            };
            v0 += take;
        }
        start += len;
    }
    (0..hv.len())
        .map(|j| {
            std::array::from_fn(|c| {
                let a = &acc[2 * j + c];
                let mut o = Sums::<P>::zero();
                let mut t = 0;
                for i in 0..P {
                    for k in i..P {
                        o.g[i][k] = a[t];
                        t += 1;
                    }
                }
                for i in 0..P {
                    o.r[i] = a[t];
                    t += 1;
                }
                o
            })
        })
        .collect()
}

/// The children's validities (written to `mu` at `offset + i`) and weights (rows 2j, 2j + 1 of
/// `w` for the j-th halving) at the block's points `pts`, vectors of `S`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn weights_into<S: Simd, const D: usize>(
    sd: S,
    z: &[&[f64]; D],
    mp: &[f64],
    s: &[f64],
    hv: &[(usize, Halving)],
    mu: &mut [(&mut [f64], &mut [f64])],
    offset: usize,
    pts: std::ops::Range<usize>,
    w: &mut [[f64; BLOCK]; ROWS],
) {
    let l = lanes::<S>();
    let one = sd.splat_f64s(1.0);
    let mut i = pts.start;
    while i + l <= pts.end {
        let at = |c: &[f64]| S::as_simd_f64s(&c[i..i + l]).0[0];
        let (mpi, si) = (at(mp), at(s));
        let base = sd.sub_f64s(si, mpi);
        for (j, (dim, h)) in hv.iter().enumerate() {
            let zj = at(z[*dim]);
            let dp = sd.sub_f64s(zj, sd.splat_f64s(h.cp));
            let ep = sd.mul_f64s(sd.mul_f64s(dp, dp), sd.splat_f64s(h.hp));
            let mut m = [one; 2];
            for c in 0..2 {
                let d = sd.sub_f64s(zj, sd.splat_f64s(h.c[c]));
                m[c] = sd.mul_f64s(mpi, exp_v(sd, sd.negate_mul_add_e_f64s(sd.mul_f64s(d, d), sd.splat_f64s(h.h[c]), ep)));
            }
            let qi = sd.div_f64s(one, sd.add_f64s(base, sd.add_f64s(m[0], m[1])));
            let (ma, mb) = &mut mu[j];
            S::as_mut_simd_f64s(&mut ma[offset + i..offset + i + l]).0[0] = m[0];
            S::as_mut_simd_f64s(&mut mb[offset + i..offset + i + l]).0[0] = m[1];
            S::as_mut_simd_f64s(&mut w[2 * j][i..i + l]).0[0] = sd.mul_f64s(m[0], qi);
            S::as_mut_simd_f64s(&mut w[2 * j + 1][i..i + l]).0[0] = sd.mul_f64s(m[1], qi);
        }
        i += l;
    }
}

/// acc[rows, v0..v0 + QV vectors] += w[rows, points] · x[points, same columns], `CB` rows at a
/// time (the padding rows of `w` are zero). Element loops, not `copy_from_slice`: a generic
/// call is compiled without the SIMD target features (see `row`).
#[allow(clippy::manual_memcpy)]
#[inline(always)]
fn product<S: Simd, const QV: usize, const CB: usize>(
    sd: S,
    x: &[[f64; MAX_TERMS]; BLOCK],
    len: usize,
    v0: usize,
    w: &[[f64; BLOCK]; ROWS],
    acc: &mut [[f64; MAX_TERMS]; ROWS],
    rows: usize,
) -> usize {
    let l = lanes::<S>();
    let cols = v0 * l..(v0 + QV) * l;
    let mut r0 = 0;
    while r0 < rows {
        let mut a = [[sd.splat_f64s(0.0); QV]; CB];
        for (c, ac) in a.iter_mut().enumerate() {
            let src = S::as_simd_f64s(&acc[r0 + c][cols.clone()]).0;
            for v in 0..QV {
                ac[v] = src[v];
            }
        }
        for i in 0..len {
            let src = S::as_simd_f64s(&x[i][cols.clone()]).0;
            let mut xv = [sd.splat_f64s(0.0); QV];
            for v in 0..QV {
                xv[v] = src[v];
            }
            for (c, ac) in a.iter_mut().enumerate() {
                let wb = sd.splat_f64s(w[r0 + c][i]);
                for v in 0..QV {
                    ac[v] = sd.mul_add_e_f64s(wb, xv[v], ac[v]);
                }
            }
        }
        for (c, ac) in a.iter().enumerate() {
            let dst = S::as_mut_simd_f64s(&mut acc[r0 + c][cols.clone()]).0;
            for v in 0..QV {
                dst[v] = ac[v];
            }
        }
        r0 += CB;
    }
    QV
}

struct ParentOp<'a, const D: usize, const P: usize> {
    z: [&'a [f64]; D],
    cols: [&'a [f64]; 3],
    v: &'a [f64; P],
    rest: &'a mut [f64],
    base: &'a mut [f64],
}

impl<const D: usize, const P: usize> WithSimd for ParentOp<'_, D, P> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: Simd>(self, sd: S) {
        let head = self.cols[0].len() / lanes::<S>() * lanes::<S>();
        let (zv, zt) = split::<S, D>(self.z, head);
        let (cv, ct) = split::<S, 3>(self.cols, head);
        let (rv, rt) = split_mut::<S>(self.rest, head);
        let (bv, bt) = split_mut::<S>(self.base, head);
        parent_body::<S, D, P>(sd, zv, cv, self.v, rv, bv);
        parent_body::<Scalar, D, P>(Scalar::new(), zt, ct, self.v, rt, bt);
    }
}

/// What every trial split of one parent shares at a point: the others' Σ μ ŷ without the
/// parent (`rest`) and their Σ μ (`base`); `cols` = μ_parent, S, Σ μ ŷ, `v` the parent's
/// weights. Computed once for all the trials instead of once in each.
pub(super) fn without_parent<const D: usize, const P: usize>(
    z: [&[f64]; D],
    cols: [&[f64]; 3],
    v: &[f64; P],
    rest: &mut [f64],
    base: &mut [f64],
) {
    Arch::new().dispatch(ParentOp::<D, P> { z, cols, v, rest, base })
}

#[inline(always)]
fn parent_body<S: Simd, const D: usize, const P: usize>(
    sd: S,
    z: [&[S::f64s]; D],
    [mp, s, num]: [&[S::f64s]; 3],
    v: &[f64; P],
    rest: &mut [S::f64s],
    base: &mut [S::f64s],
) {
    for i in 0..mp.len() {
        let yp = affine_v::<S, D, P>(sd, v, &row::<S, D>(&z, i));
        rest[i] = sd.negate_mul_add_e_f64s(mp[i], yp, num[i]);
        base[i] = sd.sub_f64s(s[i], mp[i]);
    }
}

struct LossOp<'a, const D: usize, const P: usize> {
    z: [&'a [f64]; D],
    cols: [&'a [f64]; 5],
    v: &'a [[f64; P]; 2],
}

impl<const D: usize, const P: usize> WithSimd for LossOp<'_, D, P> {
    type Output = f64;
    #[inline(always)]
    fn with_simd<S: Simd>(self, sd: S) -> f64 {
        let head = self.cols[0].len() / lanes::<S>() * lanes::<S>();
        let (zv, zt) = split::<S, D>(self.z, head);
        let (cv, ct) = split::<S, 5>(self.cols, head);
        loss_body::<S, D, P>(sd, zv, cv, self.v) + loss_body::<Scalar, D, P>(Scalar::new(), zt, ct, self.v)
    }
}

/// Σ e² if the parent were replaced by the two children (weights `v`); `cols` = y, and
/// [`without_parent`]'s rest and base, μ_a, μ_b.
pub(super) fn trial_loss<const D: usize, const P: usize>(z: [&[f64]; D], cols: [&[f64]; 5], v: &[[f64; P]; 2]) -> f64 {
    Arch::new().dispatch(LossOp::<D, P> { z, cols, v })
}

#[inline(always)]
fn loss_body<S: Simd, const D: usize, const P: usize>(
    sd: S,
    z: [&[S::f64s]; D],
    [y, rest, base, ma, mb]: [&[S::f64s]; 5],
    v: &[[f64; P]; 2],
) -> f64 {
    let mut acc = sd.splat_f64s(0.0);
    for i in 0..y.len() {
        let zi = row::<S, D>(&z, i);
        let (ya, yb) = (affine_v::<S, D, P>(sd, &v[0], &zi), affine_v::<S, D, P>(sd, &v[1], &zi));
        let top = sd.mul_add_e_f64s(mb[i], yb, sd.mul_add_e_f64s(ma[i], ya, rest[i]));
        let den = sd.add_f64s(base[i], sd.add_f64s(ma[i], mb[i]));
        let e = sd.sub_f64s(y[i], sd.div_f64s(top, den));
        acc = sd.mul_add_e_f64s(e, e, acc);
    }
    sd.reduce_sum_f64s(acc)
}

struct UpdateOp<'a, const D: usize, const P: usize> {
    z: [&'a [f64]; D],
    cols: [&'a [f64]; 4],
    v: &'a [[f64; P]; 3],
    s: &'a mut [f64],
    num: &'a mut [f64],
    w: &'a mut [f64],
}

impl<const D: usize, const P: usize> WithSimd for UpdateOp<'_, D, P> {
    type Output = f64;
    #[inline(always)]
    fn with_simd<S: Simd>(self, sd: S) -> f64 {
        let head = self.cols[0].len() / lanes::<S>() * lanes::<S>();
        let (zv, zt) = split::<S, D>(self.z, head);
        let (cv, ct) = split::<S, 4>(self.cols, head);
        let (sv, st) = split_mut::<S>(self.s, head);
        let (nv, nt) = split_mut::<S>(self.num, head);
        let (wv, wt) = split_mut::<S>(self.w, head);
        update_body::<S, D, P>(sd, zv, cv, self.v, sv, nv, wv) + update_body::<Scalar, D, P>(Scalar::new(), zt, ct, self.v, st, nt, wt)
    }
}

/// After a split: S and Σ μ ŷ take the children in place of the parent (`cols` = y, μ_a, μ_b,
/// μ_parent; `v` = a, b, parent); writes w = e²/S, the per-point factor of every local loss
/// Σ Φ_i e², and returns Σ e².
pub(super) fn update<const D: usize, const P: usize>(
    z: [&[f64]; D],
    cols: [&[f64]; 4],
    v: &[[f64; P]; 3],
    s: &mut [f64],
    num: &mut [f64],
    w: &mut [f64],
) -> f64 {
    Arch::new().dispatch(UpdateOp::<D, P> { z, cols, v, s, num, w })
}

#[inline(always)]
fn update_body<S: Simd, const D: usize, const P: usize>(
    sd: S,
    z: [&[S::f64s]; D],
    [y, ma, mb, mp]: [&[S::f64s]; 4],
    v: &[[f64; P]; 3],
    s: &mut [S::f64s],
    num: &mut [S::f64s],
    w: &mut [S::f64s],
) -> f64 {
    let mut acc = sd.splat_f64s(0.0);
    for i in 0..y.len() {
        let zi = row::<S, D>(&z, i);
        let yv = [affine_v::<S, D, P>(sd, &v[0], &zi), affine_v::<S, D, P>(sd, &v[1], &zi), affine_v::<S, D, P>(sd, &v[2], &zi)];
        let si = sd.sub_f64s(sd.add_f64s(s[i], sd.add_f64s(ma[i], mb[i])), mp[i]);
        let ni = sd.negate_mul_add_e_f64s(mp[i], yv[2], sd.mul_add_e_f64s(mb[i], yv[1], sd.mul_add_e_f64s(ma[i], yv[0], num[i])));
        let inv = sd.div_f64s(sd.splat_f64s(1.0), si);
        let e = sd.negate_mul_add_e_f64s(ni, inv, y[i]);
        let e2 = sd.mul_f64s(e, e);
        acc = sd.add_f64s(acc, e2);
        s[i] = si;
        num[i] = ni;
        w[i] = sd.mul_f64s(e2, inv);
    }
    sd.reduce_sum_f64s(acc)
}

struct NormalOp<'a, const D: usize, const P: usize> {
    z: [&'a [f64]; D],
    y: &'a [f64],
}

impl<const D: usize, const P: usize> WithSimd for NormalOp<'_, D, P> {
    type Output = Sums<P>;
    #[inline(always)]
    fn with_simd<S: Simd>(self, sd: S) -> Sums<P> {
        let op = self;
        let head = op.y.len() / lanes::<S>() * lanes::<S>();
        let (zv, zt) = split::<S, D>(op.z, head);
        let ([yv], [yt]) = split::<S, 1>([op.y], head);
        let mut out = normal_body::<S, D, P>(sd, zv, yv);
        out.add(&normal_body::<Scalar, D, P>(Scalar::new(), zt, yt));
        out
    }
}

/// Unweighted normal equations of the affine model [1, z] (the root model's).
pub(super) fn normal_equations<const D: usize, const P: usize>(z: [&[f64]; D], y: &[f64]) -> Sums<P> {
    Arch::new().dispatch(NormalOp::<D, P> { z, y })
}

#[inline(always)]
fn normal_body<S: Simd, const D: usize, const P: usize>(sd: S, z: [&[S::f64s]; D], y: &[S::f64s]) -> Sums<P> {
    let one = sd.splat_f64s(1.0);
    let mut acc = LaneSums::<S, P>::new(sd);
    for i in 0..y.len() {
        acc.add(sd, one, &regressors::<S, D, P>(one, &z, i), y[i]);
    }
    acc.reduce(sd)
}

struct DotOp<'a>(&'a [f64], &'a [f64]);

impl WithSimd for DotOp<'_> {
    type Output = f64;
    #[inline(always)]
    fn with_simd<S: Simd>(self, sd: S) -> f64 {
        let n = self.0.len().min(self.1.len());
        let (a, at) = S::as_simd_f64s(&self.0[..n]);
        let (b, bt) = S::as_simd_f64s(&self.1[..n]);
        // Four independent partial sums, so the additions do not wait on each other.
        let zero = sd.splat_f64s(0.0);
        let mut acc = [zero; 4];
        let full = a.len() / 4 * 4;
        for i in (0..full).step_by(4) {
            for (j, acc) in acc.iter_mut().enumerate() {
                *acc = sd.mul_add_e_f64s(a[i + j], b[i + j], *acc);
            }
        }
        for i in full..a.len() {
            acc[0] = sd.mul_add_e_f64s(a[i], b[i], acc[0]);
        }
        let v = sd.add_f64s(sd.add_f64s(acc[0], acc[1]), sd.add_f64s(acc[2], acc[3]));
        sd.reduce_sum_f64s(v) + at.iter().zip(bt).map(|(x, y)| x * y).sum::<f64>()
    }
}

/// Σ a·b.
pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
    Arch::new().dispatch(DotOp(a, b))
}

struct GaussOp<'a, const D: usize> {
    z: [&'a [f64]; D],
    g: &'a Gauss<D>,
    out: &'a mut [f64],
}

impl<const D: usize> WithSimd for GaussOp<'_, D> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: Simd>(self, sd: S) {
        let head = self.out.len() / lanes::<S>() * lanes::<S>();
        let (zv, zt) = split::<S, D>(self.z, head);
        let (ov, ot) = split_mut::<S>(self.out, head);
        for (i, o) in ov.iter_mut().enumerate() {
            *o = gauss_v(sd, self.g, &row::<S, D>(&zv, i));
        }
        for (i, o) in ot.iter_mut().enumerate() {
            *o = gauss_v(Scalar::new(), self.g, &row::<Scalar, D>(&zt, i));
        }
    }
}

/// The Gaussian of one local model at every point.
pub(super) fn gaussian<const D: usize>(z: [&[f64]; D], g: &Gauss<D>, out: &mut [f64]) {
    Arch::new().dispatch(GaussOp { z, g, out })
}

/// exp(x) for x ≤ 0, one value, by the point loops' own routine.
#[cfg(test)]
fn exp_neg(x: f64) -> f64 {
    exp_v(Scalar::new(), x)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gaussian_at(g: &Gauss<2>, a: f64, b: f64) -> f64 {
        let mut out = [0.0];
        gaussian::<2>([&[a], &[b]], g, &mut out);
        out[0]
    }

    #[test]
    fn fast_exp_is_accurate_to_a_few_ulp() {
        let mut worst: f64 = 0.0;
        for i in 0..200_000 {
            let x = -700.0 * i as f64 / 200_000.0;
            let (a, b) = (exp_neg(x), x.exp());
            worst = worst.max(((a - b) / b).abs());
        }
        assert!(worst < 1e-15, "{worst}");
        assert_eq!(exp_neg(0.0), 1.0);
        assert_eq!(exp_neg(-1e6), exp_neg(-700.0));
    }

    const BACKENDS: [&str; 3] = ["scalar", "avx2", "avx512"];

    /// Runs `op` on the named backend, if this CPU has it.
    fn run<Op: WithSimd>(backend: &str, op: Op) -> Option<Op::Output> {
        match backend {
            "avx2" => pulp::x86::V3::try_new().map(|b| Simd::vectorize(b, op)),
            "avx512" => pulp::x86::V4::try_new().map(|b| Simd::vectorize(b, op)),
            _ => Some(Simd::vectorize(Scalar::new(), op)),
        }
    }

    /// Whether the CPU reports every feature the backend needs (x86-64-v3 / -v4, as pulp's
    /// `V3` and `V4` list them): independent of pulp's own detection, which the tests check.
    fn cpu_reports(backend: &str) -> bool {
        use std::arch::is_x86_feature_detected as has;
        let v3 =
            has!("sse4.2") && has!("popcnt") && has!("avx") && has!("avx2") && has!("bmi1") && has!("bmi2") && has!("fma") && has!("lzcnt");
        match backend {
            "avx2" => v3,
            "avx512" => v3 && has!("avx512f") && has!("avx512bw") && has!("avx512cd") && has!("avx512dq") && has!("avx512vl"),
            _ => true,
        }
    }

    fn close(a: f64, b: f64, scale: f64) -> bool {
        (a - b).abs() <= 1e-12 * scale
    }

    struct Data {
        z0: Vec<f64>,
        z1: Vec<f64>,
        y: Vec<f64>,
        mu_p: Vec<f64>,
        s: Vec<f64>,
        /// the halving along input 0 (the loss and update tests' children)
        kids: [Gauss<2>; 2],
        /// the halvings along inputs 0 and 1, and their children as whole Gaussians
        halves: [(usize, Halving); 2],
        all_kids: [[Gauss<2>; 2]; 2],
    }

    fn data() -> Data {
        let n = 1003; // not a multiple of any lane count or block: every tail runs too
        let z0: Vec<f64> = (0..n).map(|k| (k as f64 * 0.37).sin() * 0.5 + 0.5).collect();
        let z1: Vec<f64> = (0..n).map(|k| (k as f64 * 0.11).cos() * 0.5 + 0.5).collect();
        let y: Vec<f64> = (0..n).map(|k| (k as f64 * 0.05).sin()).collect();
        // parent: box [0, 1] × [0.2, 0.8] at k_σ = 1/3
        let parent = Gauss { c: [0.5, 0.5], h: [4.5, 12.5] };
        let kids = [Gauss { c: [0.25, 0.5], h: [18.0, 12.5] }, Gauss { c: [0.75, 0.5], h: [18.0, 12.5] }];
        let kids1 = [Gauss { c: [0.5, 0.35], h: [4.5, 50.0] }, Gauss { c: [0.5, 0.65], h: [4.5, 50.0] }];
        let halves = [
            (0, Halving { cp: 0.5, hp: 4.5, c: [0.25, 0.75], h: [18.0, 18.0] }),
            (1, Halving { cp: 0.5, hp: 12.5, c: [0.35, 0.65], h: [50.0, 50.0] }),
        ];
        let mu_p: Vec<f64> = (0..n).map(|k| gaussian_at(&parent, z0[k], z1[k])).collect();
        let s: Vec<f64> = mu_p.iter().map(|m| m + 0.3).collect();
        Data { z0, z1, y, mu_p, s, kids, halves, all_kids: [kids, kids1] }
    }

    /// Every backend and every tail give a plain loop's validities and normal equations (to
    /// rounding), for the halvings along every input at once.
    #[test]
    fn children_agree_with_a_plain_loop_on_every_backend() {
        let d = data();
        let n = d.y.len();
        let mut want = [[Sums::<3>::zero(); 2]; 2];
        let mut want_mu = [[vec![0.0; n], vec![0.0; n]], [vec![0.0; n], vec![0.0; n]]];
        for (j, kids) in d.all_kids.iter().enumerate() {
            for k in 0..n {
                let m = [gaussian_at(&kids[0], d.z0[k], d.z1[k]), gaussian_at(&kids[1], d.z0[k], d.z1[k])];
                let x = [1.0, d.z0[k], d.z1[k]];
                for c in 0..2 {
                    want_mu[j][c][k] = m[c];
                    let w = m[c] / (d.s[k] - d.mu_p[k] + m[0] + m[1]);
                    for i in 0..3 {
                        want[j][c].r[i] += w * x[i] * d.y[k];
                        for l in i..3 {
                            want[j][c].g[i][l] += w * x[i] * x[l];
                        }
                    }
                }
            }
        }
        for name in BACKENDS.iter().chain(&["dispatch"]) {
            let mut bufs = vec![vec![0.0; n]; 4];
            let got = {
                let [b0, b1, b2, b3] = &mut bufs[..] else { unreachable!() };
                let mut mu: Vec<(&mut [f64], &mut [f64])> = vec![(b0, b1), (b2, b3)];
                let (z, cols) = ([d.z0.as_slice(), &d.z1], [d.y.as_slice(), &d.mu_p, &d.s]);
                if *name == "dispatch" {
                    Some(children::<2, 3>(z, cols, &d.halves, &mut mu))
                } else {
                    let got = run(name, ChildrenOp::<2, 3> { z, cols, halves: &d.halves, mu: &mut mu });
                    assert_eq!(got.is_some(), cpu_reports(name), "{name}: the backend ran where the CPU lacks it, or not where it has it");
                    got
                }
            };
            let Some(got) = got else { continue };
            for j in 0..2 {
                for c in 0..2 {
                    let scale = want[j][c].g[0][0];
                    for i in 0..3 {
                        assert!(close(got[j][c].r[i], want[j][c].r[i], scale), "{name} input {j} child {c}");
                        for l in i..3 {
                            assert!(close(got[j][c].g[i][l], want[j][c].g[i][l], scale), "{name} input {j} child {c}");
                        }
                    }
                    for k in 0..n {
                        // the parent's validity times a factor in one input: a few ulp of the exponent
                        let (g, w) = (bufs[2 * j + c][k], want_mu[j][c][k]);
                        assert!((g - w).abs() <= 1e-13 * w, "{name} input {j} child {c} at {k}: {g} vs {w}");
                    }
                }
            }
        }
    }

    #[test]
    fn loss_update_dot_and_root_fit_agree_with_plain_loops_on_every_backend() {
        let d = data();
        let n = d.y.len();
        let ma: Vec<f64> = (0..n).map(|k| gaussian_at(&d.kids[0], d.z0[k], d.z1[k])).collect();
        let mb: Vec<f64> = (0..n).map(|k| gaussian_at(&d.kids[1], d.z0[k], d.z1[k])).collect();
        let num: Vec<f64> = d.s.iter().zip(&d.y).map(|(s, y)| 0.9 * s * y).collect();
        let v = [[0.1, 0.5, -0.2], [-0.3, 0.2, 0.4], [0.05, 0.3, 0.1]];
        let aff = |w: &[f64; 3], k: usize| w[0] + w[1] * d.z0[k] + w[2] * d.z1[k];
        // Trial loss and the update's new sums, directly.
        let mut sse = 0.0;
        let (mut s2, mut num2, mut w2) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        for k in 0..n {
            let top = num[k] - d.mu_p[k] * aff(&v[2], k) + ma[k] * aff(&v[0], k) + mb[k] * aff(&v[1], k);
            let den = d.s[k] - d.mu_p[k] + ma[k] + mb[k];
            let e = d.y[k] - top / den;
            sse += e * e;
            (s2[k], num2[k], w2[k]) = (den, top, e * e / den);
        }
        for name in BACKENDS {
            let (mut rest, mut base) = (vec![0.0; n], vec![0.0; n]);
            let op = ParentOp::<2, 3> { z: [&d.z0, &d.z1], cols: [&d.mu_p, &d.s, &num], v: &v[2], rest: &mut rest, base: &mut base };
            if run(name, op).is_none() {
                continue;
            }
            let got = run(name, LossOp::<2, 3> { z: [&d.z0, &d.z1], cols: [&d.y, &rest, &base, &ma, &mb], v: &[v[0], v[1]] })
                .expect("the same backend");
            assert!(close(got, sse, sse), "{name}: {got} vs {sse}");
        }
        for backend in BACKENDS {
            let (mut s, mut nm, mut w) = (d.s.clone(), num.clone(), vec![0.0; n]);
            let op = UpdateOp::<2, 3> { z: [&d.z0, &d.z1], cols: [&d.y, &ma, &mb, &d.mu_p], v: &v, s: &mut s, num: &mut nm, w: &mut w };
            let Some(got) = run(backend, op) else {
                continue;
            };
            assert!(close(got, sse, sse), "{backend}");
            for k in 0..n {
                assert!(close(s[k], s2[k], s2[k]) && close(nm[k], num2[k], num2[k].abs().max(1.0)), "{backend} at {k}");
                assert!((w[k] - w2[k]).abs() <= 1e-9 * w2[k].max(1e-12), "{backend} at {k}");
            }
        }
        let want_dot: f64 = d.z0.iter().zip(&d.z1).map(|(a, b)| a * b).sum();
        for name in BACKENDS {
            let Some(got) = run(name, DotOp(&d.z0, &d.z1)) else {
                continue;
            };
            assert!(close(got, want_dot, want_dot), "{name}");
        }
        let mut want = Sums::<3>::zero();
        for k in 0..n {
            let x = [1.0, d.z0[k], d.z1[k]];
            for i in 0..3 {
                want.r[i] += x[i] * d.y[k];
                for j in i..3 {
                    want.g[i][j] += x[i] * x[j];
                }
            }
        }
        for name in BACKENDS {
            let Some(got) = run(name, NormalOp::<2, 3> { z: [&d.z0, &d.z1], y: &d.y }) else {
                continue;
            };
            for i in 0..3 {
                assert!(close(got.r[i], want.r[i], n as f64), "{name}");
                for j in i..3 {
                    assert!(close(got.g[i][j], want.g[i][j], n as f64), "{name}");
                }
            }
        }
    }
}
