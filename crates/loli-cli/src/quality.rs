//! The data-quality screen: before any fit, find the samples a model must not learn from —
//! clipped or stuck sensors, gaps and missing cells, repeated or backward time stamps, isolated
//! spikes — and leave them out, with a margin, of fitting and validation.
//!
//! Every threshold is a ratio to something the record itself shows (its sampling step, its
//! resolution, its own plateaus, its robust spread), so the screen carries no number tuned on
//! one rig:
//! - `gap`: a time step above 1.5 × the median step (one lost sample doubles it), or a missing
//!   or non-finite cell in the time, length or force column;
//! - `duplicate_time` / `non_monotonic_time`: a step of exactly zero (where the stamps resolve
//!   the sampling: their median step is not zero) / below zero;
//! - `clipped`: the column's extreme value held for at least `max(5, 3 ×` the longest plateau
//!   of any other value`)` samples — a quantized signal dwells at a peak about as long as it
//!   dwells anywhere, a clipped one far longer;
//! - `stuck`: over a window of 50 ms (at least 11 samples) the length moves by no more than
//!   two steps of its resolution (its smallest non-zero change) while the force moves by more
//!   than a tenth of its robust range (1st–99th percentile);
//! - `outlier`: an isolated run of at most two samples whose distance from the median of its
//!   ±3 neighbours exceeds 8 robust standard deviations of that distance over the record (a
//!   Hampel filter) and 5 % of the robust range, and after which the signal comes back (the
//!   samples on either side differ by at most a quarter of the spike's height);
//! - `saturated`: the length or force held in a band at its extreme (the top or bottom 0.1 %
//!   of its values) longer than twice the longest it dwells in a band of the same width
//!   at any other level while the damper works (the other column moving by more than a tenth
//!   of its robust range: a damper at rest dwells anywhere), entered and left more than three
//!   times faster than a smooth turnaround that dwells so long would (at most 4·band/D per
//!   sample for a dwell of D samples), while the other column moves; or, where smooth peaks
//!   dwell nearly as long (the slow blocks of a sweep), longer than that dwell with the two
//!   margins multiplying to at least six (as long and six times as fast) and the level flat:
//!   its running median moves by at most half the band, as a held reading's does and a motion
//!   turning around within the band does not. The band is the column's own: eight times its sample-to-sample noise
//!   (the robust spread of the second difference over √6) or two per cent of its robust
//!   range, whichever is wider, and the reading may leave it for up to a tenth of the time
//!   held so far (a noisy saturated sensor dips out briefly). Or, in the length, however
//!   short, a level held flat there: a sensor at its range limit reads the limit plus its noise
//!   at every peak that would pass it, each such stretch shorter than the motion's own longest
//!   dwell ([`held_flat`]). A force stretch the `inconsistent` rules below find parted from
//!   the motion is `saturated` when it reads within the saturation band at or beyond the 99th
//!   (1st) percentile of the rest of the record (`held_at_extreme`): a noisy sensor latched
//!   at its limit dwells no longer there than its wide band lets the force dwell anywhere;
//! - `inconsistent`: over a sustained stretch (at least two 50 ms windows) force and
//!   kinematics disagree physically: the force sweeps more than a quarter of its robust range
//!   while the length stays within its noise band (six times its noise, at least two
//!   resolution steps and 0.2 % of its robust range: a length sensor frozen with noise on it), or the force reads zero within
//!   its noise band while the length moves by more than ten noise bands and stays there (its
//!   halves' means within four standard errors of the noise: a force that crosses zero slowly
//!   moves through the band) and falls short of the force the motion makes (a force
//!   dropout): a sample stays flagged only where, over the 50 ms around it, the force carries
//!   less than half of what the motion makes over the record (a force whose RMS is three times
//!   the noise at least), and less than all of it by four standard errors of the noise, both by the median force in its cell of the length and its
//!   rate (16 × 16 cells at their quantiles) and by the force's slope on the rate — a slow
//!   damper under a noisy force sensor reads its force within the band — in stretches of two
//!   windows at least, on through where the motion makes too little force to tell (a damper
//!   at rest, or turning) up to where the force follows it, and half a window beside.
//!   Or an offset jump of the force sensor: the out-of-fold residual of a first F(v, a, l) fit
//!   (12 local models, five contiguous folds)
//!   steps by more than 5 % of the force's robust range and four robust spreads of that
//!   residual between two windows of two motion cycles each, by the same sign and within a
//!   factor three in the four groups of the motion (each stroke; slower and faster than the
//!   median speed; windows widened up to four times where one holds a single stroke) — or by
//!   less than four spreads but more than eight robust spreads of those window steps over the
//!   record, within a factor 1.5 in the four groups —, the force itself stepping from one
//!   sample to the next by at least half that shift, and by five robust spreads of its own steps (no noise steps so far), within
//!   half a window of it (a sensor's zero jumps; a control, a temperature or
//!   an end stop changes the force no faster than the motion and the valve let it), and stays
//!   so until it steps back — or, under a noisy sensor whose own steps hide half the shift in
//!   one sample, the force steps by it over m samples on either side (each side's line carried
//!   to the step, m making five standard errors half the shift, at most a quarter of a
//!   stroke) —, where the motion goes on as before (its RMS speed over the windows on either
//!   side within a factor two: a sweep that changes its amplitude between blocks changes the
//!   fit's error as sharply). The flag runs from that one-sample step to the one back (each the
//!   largest of its sign within half a window of the windows' edge), to the sample; or, from a
//!   start found to the sample, to the first one-sample step back after which the residual is
//!   where it was before the start (up to the next such step of either sign) and before which
//!   it stayed shifted: an offset shorter than the windows mixes with what lies beyond it in
//!   their medians. The flag carries its evidence. Or the force reads far quieter than its
//!   sensor does anywhere else while the damper moves (`quiet`: a dead or held channel,
//!   however small the force the motion makes there).
//! - `jump`: the length steps within one or two samples, where no motion can (its step less
//!   the local slope — the median step of the 2·`w` samples around, `w` the ±5 ms on either
//!   side, at least 5 and at most 50 — exceeds 8 robust spreads of that quantity and 4 times its 99.9th
//!   percentile over the record: a jump is rarer than one sample in a thousand), the two
//!   sides of the step stay apart (not a spike: that is an `outlier`) — each side's straight
//!   line over those samples, carried to the step, apart by half the step and the difference
//!   of their slopes per sample (a step against a fast stroke is one, a reading running into
//!   its range limit is a kink) —, and the reading stays
//!   shifted until a step back of at least a quarter of the size (a held reading returns to
//!   where the signal has gone meanwhile), or to the end of the record (a
//!   step within `w` samples of a stretch flagged by the rules before is that stretch's edge:
//!   a frozen reading let go). The flag is the shifted stretch, with the step's size against
//!   the record's own steps; a reading held within its noise band for two 50 ms windows before
//!   the step while the force moves by a tenth of its robust range is a frozen sensor let go (`inconsistent`, the held stretch), and a shifted
//!   stretch held within the saturation band at an extreme of the range is `saturated`.

use crate::record::Record;
use serde::Serialize;

/// One flagged segment of the record.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Flag {
    pub kind: &'static str,
    pub column: String,
    pub t_start: f64,
    pub t_end: f64,
    pub samples: usize,
    /// what the rule saw, against the rest of the record
    #[serde(skip_serializing_if = "Option::is_none")]
    pub evidence: Option<String>,
    /// judged against the kinematics reconstructed from the length (void when v and a are
    /// measured columns)
    #[serde(skip)]
    pub kinematic: bool,
}

/// The screen's findings: the flags and which samples stay (after the margin).
#[derive(Debug, Clone, Default, Serialize)]
pub struct Quality {
    pub flags: Vec<Flag>,
    /// samples left out of fitting and validation (flags with their margin)
    pub excluded: usize,
    pub margin_samples: usize,
    #[serde(skip)]
    pub keep: Vec<bool>,
    /// `keep` without the flags judged against the length's kinematics
    #[serde(skip)]
    pub keep_measured: Vec<bool>,
}

impl Quality {
    /// A record taken as it is (`--keep-all`): every sample stays, the flags are still reported.
    pub fn keep_all(mut self) -> Self {
        self.keep.iter_mut().for_each(|k| *k = true);
        self.keep_measured.iter_mut().for_each(|k| *k = true);
        self.excluded = 0;
        self
    }

    /// The screen for a differentiation window reaching `margin` samples to each side: a wider
    /// window carries a flagged sample into more of its neighbours' v and a, so the left-out
    /// stretches widen by the difference (a narrower one keeps them as they are).
    pub fn for_margin(&self, margin: usize) -> Quality {
        let mut q = self.clone();
        if margin <= self.margin_samples {
            return q;
        }
        let grow = margin - self.margin_samples;
        for keep in [&mut q.keep, &mut q.keep_measured] {
            *keep = dilate_exclusions(keep, grow);
        }
        q.excluded = q.keep.iter().filter(|k| !**k).count();
        q.margin_samples = margin;
        q
    }

    /// The screen for a record whose v and a are measured columns: the flags that compared the
    /// force with the length's own kinematics do not apply to the kinematics the fit uses.
    pub fn for_measured_kinematics(mut self) -> Self {
        self.flags.retain(|f| !f.kinematic);
        self.keep = self.keep_measured.clone();
        self.excluded = self.keep.iter().filter(|k| !**k).count();
        self
    }

    /// One line per flag, for the console and the report.
    pub fn describe(&self) -> Vec<String> {
        self.flags
            .iter()
            .map(|f| {
                let e = f.evidence.as_ref().map_or(String::new(), |e| format!(": {e}"));
                format!("{} in {} from t = {:.4} s to {:.4} s ({} samples){e}", f.kind, f.column, f.t_start, f.t_end, f.samples)
            })
            .collect()
    }
}

pub(crate) fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

fn mean_step(t: &[f64]) -> f64 {
    (t[t.len() - 1] - t[0]) / (t.len() - 1).max(1) as f64
}

/// A clock coarser than the sampling: the stamps advance in quanta (their median non-zero step)
/// larger than the mean step, so that samples share a stamp by rounding. Returns the quantum
/// and how many stamps repeat the one before. The ratio 0.75 sits between a resolved clock
/// (mean step = quantum, jitter aside) and the coarsest that still resolves (quantum = 1.5
/// mean steps repeats every third stamp), so it is no property of one rig.
pub fn coarse_clock(t: &[f64]) -> Option<(f64, usize)> {
    let dt: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    if dt.iter().any(|d| !d.is_finite()) {
        return None;
    }
    let pos: Vec<f64> = dt.iter().copied().filter(|d| *d > 0.0).collect();
    let repeats = dt.iter().filter(|d| **d == 0.0).count();
    if pos.is_empty() || repeats == 0 {
        return None;
    }
    let quantum = median(pos);
    (mean_step(t) < 0.75 * quantum).then_some((quantum, repeats))
}

fn median(mut x: Vec<f64>) -> f64 {
    x.sort_by(|a, b| a.total_cmp(b));
    percentile(&x, 0.5)
}

/// Runs of `true` in `mask` as (start, end exclusive).
fn runs(mask: &[bool]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut k = 0;
    while k < mask.len() {
        if mask[k] {
            let s = k;
            while k < mask.len() && mask[k] {
                k += 1;
            }
            out.push((s, k));
        } else {
            k += 1;
        }
    }
    out
}

struct Screen<'a> {
    t: &'a [f64],
    flags: Vec<Flag>,
    bad: Vec<bool>,
    /// flagged in a column the model's inputs are made of (not the force)
    bad_input: Vec<bool>,
    /// the same two by the rules that do not judge the length's kinematics
    bad_nk: Vec<bool>,
    bad_input_nk: Vec<bool>,
    force_column: &'a str,
}

impl Screen<'_> {
    fn flag(&mut self, kind: &'static str, column: &str, mask: &[bool]) {
        for (s, e) in runs(mask) {
            self.flag_run(kind, column, s, e, None, false);
        }
    }
    fn flag_run(&mut self, kind: &'static str, column: &str, s: usize, e: usize, evidence: Option<String>, kinematic: bool) {
        let (t_start, t_end) = (self.t[s], self.t[e - 1]);
        self.flags.push(Flag { kind, column: column.into(), t_start, t_end, samples: e - s, evidence, kinematic });
        let input = column != self.force_column;
        let set = |m: &mut Vec<bool>| m[s..e].iter_mut().for_each(|b| *b = true);
        set(&mut self.bad);
        if input {
            set(&mut self.bad_input);
        }
        if !kinematic {
            set(&mut self.bad_nk);
            if input {
                set(&mut self.bad_input_nk);
            }
        }
    }
}

fn clipped(x: &[f64]) -> Vec<bool> {
    let n = x.len();
    let mut mask = vec![false; n];
    let (lo, hi) = range_of(x);
    if !(hi > lo) {
        return mask;
    }
    // plateaus: runs of equal consecutive values
    let mut plateaus = Vec::new();
    let mut k = 0;
    while k < n {
        let s = k;
        while k + 1 < n && x[k + 1] == x[s] {
            k += 1;
        }
        k += 1;
        plateaus.push((s, k, x[s]));
    }
    let longest_other = plateaus.iter().filter(|p| p.2 != lo && p.2 != hi).map(|p| p.1 - p.0).max().unwrap_or(1);
    let need = 5.max(3 * longest_other);
    for &(s, e, v) in &plateaus {
        if (v == lo || v == hi) && e - s >= need {
            mask[s..e].iter_mut().for_each(|m| *m = true);
        }
    }
    mask
}

fn robust_range(x: &[f64]) -> f64 {
    let mut s: Vec<f64> = x.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    percentile(&s, 0.99) - percentile(&s, 0.01)
}

fn stuck(l: &[f64], f: &[f64], fs: f64) -> Vec<bool> {
    let n = l.len();
    let w = ((0.05 * fs).round() as usize).max(11);
    let mut mask = vec![false; n];
    if n < w {
        return mask;
    }
    let resolution = resolution(l);
    let f_range = robust_range(f);
    for (k, (rl, rf)) in window_ranges(l, w).into_iter().zip(window_ranges(f, w)).enumerate() {
        if rl <= 2.0 * resolution && rf > 0.1 * f_range {
            mask[k..k + w].iter_mut().for_each(|m| *m = true);
        }
    }
    // a stuck reading lasts as long as it stays within those two steps, also where the force
    // is calm at its ends (the windows that find it need the force to move)
    for (s, e) in runs(&mask.clone()) {
        let (mut lo, mut hi) = range_of(&l[s..e]);
        let mut a = s;
        while a > 0 && l[a - 1].max(hi) - l[a - 1].min(lo) <= 2.0 * resolution {
            a -= 1;
            (lo, hi) = (lo.min(l[a]), hi.max(l[a]));
        }
        let mut b = e;
        while b < n && l[b].max(hi) - l[b].min(lo) <= 2.0 * resolution {
            (lo, hi) = (lo.min(l[b]), hi.max(l[b]));
            b += 1;
        }
        mask[a..b].iter_mut().for_each(|m| *m = true);
    }
    mask
}

fn range_of(x: &[f64]) -> (f64, f64) {
    x.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)))
}

fn outliers(x: &[f64]) -> Vec<bool> {
    let n = x.len();
    let mut mask = vec![false; n];
    if n < 7 {
        return mask;
    }
    let r: Vec<f64> = (0..n)
        .map(|k| {
            let (s, e) = (k.saturating_sub(3), (k + 4).min(n));
            x[k] - median(x[s..e].to_vec())
        })
        .collect();
    let sigma = 1.4826 * median(r.iter().map(|v| v.abs()).collect());
    let limit = (8.0 * sigma).max(0.05 * robust_range(x));
    let hit: Vec<bool> = r.iter().map(|v| v.abs() > limit).collect();
    for (s, e) in runs(&hit) {
        // a spike leaves and comes back: the samples around it agree with each other, where
        // a fast swing of the signal itself goes on somewhere else
        let height = r[s..e].iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let returns = s > 0 && e < n && (x[e] - x[s - 1]).abs() <= 0.25 * height;
        if e - s <= 2 && returns {
            mask[s..e].iter_mut().for_each(|m| *m = true);
        }
    }
    mask
}

/// Sample-to-sample noise: the robust spread of the second difference over √6 (white noise
/// of σ gives a second difference of σ√6; a smooth signal adds almost nothing to it).
pub(crate) fn noise(x: &[f64]) -> f64 {
    if x.len() < 3 {
        return 0.0;
    }
    let d2: Vec<f64> = x.windows(3).map(|w| (w[2] - 2.0 * w[1] + w[0]).abs()).collect();
    1.4826 * median(d2) / 6f64.sqrt()
}

/// The smallest non-zero step between consecutive samples (0 if none).
fn resolution(x: &[f64]) -> f64 {
    let r = x.windows(2).map(|p| (p[1] - p[0]).abs()).filter(|d| *d > 0.0).fold(f64::INFINITY, f64::min);
    if r.is_finite() {
        r
    } else {
        0.0
    }
}

/// Range (max − min) of every window of `w` samples starting at k, by monotone deques.
fn window_ranges(x: &[f64], w: usize) -> Vec<f64> {
    let n = x.len();
    if n < w || w == 0 {
        return Vec::new();
    }
    let mut e = Extremes::default();
    let mut out = Vec::with_capacity(n - w + 1);
    for k in 0..n {
        e.push(x, k);
        if k + 1 >= w {
            e.trim(k + 1 - w);
            out.push(e.range(x));
        }
    }
    out
}

/// Monotone deques of a window's max and min (indices), the window's start moved by `trim`.
#[derive(Default)]
struct Extremes {
    hi: std::collections::VecDeque<usize>,
    lo: std::collections::VecDeque<usize>,
}

impl Extremes {
    fn push(&mut self, x: &[f64], k: usize) {
        while self.hi.back().is_some_and(|&j| x[j] <= x[k]) {
            self.hi.pop_back();
        }
        self.hi.push_back(k);
        while self.lo.back().is_some_and(|&j| x[j] >= x[k]) {
            self.lo.pop_back();
        }
        self.lo.push_back(k);
    }
    fn trim(&mut self, s: usize) {
        while self.hi.front().is_some_and(|&j| j < s) {
            self.hi.pop_front();
        }
        while self.lo.front().is_some_and(|&j| j < s) {
            self.lo.pop_front();
        }
    }
    fn range(&self, x: &[f64]) -> f64 {
        match (self.hi.front(), self.lo.front()) {
            (Some(&h), Some(&l)) => x[h] - x[l],
            _ => 0.0,
        }
    }
    fn clear(&mut self) {
        self.hi.clear();
        self.lo.clear();
    }
}

/// The longest stretch over which `x` stays within `band`, touching neither extreme band,
/// while `other` moves by more than `active`: how long the signal dwells at a level on its own
/// while the damper works (a damper at rest dwells anywhere, and says nothing of a sensor).
fn longest_dwell(x: &[f64], other: &[f64], active: f64, band: f64, lo_band: f64, hi_band: f64) -> usize {
    let (mut best, mut s) = (0, 0);
    let (mut ex, mut eo) = (Extremes::default(), Extremes::default());
    for k in 0..x.len() {
        if x[k] >= hi_band || x[k] <= lo_band {
            ex.clear();
            eo.clear();
            s = k + 1;
            continue;
        }
        ex.push(x, k);
        eo.push(other, k);
        while ex.range(x) > band {
            s += 1;
            ex.trim(s);
            eo.trim(s);
        }
        if eo.range(other) > active {
            best = best.max(k + 1 - s);
        }
    }
    best
}

/// Stretches where `inside` holds, a dip out of it bridged while shorter than a tenth of the
/// stretch so far.
fn bridged(inside: &[bool]) -> Vec<(usize, usize)> {
    let mut out: Vec<(usize, usize)> = Vec::new();
    for (s, e) in runs(inside) {
        match out.last_mut() {
            Some(last) if (s - last.1) * 10 <= last.1 - last.0 => last.1 = e,
            _ => out.push((s, e)),
        }
    }
    out
}

/// A column's own bands: `still` (a reading that does not move: six times its noise, at least
/// two resolution steps and 0.2 % of its robust range), `saturation` (eight times its noise or
/// 2 % of its robust range) and the levels of its top and bottom 0.1 %.
struct Bands {
    /// the sample-to-sample noise ([`noise`]) the bands are made of
    noise: f64,
    still: f64,
    saturation: f64,
    top: f64,
    bottom: f64,
}

impl Bands {
    fn of(x: &[f64]) -> Bands {
        let mut sorted = x.to_vec();
        sorted.sort_by(|a, b| a.total_cmp(b));
        let range = percentile(&sorted, 0.99) - percentile(&sorted, 0.01);
        let noise = noise(x);
        Bands {
            noise,
            still: (6.0 * noise).max(2.0 * resolution(x)).max(0.002 * range),
            saturation: (8.0 * noise).max(0.02 * range),
            top: percentile(&sorted, 0.999),
            bottom: percentile(&sorted, 0.001),
        }
    }
}

/// Whether `x[a..b]` reads within the saturation band (its 5th to 95th percentile, brief dips
/// aside) at or beyond the 99th percentile of the rest of the column (or the 1st): a range
/// limit, not a level the signal passes through.
fn held_at_extreme(x: &[f64], a: usize, b: usize, bands: &Bands) -> Option<String> {
    let mut held = x[a..b].to_vec();
    held.sort_by(|p, q| p.total_cmp(q));
    let (h5, mid, h95) = (percentile(&held, 0.05), percentile(&held, 0.5), percentile(&held, 0.95));
    if h95 - h5 > bands.saturation {
        return None;
    }
    let mut rest: Vec<f64> = x[..a].iter().chain(&x[b..]).copied().collect();
    rest.sort_by(|p, q| p.total_cmp(q));
    if rest.is_empty() {
        return None;
    }
    let (r1, r99) = (percentile(&rest, 0.01), percentile(&rest, 0.99));
    let at = if mid >= r99 {
        "top"
    } else if mid <= r1 {
        "bottom"
    } else {
        return None;
    };
    Some(format!(
        "held within {:.3e} at the {at} of its range (5th–95th percentile {h5:.3e} … {h95:.3e}; the rest of the record's 1st–99th {r1:.3e} … {r99:.3e})",
        bands.saturation
    ))
}

/// How far the running median of `x` (over a tenth of it, 5 to 51 samples) moves: what is left
/// of a held reading's level once its noise and brief dips are taken out.
fn level_wander(x: &[f64]) -> f64 {
    let w = (x.len() / 10).clamp(5, 51) | 1;
    if x.len() < w {
        return f64::INFINITY;
    }
    let mut buf = Vec::with_capacity(w);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for win in x.windows(w) {
        buf.clear();
        buf.extend_from_slice(win);
        let (_, m, _) = buf.select_nth_unstable_by(w / 2, |a, b| a.total_cmp(b));
        lo = lo.min(*m);
        hi = hi.max(*m);
    }
    hi - lo
}

/// Whether the stretch `s..e` in the saturation band holds one level flat: the samples within
/// the still band of its median span a run of which two thirds or more lie in that band (a
/// turnaround crosses the level on its two flanks, so its span is mostly off it), entered and
/// left three times faster than a parabola that stays as long within the still band (4·still
/// over the span), and what moves within the band is the sensor's noise: spread about the
/// level by at most twice the noise `sigma`, or as white as noise (the median squared step at
/// least the median squared deviation, half what white noise gives; a motion that hovers
/// within the band, turning twice, moves far less per sample than it spans: a quarter).
/// Returns the span and that factor. Only where the still band is a quarter of the saturation
/// band or less: else the two bands cannot tell a level from a turnaround.
fn held_flat(x: &[f64], s: usize, e: usize, still: f64, band: f64, sigma: f64) -> Option<(usize, f64)> {
    if !(4.0 * still <= band) {
        return None;
    }
    let level = median(x[s..e].to_vec());
    let on = |k: usize| (x[k] - level).abs() <= still;
    let a = (s..e).find(|&k| on(k))?;
    let b = (s..e).rev().find(|&k| on(k))? + 1;
    let span = b - a;
    let held = (a..b).filter(|&k| on(k)).count();
    let m = (span / 4).clamp(2, 20);
    if span < 11 || 3 * held < 2 * span || a < m || b + m > x.len() {
        return None;
    }
    let slope_in = (x[a] - x[a - m]).abs() / m as f64;
    let slope_out = (x[b - 1] - x[b - 1 + m]).abs() / m as f64;
    let abrupt = slope_in.min(slope_out) * span as f64 / (4.0 * still);
    // medians, so that the few samples of the way in and out, inside the band, do not count
    let dev2 = median((a..b).filter(|&k| on(k)).map(|k| (x[k] - level).powi(2)).collect());
    let steps: Vec<f64> = (a..b - 1).filter(|&k| on(k) && on(k + 1)).map(|k| (x[k + 1] - x[k]).powi(2)).collect();
    let step2 = if steps.is_empty() { 0.0 } else { median(steps) };
    // (a Gaussian's median square is 0.455 of its variance)
    let noise_only = dev2 <= 0.455 * 4.0 * sigma * sigma || step2 >= dev2;
    (abrupt > 3.0 && noise_only).then_some((span, abrupt))
}

/// `saturated` (see the module's doc): stretches of `x` held at an extreme while `other` moves.
/// With `levels`, also a level held flat however short ([`held_flat`]).
fn saturated(x: &[f64], other: &[f64], taken: &[bool], levels: bool) -> Vec<(usize, usize, String)> {
    let n = x.len();
    if n < 20 {
        return Vec::new();
    }
    let Bands { noise: sigma, saturation: band, top, bottom, still } = Bands::of(x);
    // a reading whose noise leaves fewer than four bands between its extremes holds no level
    // that its own spread would not
    if !(band > 0.0) || 4.0 * band > robust_range(x) {
        return Vec::new();
    }
    let (hi_band, lo_band) = (top - band, bottom + band);
    let other_range = robust_range(other);
    let dwell = longest_dwell(x, other, 0.1 * other_range, band, lo_band, hi_band).max(1);
    // the mean slope over `m` samples beside the stretch, going in and coming out
    let slope = |a: usize, b: usize| (x[b] - x[a]).abs() / (b - a) as f64;
    let mut out = Vec::new();
    for (at_top, inside) in
        [(true, x.iter().map(|&v| v >= hi_band).collect::<Vec<bool>>()), (false, x.iter().map(|&v| v <= lo_band).collect())]
    {
        for (s, e) in bridged(&inside) {
            let len = e - s;
            let already = taken[s..e].iter().filter(|t| **t).count();
            let (omin, omax) = range_of(&other[s..e]);
            // A smooth turnaround that dwells D samples within the band enters it at a slope of
            // at most about 4·band/D; a reading cut off by a range limit arrives much faster.
            let m = (len / 4).clamp(3, 50);
            let sides: Vec<f64> =
                [(s >= m).then(|| slope(s - m, s)), (e + m <= n).then(|| slope(e - 1, e + m - 1))].into_iter().flatten().collect();
            let abrupt = sides.iter().copied().fold(f64::INFINITY, f64::min) * len as f64 / (4.0 * band);
            // Held twice as long as any dwell elsewhere and entered three times faster than a
            // smooth turnaround; or, where smooth peaks dwell nearly as long (a slow sweep block),
            // the two margins together at least six and the reading flat: its running median
            // stays within half the band, as a held level does and a motion that turns around
            // within the band (and comes back) does not.
            let margins = (len > 2 * dwell && abrupt > 3.0)
                || (len > dwell && abrupt > 3.0 && len as f64 * abrupt > 6.0 * dwell as f64 && level_wander(&x[s..e]) <= 0.5 * band);
            // Or held flat, for however short: a range limit bites at every peak that would pass
            // it, each stretch shorter than the longest dwell of the smooth turnarounds
            let flat = if levels && !margins { held_flat(x, s, e, still, band, sigma) } else { None };
            if (margins || flat.is_some()) && len >= 11 && !sides.is_empty() && already * 2 < len && omax - omin > 0.1 * other_range {
                let end = if at_top { "maximum" } else { "minimum" };
                let held = match (margins, flat) {
                    (false, Some((h, ab))) => format!(
                        "held within {band:.3e} of its {end} for {len} samples, {h} of them within {still:.3e} (its still band) of one level, entered and left {ab:.0}× faster than a turnaround that stays so long within that band, as a reading cut off by a range limit is"
                    ),
                    _ => format!(
                        "held within {band:.3e} of its {end} for {len} samples, entered and left {abrupt:.0}× faster than a smooth turnaround that dwells so long; elsewhere it stays within such a band for at most {dwell} samples"
                    ),
                };
                let evidence = format!("{held}; the other column moved {:.3e} meanwhile", omax - omin);
                out.push((s, e, evidence));
            }
        }
    }
    out
}

/// `inconsistent` (see the module's doc): stretches where the force and the length disagree.
fn inconsistent(l: &[f64], f: &[f64], fs: f64, taken: &[bool]) -> Vec<(usize, usize, &'static str, String)> {
    let n = l.len();
    let w = ((0.05 * fs).round() as usize).max(11);
    if n < 2 * w {
        return Vec::new();
    }
    let (bl, bf) = (Bands::of(l).still, (6.0 * noise(f)).max(2.0 * resolution(f)));
    let (rl, rf) = (window_ranges(l, w), window_ranges(f, w));
    let f_range = robust_range(f);
    // the length within its noise band over a window; such a stretch is frozen when the force
    // sweeps inside it, and the whole still stretch is flagged
    let mut still = vec![false; n];
    let mut sweeps = vec![false; n];
    let mut dropout = vec![false; n];
    for k in 0..rl.len() {
        if rl[k] <= bl {
            still[k..k + w].iter_mut().for_each(|m| *m = true);
            // a sweep the force's noise cannot make (twice its still band)
            if rf[k] > (0.25 * f_range).max(2.0 * bf) {
                sweeps[k] = true;
            }
        }
        let near_zero = f[k..k + w].iter().all(|v| v.abs() <= bf.max(0.01 * f_range));
        if near_zero && rl[k] > 10.0 * bl && rf[k] <= bf.max(0.01 * f_range) {
            dropout[k..k + w].iter_mut().for_each(|m| *m = true);
        }
    }
    // A dropout lasts as long as the reading stays in the zero band, also where the damper
    // turns and the length moves too little for the window test (the stretch it is judged by)
    let zero = |k: usize| f[k].abs() <= bf.max(0.01 * f_range);
    for (s, e) in runs(&dropout.clone()) {
        let lo = (0..s).rev().take_while(|&k| zero(k)).last().unwrap_or(s);
        let hi = (e..n).take_while(|&k| zero(k)).last().map_or(e, |k| k + 1);
        dropout[lo..hi].iter_mut().for_each(|m| *m = true);
    }
    let mut frozen = vec![false; n];
    for (s, e) in runs(&still) {
        if sweeps[s..e].contains(&true) {
            frozen[s..e].iter_mut().for_each(|m| *m = true);
        }
    }
    // A damper moving slowly under a noisy force sensor reads a force within the band that
    // still follows its motion, and one at rest reads zero as a dropout does: a reading is a
    // dropout's only where it falls short of the force the motion makes elsewhere in the
    // record. Only such stretches stay (as long as a dropout must be), on through where the
    // motion is too slow to tell, with the half window beside them (a window centred there
    // reaches across the dropout's edge).
    let zero_runs = runs(&dropout);
    if !zero_runs.is_empty() {
        let (cells, linear) = motion_force(l, f, w);
        let sigma = noise(f);
        for (s, e) in zero_runs {
            let (a, b) = (against_motion(&f[s..e], &cells[s..e], sigma, w), against_motion(&f[s..e], &linear[s..e], sigma, w));
            let short: Vec<bool> = a.iter().zip(&b).map(|(a, b)| *a == Some(false) && *b == Some(false)).collect();
            let followed: Vec<bool> = a.iter().zip(&b).map(|(a, b)| *a == Some(true) || *b == Some(true)).collect();
            let mut keep = vec![false; e - s];
            for (mut a, mut b) in runs(&short).into_iter().filter(|(a, b)| b - a >= 2 * w) {
                // on through where the motion is too slow to tell (the damper turns, or rests)
                while a > 0 && !followed[a - 1] {
                    a -= 1;
                }
                while b < e - s && !followed[b] {
                    b += 1;
                }
                keep[a.saturating_sub(w / 2)..(b + w / 2).min(e - s)].iter_mut().for_each(|m| *m = true);
            }
            dropout[s..e].iter_mut().zip(&keep).for_each(|(d, k)| *d = *k);
        }
    }
    let mut out = Vec::new();
    for (mask, column) in [(&frozen, "length"), (&dropout, "force")] {
        for (s, e) in runs(mask) {
            if e - s < 2 * w || taken[s..e].iter().filter(|t| **t).count() * 2 >= e - s {
                continue;
            }
            // a dropout reads zero and stays there; a force that crosses zero slowly (a gas
            // spring against the damping) moves through the band: its halves' means differ by
            // more than four standard errors of the noise
            if column == "force" {
                let m = (s + e) / 2;
                let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
                let se = 2.0 * noise(f) / ((e - s) as f64).sqrt();
                if (mean(&f[s..m]) - mean(&f[m..e])).abs() > 4.0 * se {
                    continue;
                }
            }
            let lr = range_of(&l[s..e]);
            let fr = range_of(&f[s..e]);
            // elsewhere: the force sweep that goes with so little motion, or the motion with so flat a force
            let outside = |k: usize| k + w <= s || k >= e;
            let evidence = if column == "length" {
                let typical = (0..rl.len()).filter(|&k| outside(k) && rl[k] <= bl).map(|k| rf[k]).fold(0.0f64, f64::max);
                format!(
                    "the force swept {:.4e} while the length moved {:.3e} (its noise band {bl:.3e}); elsewhere a 50 ms window that moved as little swept at most {typical:.4e}",
                    fr.1 - fr.0,
                    lr.1 - lr.0
                )
            } else {
                format!(
                    "the force read {:.3e} … {:.3e} (zero within its noise band {bf:.3e}) while the length moved {:.3e}",
                    fr.0,
                    fr.1,
                    lr.1 - lr.0
                )
            };
            out.push((s, e, column, evidence));
        }
    }
    out
}

/// The force the motion makes over the record, two ways: at each sample, the median force of
/// the record's samples in the same cell of the length and its rate over ±`w`/4 samples (so
/// that the length's noise barely moves it), 16 × 16 cells at the two's quantiles; and the
/// rate times the force's least-squares slope on it through zero. A gas spring or an end stop
/// makes the force depend on where the rod is, a valve on how fast it moves, and none of them
/// linearly, which the cells follow; a force sensor's zero that drifts moves the force at rest
/// from one end of the record to the other, which the cells mix and the slope leaves at zero.
/// A dropout is too short to move the medians of its cells.
fn motion_force(l: &[f64], f: &[f64], w: usize) -> (Vec<f64>, Vec<f64>) {
    const CELLS: usize = 16;
    let n = l.len();
    let h = (w / 4).max(1);
    let rate: Vec<f64> = (0..n).map(|k| l[(k + h).min(n - 1)] - l[k.saturating_sub(h)]).collect();
    let edges = |x: &[f64]| {
        let mut s = x.to_vec();
        s.sort_by(f64::total_cmp);
        (1..CELLS).map(|i| percentile(&s, i as f64 / CELLS as f64)).collect::<Vec<f64>>()
    };
    let (el, er) = (edges(l), edges(&rate));
    let cell = |e: &[f64], x: f64| e.partition_point(|&b| b < x);
    let at: Vec<usize> = (0..n).map(|k| cell(&el, l[k]) * CELLS + cell(&er, rate[k])).collect();
    let mut members: Vec<Vec<f64>> = vec![Vec::new(); CELLS * CELLS];
    for k in 0..n {
        members[at[k]].push(f[k]);
    }
    let medians: Vec<f64> = members.into_iter().map(|m| if m.is_empty() { 0.0 } else { median(m) }).collect();
    let (fr, rr) = rate.iter().zip(f).fold((0.0, 0.0), |(a, b), (r, f)| (a + f * r, b + r * r));
    let beta = if rr > 0.0 { fr / rr } else { 0.0 };
    (at.iter().map(|&c| medians[c]).collect(), rate.iter().map(|r| beta * r).collect())
}

/// Per sample of a stretch: how the force over the window of `w` samples centred on it
/// (within the stretch) stands to the force the motion makes over the record (`made`,
/// [`motion_force`]), by the reading's share of it and four standard errors of the noise
/// `sigma` along it: `Some(false)` where it falls short (less than half of it, and less than
/// all of it by four errors, of a force whose RMS is three times the noise at least: a dropout
/// reads noise about zero where the damper makes a force), `Some(true)` where it follows
/// (half of it at least, and more than none by four errors: a slow damper under a noisy sensor
/// reads its force within the band), `None` where the motion makes too little force to tell
/// (a damper at rest, or turning).
fn against_motion(f: &[f64], made: &[f64], sigma: f64, w: usize) -> Vec<Option<bool>> {
    let n = f.len();
    // prefix sums of m² and f·m: every window's share in constant time
    let mut p = vec![[0.0f64; 2]; n + 1];
    for k in 0..n {
        p[k + 1] = [p[k][0] + made[k] * made[k], p[k][1] + f[k] * made[k]];
    }
    (0..n)
        .map(|k| {
            let (lo, hi) = (k.saturating_sub(w / 2), (k + w / 2 + 1).min(n));
            let (mm, fm) = (p[hi][0] - p[lo][0], p[hi][1] - p[lo][1]);
            if !(mm > 0.0) {
                return None;
            }
            let (share, se) = (fm / mm, sigma / mm.sqrt());
            if share < 0.5 && 1.0 - share > 4.0 * se && mm > (hi - lo) as f64 * 9.0 * sigma * sigma {
                Some(false)
            } else if share >= 0.5 && share > 4.0 * se {
                Some(true)
            } else {
                None
            }
        })
        .collect()
}

/// Pearson's correlation of `x` and `y` over the samples `idx`.
fn correlation(idx: &[usize], x: &[f64], y: &[f64]) -> f64 {
    let m = idx.len() as f64;
    let (mx, my) = (idx.iter().map(|&k| x[k]).sum::<f64>() / m, idx.iter().map(|&k| y[k]).sum::<f64>() / m);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for &k in idx {
        let (dx, dy) = (x[k] - mx, y[k] - my);
        sxy += dx * dy;
        sxx += dx * dx;
        syy += dy * dy;
    }
    if sxx > 0.0 && syy > 0.0 {
        sxy / (sxx * syy).sqrt()
    } else {
        0.0
    }
}

/// `inconsistent`, an offset jump of the force sensor (see the module's doc): stretches where
/// the residual of a first F(v, a) fit steps and stays stepped by the same amount at every
/// speed and in both directions, as an offset does and no damper physics does (a control or a
/// temperature scales the force: its change differs in sign between the strokes and grows
/// with the speed).
fn offset_jumps(r: &Record, taken: &[bool]) -> Vec<(usize, usize, String)> {
    let n = r.len();
    let Ok((v, a)) = crate::record::Differentiator::default().derivatives(&r.l, r.fs) else { return Vec::new() };
    // the window: two cycles of the motion (four sign changes of v), so both strokes are in it
    // (sign changes with hysteresis at half the median speed: noise near rest is no cycle)
    let vabs_med = median(v.iter().map(|x| x.abs()).collect());
    let h = 0.5 * vabs_med;
    let mut crossings = Vec::new();
    let mut up: Option<bool> = None;
    for (k, &x) in v.iter().enumerate() {
        let now = if x > h {
            Some(true)
        } else if x < -h {
            Some(false)
        } else {
            None
        };
        if let (Some(u), Some(nw)) = (up, now) {
            if u != nw {
                crossings.push(k);
            }
        }
        if now.is_some() {
            up = now;
        }
    }
    if crossings.len() < 16 {
        return Vec::new();
    }
    let half = median(crossings.windows(2).map(|c| (c[1] - c[0]) as f64).collect());
    let w = ((4.0 * half) as usize).max(50);
    if n < 6 * w {
        return Vec::new();
    }
    // the first fit: 8 local models on at most 4000 kept samples
    let idx: Vec<usize> = (0..n).filter(|&k| !taken[k]).collect();
    let step = idx.len().div_ceil(4000).max(1);
    let sub: Vec<usize> = idx.iter().copied().step_by(step).collect();
    if sub.len() < 200 {
        return Vec::new();
    }
    let Ok(params) = lolimot::LolimotParams::new().max_models(12).check() else { return Vec::new() };
    // F(v, a, l) and the record's other columns that move (a control signal, a temperature): a
    // force that follows a measured control leaves a residual F(v, a, l) alone would not
    // explain, wider than an offset; a column that echoes the force would explain the offset
    // too, and is left out (|r| ≥ 0.9 with the force)
    let mut inputs: Vec<&[f64]> = vec![&v, &a, &r.l];
    for x in &r.extra {
        let (lo, hi) = range_of(x);
        if hi > lo && (hi - lo).is_finite() && correlation(&sub, x, &r.f).abs() < 0.9 {
            inputs.push(x);
        }
    }
    // out of fold: five contiguous folds, each predicted by a fit on the others, so that a
    // shifted stretch is not absorbed by the fit that judges it
    let folds = 5;
    let mut pred = vec![0.0; n];
    for f in 0..folds {
        let (lo, hi) = (f * sub.len() / folds, (f + 1) * sub.len() / folds);
        let train: Vec<usize> = sub[..lo].iter().chain(&sub[hi..]).copied().collect();
        let col = |x: &[f64]| train.iter().map(|&k| x[k]).collect::<Vec<f64>>();
        let cols: Vec<Vec<f64>> = inputs.iter().map(|x| col(x)).collect();
        let sf = col(&r.f);
        let names = (0..inputs.len()).map(|i| format!("x{i}")).collect();
        let Ok(fit) = params.fit(&lolimot::Dataset::new(names, cols.iter().map(|c| c.as_slice()).collect(), &sf), None) else {
            return Vec::new();
        };
        let start = if f == 0 { 0 } else { sub[lo] };
        let end = if f + 1 == folds { n } else { sub[hi] };
        let p = lolimot::predict(fit.model(), &inputs.iter().map(|x| &x[start..end]).collect::<Vec<&[f64]>>());
        pred[start..end].copy_from_slice(&p);
    }
    let res: Vec<f64> = r.f.iter().zip(&pred).map(|(f, p)| f - p).collect();
    let spread = 1.4826 * median(idx.iter().map(|&k| res[k].abs()).collect());
    let med_of = |lo: usize, hi: usize, pick: &dyn Fn(usize) -> bool| -> Option<f64> {
        let xs: Vec<f64> = (lo..hi).filter(|&k| !taken[k] && pick(k)).map(|k| res[k]).collect();
        (xs.len() >= 10).then(|| median(xs))
    };
    // the residual's step at k: after minus before, over the windows on either side
    let step_at = |k: usize| -> Option<f64> { Some(med_of(k, k + w, &|_| true)? - med_of(k - w, k, &|_| true)?) };
    let stride = (w / 8).max(1);
    let points: Vec<(usize, f64)> = (w..n - w).step_by(stride).filter_map(|k| step_at(k).map(|d| (k, d))).collect();
    // A step beyond four robust spreads of the residual (`strong`), or within them but beyond
    // eight spreads of the windows' steps themselves: under a noisy sensor over a well-fitted
    // force, the medians of w samples move far less than one sample does. Such a weak step
    // must agree more closely across the strokes and speeds below.
    let floor_range = 0.05 * robust_range(&r.f);
    let step_spread = 1.4826 * median(points.iter().map(|p| p.1.abs()).collect());
    let strong = floor_range.max(4.0 * spread);
    let need = floor_range.max((4.0 * spread).min(8.0 * step_spread));
    let mut jumps: Vec<(usize, f64)> = Vec::new();
    let mut i = 0;
    while i < points.len() {
        if points[i].1.abs() < need {
            i += 1;
            continue;
        }
        let mut j = i;
        while j + 1 < points.len() && points[j + 1].1.abs() >= need && points[j + 1].1.signum() == points[i].1.signum() {
            j += 1;
        }
        let best = points[i..=j].iter().copied().max_by(|x, y| x.1.abs().total_cmp(&y.1.abs())).expect("a run");
        jumps.push(best);
        i = j + 1;
    }
    if jumps.is_empty() {
        return Vec::new();
    }
    let fexcess = step_excess(&r.f, slope_window(r.fs));
    // and a step no noise of the record makes: five robust spreads of the force's own step
    // excess (Gaussian noise passes 5σ once in 3.5 million samples; at 15 N of noise and 2 kHz
    // half of a 120 N shift is a step the noise makes within any half window)
    let floor = 5.0 * 1.4826 * median(fexcess.iter().map(|x| x.abs()).collect());
    // the force's largest step of `sign` within half a window of k (fexcess[j]: from j to j + 1)
    let largest_step = |k: usize, sign: f64| -> Option<usize> {
        (k.saturating_sub(w / 2)..(k + w / 2).min(fexcess.len())).max_by(|&x, &y| (fexcess[x] * sign).total_cmp(&(fexcess[y] * sign)))
    };
    // Under a noisy sensor one sample's step cannot show half the shift above the noise's own
    // steps; over m samples on either side it can: each side's line carried to the step
    // differs by half the shift at least, within half a window, where m makes five standard
    // errors of that difference (σ√(8/m) for two lines of m samples) half the shift, and m is
    // at most an eighth of a window (a quarter of a stroke: the motion changes the force no
    // faster than that, and the lines take out its slope).
    let sigma_f = noise(&r.f);
    let sharp = |k: usize, d: f64| -> bool {
        let m = (800.0 * sigma_f * sigma_f / (d * d)).ceil().max(2.0) as usize;
        if m > w / 8 || k < w / 2 + m || k + w / 2 + m > n {
            return false;
        }
        (k - w / 2..k + w / 2).any(|j| {
            let at = j as f64 + 0.5;
            let (after, _) = line_at(&r.f[j + 1..j + 1 + m], j + 1, at);
            let (before, _) = line_at(&r.f[j + 1 - m..j + 1], j + 1 - m, at);
            (after - before) * d.signum() >= 0.5 * d.abs()
        })
    };
    // A step where the motion goes on as before: the RMS speed over the windows on either side
    // within a factor two (a sweep that changes its amplitude between blocks changes the first
    // fit's error with it, as sharply and alike for both strokes: 3.5× at such a change, at
    // most 1.6× across the offsets of a random sweep of rig parameters)
    let rms = |lo: usize, hi: usize| (v[lo..hi].iter().map(|x| x * x).sum::<f64>() / (hi - lo) as f64).sqrt();
    let steady = |k: usize| -> bool {
        let (b, a) = (rms(k - w, k), rms(k, (k + w).min(n)));
        a.min(b) > 0.0 && a.max(b) <= 2.0 * a.min(b)
    };
    let mut out = Vec::new();
    let mut used_until = 0;
    for &(k0, d) in &jumps {
        if k0 < used_until {
            continue;
        }
        // the same step for both strokes, slow and fast
        let groups: [(&str, &dyn Fn(usize) -> bool); 4] = [
            ("v > 0", &|k| v[k] > 0.0),
            ("v < 0", &|k| v[k] < 0.0),
            ("slower", &|k| v[k].abs() < vabs_med),
            ("faster", &|k| v[k].abs() >= vabs_med),
        ];
        // (a group the windows hold too few samples of, the faster half in a slow block of a
        // sweep, is left out; both strokes are needed)
        // (in a slow block of a sweep two cycles of the median motion may hold one stroke
        // only: the windows widen, up to four times, until both strokes are on both sides)
        let group_shifts = |gw: usize| -> Vec<Option<f64>> {
            let (lo, hi) = (k0.saturating_sub(gw), (k0 + gw).min(n));
            groups.iter().map(|(_, g)| Some(med_of(k0, hi, g)? - med_of(lo, k0, g)?)).collect()
        };
        let mut gw = w;
        let mut shifts = group_shifts(gw);
        while (shifts[0].is_none() || shifts[1].is_none()) && gw < 4 * w {
            gw *= 2;
            shifts = group_shifts(gw);
        }
        if shifts[0].is_none() || shifts[1].is_none() {
            continue;
        }
        let (groups, shifts): (Vec<_>, Vec<f64>) = groups.iter().zip(&shifts).filter_map(|(g, s)| s.map(|s| (g, s))).unzip();
        // a sensor's zero jumps from one sample to the next: the force itself steps by at
        // least half the shift near k0 (a control, a temperature or an end stop changes the
        // force as fast as the motion and the valve let it, and no faster)
        let Some(j) = largest_step(k0, d.signum()) else { continue };
        let thr = (0.5 * d.abs()).max(floor);
        if !((fexcess[j] * d.signum() >= thr || sharp(k0, d)) && steady(k0)) {
            continue;
        }
        let (lo, hi) = shifts.iter().fold((f64::INFINITY, 0.0f64), |(l, h), s| (l.min(s.abs()), h.max(s.abs())));
        // (a weak step within 1.5×: a block of the excitation the first fit misses shifts the
        // two strokes' residuals apart, by 2× on a drift record of the sweep, where offsets of
        // the sweep's families agree within 1.45×)
        let agree = if d.abs() >= strong { 3.0 } else { 1.5 };
        if !(shifts.iter().all(|s| s.signum() == d.signum()) && agree * lo >= hi) {
            continue;
        }
        // it lasts until the residual steps back by about as much, or to the end
        // the stretch lies between this step and the one back: after it, or else before it
        // (when the first step was too weak or mixed to judge, its mirror is judged)
        let opposite = |p: &(usize, f64)| p.1.signum() != d.signum() && p.1.abs() >= 0.5 * d.abs();
        let strongest = |run: &[(usize, f64)]| run.iter().max_by(|x, y| x.1.abs().total_cmp(&y.1.abs())).map(|p| p.0);
        let after = points.iter().position(|p| p.0 > k0 && opposite(p)).and_then(|i| {
            let j = points[i..].iter().position(|p| !opposite(p)).map_or(points.len(), |j| i + j);
            strongest(&points[i..j])
        });
        let before = points.iter().rposition(|p| p.0 + w < k0 && p.0 >= used_until && opposite(p)).and_then(|j| {
            let i = points[..=j].iter().rposition(|p| !opposite(p)).map_or(0, |i| i + 1);
            strongest(&points[i..=j])
        });
        let (k0, end) = match (after, before) {
            (Some(e), _) => (k0, e),
            (None, Some(b)) => (b, k0),
            (None, None) => (k0, n),
        };
        // The edges to the sample: the windows place them to a stride of w/8, and a stretch
        // flagged some samples late leaves shifted samples in, which weigh like the rest of
        // a test part's error together. A zero jumps from one sample to the next, so each edge
        // is the force's largest step of the stretch's sign (into it, then out) within half a
        // window, where that step is at least half the shift; elsewhere the windows' edge stays.
        let inside = if before.is_some() && after.is_none() { -d.signum() } else { d.signum() };
        let edge = |k: usize, sign: f64| largest_step(k, sign).filter(|&j| fexcess[j] * sign >= thr).map_or(k, |j| j + 1);
        let start = edge(k0, inside);
        // An offset held for less than the windows (two motion cycles) mixes in their medians
        // with what lies beyond it, and they place its end wrongly. From a sample-exact start,
        // the step back is the first one-sample step of the other sign after which the
        // residual is back where it was before the start, up to the next such step of either
        // sign (a control's), while it stayed shifted from the start to that step.
        let pre = (inside == d.signum() && start != k0 && start >= w).then(|| med_of(start - w, start, &|_| true)).flatten();
        let back = pre.and_then(|pre| {
            let steps: Vec<usize> = (start + 1..fexcess.len()).filter(|&j| fexcess[j].abs() >= thr).collect();
            steps.iter().enumerate().filter(|(_, &j)| -fexcess[j] * inside >= thr).find_map(|(i, &j)| {
                // (a step back within ten samples of the record's end has too little after it)
                let last = (j + 1 + w).min(n);
                if j + 11 > last {
                    return None;
                }
                let next = steps.get(i + 1).map_or(n, |&x| x + 1).clamp(j + 11, last);
                let (held, then) = (med_of(start, j + 1, &|_| true)?, med_of(j + 1, next, &|_| true)?);
                ((held - then) * inside >= 0.5 * d.abs() && (then - pre).abs() <= 0.5 * d.abs()).then_some(j + 1)
            })
        });
        let (end, stop) = match back {
            Some(j) => (j, j),
            None => (end, if end < n { edge(end, -inside) } else { n }),
        };
        // the windows' steps up to their edge are this stretch's, whichever edge is kept (up to
        // a window past a step back found to the sample: the windows see it that far)
        used_until = if back.is_some() { end + w } else { end.max(stop) + 1 };
        let (k0, end) = if start < stop { (start, stop) } else { (k0, end) };
        let parts: Vec<String> = groups.iter().zip(&shifts).map(|((name, _), s)| format!("{s:+.3e} ({name})")).collect();
        out.push((
            k0,
            end,
            format!(
                "the force shifted by {d:+.3e} against the out-of-fold prediction of a first F(v, a, l) fit, alike for both strokes and at every speed: {}, as an offset of the sensor does (a damper's own change differs between the strokes); elsewhere that fit's residual spreads ±{spread:.3e}",
                parts.join(", ")
            ),
        ));
    }
    out
}

/// `inconsistent` (or `saturated` at an extreme): the force reads far quieter than its sensor
/// does anywhere else, while the damper moves. Over 50 ms windows (every quarter window) the
/// force's sample-to-sample noise is below [`QUIET`] times its median over the record, in
/// windows where the length leaves its still band, for two windows at least; and the noise
/// pooled over the whole stretch is below [`QUIET`] times the sensor's floor, the 1st
/// percentile of the same estimate over every other stretch of the same length (at rest or
/// not: a smooth force decaying as the rig stops is as quiet as the sensor reads at rest, and
/// no quieter). A dead or held channel (a dropout to zero, a reading latched at its range
/// limit, a frozen value) reads below that floor however small the force the motion makes
/// there.
///
/// Half: on the 36 clean records of the random sweep of rig families (0.5–5 kHz, force noise
/// 1–60 N) and the measured MR record the quietest stretch that passes the windows reads 0.73×
/// the floor or more (the MR record's rig stop 1.5×); a force latched at its range limit with
/// a third of the sensor's noise on it reads 0.23–0.26×.
const QUIET: f64 = 0.5;

fn quiet(f: &[f64], l: &[f64], fs: f64, taken: &[bool]) -> Vec<(usize, usize, String)> {
    let n = f.len();
    let w = ((0.05 * fs).round() as usize).max(11);
    if n < 8 * w {
        return Vec::new();
    }
    let stride = (w / 4).max(1);
    let starts: Vec<usize> = (0..=n - w).step_by(stride).collect();
    let local: Vec<f64> = starts.iter().map(|&k| noise(&f[k..k + w])).collect();
    let mut sorted = local.clone();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let typical = percentile(&sorted, 0.5);
    let still = Bands::of(l).still;
    let rl = window_ranges(l, w);
    let hushed: Vec<bool> = local.iter().map(|&q| q < QUIET * typical).collect();
    let mut mask = vec![false; n];
    for (i, &k) in starts.iter().enumerate() {
        if hushed[i] && rl[k] > still {
            mask[k..k + w].iter_mut().for_each(|m| *m = true);
        }
    }
    // two moving quiet stretches joined by windows as quiet where the length stands still are
    // one reading: a dead channel stays dead while the damper pauses (alone, a quiet stretch at
    // rest is no fault: a rig at rest may read quieter than anywhere it moves)
    let mut joined: Vec<(usize, usize)> = Vec::new();
    for (a, b) in runs(&mask) {
        if let Some(last) = joined.last_mut() {
            // the windows k = i·stride that overlap the gap: k + w > its start, k < its end
            let (i0, i1) = ((last.1 + 1).saturating_sub(w).div_ceil(stride), a.div_ceil(stride).min(hushed.len()));
            if i0 < i1 && hushed[i0..i1].iter().all(|&h| h) {
                last.1 = b;
                continue;
            }
        }
        joined.push((a, b));
    }
    let l_range = robust_range(l);
    let mut out = Vec::new();
    for (a, b) in joined {
        let (lo, hi) = range_of(&l[a..b]);
        let already = taken[a..b].iter().filter(|t| **t).count();
        if b - a < 2 * w || hi - lo <= 0.1 * l_range || already * 2 >= b - a {
            continue;
        }
        let inside: Vec<f64> = starts.iter().zip(&local).filter(|(&k, _)| k >= a && k + w <= b).map(|(_, &q)| q).collect();
        // the quiet windows overhang the quiet reading by up to half a window: its edges are
        // where the reading leaves its level by more than ten of its own noise
        let level_noise = median(inside.clone());
        let held = median(f[a..b].to_vec());
        let off = |k: usize| (f[k] - held).abs() > 10.0 * level_noise;
        let (mut a, mut b) = (a, b);
        while a < b && off(a) {
            a += 1;
        }
        while b > a && off(b - 1) {
            b -= 1;
        }
        if b - a < w {
            continue;
        }
        // the run's noise pooled over all its samples, against the same estimate over every
        // stretch of its length elsewhere: the quietest of those is what the sensor reads at
        // its quietest, measured as precisely as the run is (a 50 ms window's estimate scatters
        // by ±15–25 %, so its 1st percentile sits well below the sensor's real floor)
        let m = b - a;
        let step = m.div_ceil(8).max(1);
        let mut outside: Vec<f64> = (0..=n - m).step_by(step).filter(|&k| k + m <= a || k >= b).map(|k| noise(&f[k..k + m])).collect();
        if inside.is_empty() || outside.len() < 100 {
            continue;
        }
        outside.sort_by(|a, b| a.total_cmp(b));
        let floor = percentile(&outside, 0.01);
        let level = noise(&f[a..b]);
        if !(level < QUIET * floor) {
            continue;
        }
        out.push((
            a,
            b,
            format!(
                "the force read {:+.3e} with a sample-to-sample noise of {level:.3e} over {} samples while the length moved by {:.3e}, {:.0}× below the quietest its sensor reads elsewhere ({floor:.3e}, the 1st percentile over every stretch of that length elsewhere): a dead or held channel",
                median(f[a..b].to_vec()),
                b - a,
                hi - lo,
                floor / level.max(f64::MIN_POSITIVE),
            ),
        ));
    }
    out
}

/// The steps on either side that make a step's local slope: ±5 ms, at least 5 and at most 50
/// (a median over more than a hundred steps per sample would cost more than the screen is
/// worth at tens of kHz, and 50 steps still make a local slope).
fn slope_window(fs: f64) -> usize {
    ((0.005 * fs).round() as usize).clamp(5, 50)
}

/// Each step x[k+1] − x[k] less the local slope (the median step over the `w` steps on either
/// side, the step itself left out): what no smooth motion makes.
fn step_excess(x: &[f64], w: usize) -> Vec<f64> {
    let d: Vec<f64> = x.windows(2).map(|p| p[1] - p[0]).collect();
    let mut around = Vec::with_capacity(2 * w);
    (0..d.len())
        .map(|k| {
            let (lo, hi) = (k.saturating_sub(w), (k + w + 1).min(d.len()));
            around.clear();
            around.extend((lo..hi).filter(|&j| j != k).map(|j| d[j]));
            if around.is_empty() {
                return d[k];
            }
            // the element `median` takes, by selection rather than a sort
            let mid = ((around.len() - 1) as f64 * 0.5).round() as usize;
            d[k] - *around.select_nth_unstable_by(mid, |a, b| a.total_cmp(b)).1
        })
        .collect()
}

/// The least-squares line through `x` (sample `first + i` at `x[i]`): its value at sample
/// position `at`, and its slope per sample.
fn line_at(x: &[f64], first: usize, at: f64) -> (f64, f64) {
    let m = x.len() as f64;
    let c = first as f64 + 0.5 * (m - 1.0);
    let mean = x.iter().sum::<f64>() / m;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (i, v) in x.iter().enumerate() {
        let d = first as f64 + i as f64 - c;
        sxy += d * (v - mean);
        sxx += d * d;
    }
    let slope = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    (mean + slope * (at - c), slope)
}

/// `jump` (see the module's doc): stretches over which the length reads shifted by a step no
/// motion makes, from the step to the step back (or the end).
fn jumps(x: &[f64], force: &[f64], fs: f64, taken: &[bool]) -> Vec<(usize, usize, &'static str, String)> {
    let n = x.len();
    let w = slope_window(fs);
    if n < 20 * w {
        return Vec::new();
    }
    let excess = step_excess(x, w);
    let mut mags: Vec<f64> = excess.iter().map(|e| e.abs()).collect();
    mags.sort_by(|a, b| a.total_cmp(b));
    let spread = 1.4826 * percentile(&mags, 0.5);
    let q999 = percentile(&mags, 0.999);
    let need = (8.0 * spread).max(4.0 * q999);
    if !(need > 0.0) {
        return Vec::new();
    }
    // a step of one or two samples (its neighbouring excess added: a sensor that settles over
    // two samples), whose two sides stay apart for w samples (a spike comes back)
    let mut steps: Vec<(usize, f64, usize)> = Vec::new();
    let mut k = 0;
    while k < excess.len() {
        if excess[k].abs() <= need {
            k += 1;
            continue;
        }
        let two = k + 1 < excess.len() && excess[k + 1].signum() == excess[k].signum() && excess[k + 1].abs() > 0.25 * excess[k].abs();
        let size = excess[k] + if two { excess[k + 1] } else { 0.0 };
        let end = k + if two { 2 } else { 1 };
        let (b0, a0) = (k.saturating_sub(w), (end + w + 1).min(n));
        // each side's straight line carried to the step: a step against a fast stroke leaves
        // them apart by the step, not the stroke, and a kink (a reading running into its range
        // limit) leaves them together
        // (apart by more than the two slopes differ per sample: where the step falls within
        // its sample is not known)
        let at = 0.5 * (k + end) as f64;
        let ((right, sr), (left, sl)) = (line_at(&x[end..a0], end, at), line_at(&x[b0..=k], b0, at));
        let apart = right - left;
        let kink = (sr - sl).abs();
        // a step at the edge of a stretch flagged already (a frozen reading let go) is that one's
        let flagged_near = taken[b0..a0].contains(&true);
        if !flagged_near && apart.abs() >= 0.5 * size.abs() + kink && apart.signum() == size.signum() {
            steps.push((end, size, end - k));
        }
        k = end;
    }
    // the bands of a still and a saturated reading (as for `inconsistent` and `saturated`), and
    // the 50 ms window
    let Bands { still: still_band, saturation: sat_band, top, bottom, .. } = Bands::of(x);
    let w50 = ((0.05 * fs).round() as usize).max(11);
    let f_range = robust_range(force);
    let mut out = Vec::new();
    let mut i = 0;
    while i < steps.len() {
        let (s, size, width) = steps[i];
        // a reading held still for two windows or more before the step while the damper
        // works (the force moving by a tenth of its robust range: a rig at rest holds still
        // too) is a frozen sensor let go: the held stretch is the broken one, not what follows
        let held = (0..s).rev().take_while(|&k| (x[k] - x[s - 1]).abs() <= still_band).count();
        let works = || {
            let (lo, hi) = range_of(&force[s - held..s]);
            hi - lo > 0.1 * f_range
        };
        let held_flagged = taken[s - held..s].iter().filter(|t| **t).count() * 2 >= held;
        if held >= 2 * w50 && held_flagged {
            // the release of a held reading flagged already (stuck, frozen): that stretch's
            i += 1;
            continue;
        }
        if held >= 2 * w50 && works() {
            out.push((
                s - held,
                s,
                "inconsistent",
                format!(
                    "the length held within {still_band:.3e} (its noise band) for {held} samples, then stepped by {size:+.3e} within {width} sample(s) to where the motion had gone: a frozen reading let go"
                ),
            ));
            i += 1;
            continue;
        }
        // shifted until a step back of at least a quarter of the size (a held reading returns
        // to where the signal has gone meanwhile), or to the end
        let back =
            steps[i + 1..].iter().position(|&(_, z, _)| z.signum() != size.signum() && z.abs() >= 0.25 * size.abs()).map(|j| i + 1 + j);
        let e = back.map_or(n, |j| steps[j].0);
        let already = taken[s..e].iter().filter(|t| **t).count();
        if already * 2 < e - s {
            let until = if back.is_some() { "until it stepped back" } else { "to the end of the record" };
            // held at an extreme of its range meanwhile: a reading cut off by its range limit
            let mut held: Vec<f64> = x[s..e].to_vec();
            held.sort_by(|a, b| a.total_cmp(b));
            let (h5, h95) = (percentile(&held, 0.05), percentile(&held, 0.95));
            let at_extreme = h95 - h5 <= sat_band && (h5 >= top - sat_band || h95 <= bottom + sat_band);
            out.push((
                s,
                e,
                if at_extreme { "saturated" } else { "jump" },
                format!(
                    "the length stepped by {size:+.3e} within {width} sample(s), {:.0}× the largest step (less the local slope) of 999 in 1000 samples ({q999:.3e}) and {:.0} robust spreads; it read shifted {until}{}",
                    size.abs() / q999.max(f64::MIN_POSITIVE),
                    size.abs() / spread.max(f64::MIN_POSITIVE),
                    if at_extreme { format!(", held within {sat_band:.3e} of the {} of its range", if h5 >= top - sat_band { "top" } else { "bottom" }) } else { String::new() }
                ),
            ));
        }
        i = back.map_or(steps.len(), |j| j + 1);
    }
    out
}

/// `keep` with every left-out sample's `grow` neighbours on each side left out too.
fn dilate_exclusions(keep: &[bool], grow: usize) -> Vec<bool> {
    let n = keep.len();
    let mut out = keep.to_vec();
    // distance to the last left-out sample before, then after
    let mut last: Option<usize> = None;
    for k in 0..n {
        if !keep[k] {
            last = Some(k);
        } else if last.is_some_and(|l| k - l <= grow) {
            out[k] = false;
        }
    }
    let mut next: Option<usize> = None;
    for k in (0..n).rev() {
        if !keep[k] {
            next = Some(k);
        } else if next.is_some_and(|x| x - k <= grow) {
            out[k] = false;
        }
    }
    out
}

/// Screens `r`; `margin` samples on each side of a flag are left out too (the half-width of
/// the differentiation window: v and a there are made from flagged samples), and `memory`
/// samples more after a flag in an input column (the length, the time, an extra column): a
/// lagged or delayed input carries the flagged values on for as long as it remembers.
pub fn screen(r: &Record, margin: usize, memory: usize) -> Quality {
    let n = r.len();
    // Flags are reported in the record's own time stamps (the uniform base shifts after a gap).
    let mut s = Screen {
        t: &r.raw_t,
        flags: Vec::new(),
        bad: vec![false; n],
        bad_input: vec![false; n],
        bad_nk: vec![false; n],
        bad_input_nk: vec![false; n],
        force_column: &r.force_column,
    };
    // time stamps as read
    let dt: Vec<f64> = r.raw_t.windows(2).map(|w| w[1] - w[0]).collect();
    let pos: Vec<f64> = dt.iter().copied().filter(|d| *d > 0.0).collect();
    let step = if pos.is_empty() { 0.0 } else { median(pos) };
    let at = |pred: &dyn Fn(f64) -> bool| -> Vec<bool> {
        let mut m = vec![false; n];
        for (k, d) in dt.iter().enumerate() {
            if pred(*d) {
                m[k] = true;
                m[k + 1] = true;
            }
        }
        m
    };
    // Stamps coarser than the sampling repeat by rounding, not by fault (see `coarse_clock`);
    // a gap is then a step beyond one quantum plus the sampling's own advance.
    let coarse = coarse_clock(&r.raw_t).is_some();
    let gap_at = if coarse { step + 1.5 * mean_step(&r.raw_t) } else { 1.5 * step };
    s.flag("duplicate_time", &r.time_column, &at(&|d| !coarse && d == 0.0));
    s.flag("non_monotonic_time", &r.time_column, &at(&|d| d < 0.0));
    s.flag("gap", &r.time_column, &at(&|d| step > 0.0 && d > gap_at));
    for (column, rows) in &r.missing {
        let mut m = vec![false; n];
        rows.iter().for_each(|&k| m[k] = true);
        s.flag("gap", column, &m);
    }
    s.flag("clipped", &r.force_column, &clipped(&r.f));
    s.flag("clipped", &r.length_column, &clipped(&r.l));
    s.flag("stuck", &r.length_column, &stuck(&r.l, &r.f, r.fs));
    // a held level is a range limit's only in the length, which the rig imposes: a valve may
    // hold the force (the default rig's digressive valve keeps it within its still band for
    // 67–96 samples at its peaks)
    for (x, other, column, levels) in [(&r.l, &r.f, &r.length_column, true), (&r.f, &r.l, &r.force_column, false)] {
        for (a, b, evidence) in saturated(x, other, &s.bad.clone(), levels) {
            s.flag_run("saturated", column, a, b, Some(evidence), false);
        }
    }
    // a force that parts from the motion while held at an extreme of its range is a sensor at
    // its range limit, whichever rule saw it part
    let fbands = Bands::of(&r.f);
    let force_kind = |a: usize, b: usize, evidence: String| match held_at_extreme(&r.f, a, b, &fbands) {
        Some(note) => ("saturated", format!("{evidence}; {note}")),
        None => ("inconsistent", evidence),
    };
    for (a, b, which, evidence) in inconsistent(&r.l, &r.f, r.fs, &s.bad.clone()) {
        if which == "length" {
            s.flag_run("inconsistent", &r.length_column, a, b, Some(evidence), true);
        } else {
            let (kind, evidence) = force_kind(a, b, evidence);
            s.flag_run(kind, &r.force_column, a, b, Some(evidence), true);
        }
    }
    for (a, b, evidence) in offset_jumps(r, &s.bad.clone()) {
        let (kind, evidence) = force_kind(a, b, evidence);
        s.flag_run(kind, &r.force_column, a, b, Some(evidence), true);
    }
    for (a, b, evidence) in quiet(&r.f, &r.l, r.fs, &s.bad.clone()) {
        let (kind, evidence) = force_kind(a, b, evidence);
        s.flag_run(kind, &r.force_column, a, b, Some(evidence), false);
    }
    for (a, b, kind, evidence) in jumps(&r.l, &r.f, r.fs, &s.bad.clone()) {
        s.flag_run(kind, &r.length_column, a, b, Some(evidence), false);
    }
    let taken = s.bad.clone();
    let spikes = |x: &[f64]| -> Vec<bool> { outliers(x).iter().zip(&taken).map(|(o, t)| *o && !t).collect() };
    let (of, ol) = (spikes(&r.f), spikes(&r.l));
    s.flag("outlier", &r.force_column, &of);
    s.flag("outlier", &r.length_column, &ol);
    s.flags.sort_by(|a, b| a.t_start.total_cmp(&b.t_start));
    let mask = |bad: &[bool], bad_input: &[bool]| {
        let mut keep = vec![true; n];
        for (k, b) in bad.iter().enumerate() {
            if *b {
                let after = if bad_input[k] { memory } else { 0 };
                let (lo, hi) = (k.saturating_sub(margin), (k + margin + after + 1).min(n));
                keep[lo..hi].iter_mut().for_each(|x| *x = false);
            }
        }
        keep
    };
    let keep = mask(&s.bad, &s.bad_input);
    let keep_measured = mask(&s.bad_nk, &s.bad_input_nk);
    let excluded = keep.iter().filter(|k| !**k).count();
    Quality { flags: s.flags, excluded, margin_samples: margin, keep, keep_measured }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(n: usize) -> Record {
        let fs = 1000.0;
        let t: Vec<f64> = (0..n).map(|k| k as f64 / fs).collect();
        // a quantized (1 µm, 0.1 N) damper-like record with some noise
        let mut seed = 7u64;
        let mut noise = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let l: Vec<f64> =
            t.iter().map(|t| ((0.01 * (2.0 * std::f64::consts::PI * 1.3 * t).sin() + 2e-6 * noise()) * 1e6).round() / 1e6).collect();
        let f: Vec<f64> = t
            .iter()
            .map(|t| {
                let v = 0.01 * 2.0 * std::f64::consts::PI * 1.3 * (2.0 * std::f64::consts::PI * 1.3 * t).cos();
                ((1500.0 * v + 300.0 * v.signum() * v.abs().sqrt() + 2.0 * noise()) * 10.0).round() / 10.0
            })
            .collect();
        Record::uniform("test.csv", t, l, f, fs, vec![], vec![])
    }

    #[test]
    fn a_wider_window_leaves_out_more_around_a_flag() {
        let keep: Vec<bool> = (0..20).map(|k| !(k == 5 || k == 12)).collect();
        let d = dilate_exclusions(&keep, 2);
        let out: Vec<usize> = (0..20).filter(|&k| !d[k]).collect();
        assert_eq!(out, vec![3, 4, 5, 6, 7, 10, 11, 12, 13, 14]);
    }

    #[test]
    fn a_clock_coarser_than_the_sampling_is_no_fault() {
        // a 1 kHz record stamped by a 2 ms clock: every other stamp repeats the one before
        let mut r = record(8000);
        r.raw_t = (0..8000).map(|k| (k / 2) as f64 * 0.002).collect();
        let q = screen(&r, 7, 0);
        assert!(q.flags.is_empty(), "{:?}", q.flags);
        let (quantum, repeats) = coarse_clock(&r.raw_t).unwrap();
        assert!((quantum - 0.002).abs() < 1e-12 && repeats == 4000, "{quantum} {repeats}");
        // a lost stretch is still a gap on that clock, a backward stamp still a fault
        r.raw_t[6000..].iter_mut().for_each(|t| *t += 0.01);
        r.raw_t.swap(3000, 3002);
        let kinds: Vec<&str> = screen(&r, 7, 0).flags.iter().map(|f| f.kind).collect();
        assert!(kinds.contains(&"gap") && kinds.contains(&"non_monotonic_time") && !kinds.contains(&"duplicate_time"), "{kinds:?}");
        // a resolved clock is not coarse: one repeated stamp in it stays a fault
        let mut r = record(8000);
        r.raw_t[4000] = r.raw_t[3999];
        assert!(coarse_clock(&r.raw_t).is_none());
    }

    #[test]
    fn a_clean_record_has_no_flags() {
        let q = screen(&record(8000), 7, 0);
        assert!(q.flags.is_empty(), "{:?}", q.flags);
        assert_eq!(q.excluded, 0);
    }

    #[test]
    fn each_fault_is_found_where_it_was_put() {
        type Inject = Box<dyn Fn(&mut Record)>;
        let cases: Vec<(&str, &str, Inject)> = vec![
            (
                "clipped",
                "force_N",
                Box::new(|r: &mut Record| {
                    let top = r.f.iter().cloned().fold(f64::MIN, f64::max) * 0.8;
                    r.f.iter_mut().for_each(|x| *x = x.min(top));
                }),
            ),
            (
                "stuck",
                "length_m",
                Box::new(|r: &mut Record| {
                    let v = r.l[3000];
                    r.l[3000..3400].iter_mut().for_each(|x| *x = v);
                }),
            ),
            ("gap", "time_s", Box::new(|r: &mut Record| r.raw_t[4000..].iter_mut().for_each(|t| *t += 0.05))),
            ("duplicate_time", "time_s", Box::new(|r: &mut Record| r.raw_t[4000] = r.raw_t[3999])),
            ("non_monotonic_time", "time_s", Box::new(|r: &mut Record| r.raw_t.swap(4000, 4001))),
            ("outlier", "force_N", Box::new(|r: &mut Record| r.f[5000] += 800.0)),
            ("outlier", "length_m", Box::new(|r: &mut Record| r.l[5000] += 0.004)),
            ("gap", "force_N", Box::new(|r: &mut Record| r.missing.push(("force_N".into(), vec![4500, 4501])))),
        ];
        for (kind, column, inject) in cases {
            let mut r = record(8000);
            inject(&mut r);
            let q = screen(&r, 7, 0);
            assert!(q.flags.iter().any(|f| f.kind == kind && f.column == column), "{kind}: {:?}", q.flags);
            assert!(q.excluded > 0 && q.excluded < r.len() / 2, "{kind}: {} excluded", q.excluded);
            // nothing else is flagged (a swap also makes a step twice as long: a gap)
            let others: Vec<_> = q.flags.iter().filter(|f| f.kind != kind && !(kind.ends_with("_time") && f.kind == "gap")).collect();
            assert!(others.is_empty(), "{kind}: {others:?}");
            assert!(!q.clone().keep_all().keep.contains(&false));
        }
    }
}
