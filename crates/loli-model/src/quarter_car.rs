//! The quarter car of the seed (eqs. 2–5) with a LOLI damper F_d(l̇, l̈, …).
//!
//! z0 road, z1 unsprung mass m1, z2 sprung mass m2, positive up, measured from static
//! equilibrium; l = z2 − z1. The damper force depends on the relative acceleration, so l̈ solves
//! R(x) = x + μ·(F_d(l̇, x) − F_d,0 + k2·l) − k1·(z1 − z0)/m1 = 0, μ = 1/m1 + 1/m2,
//! by Newton with R'(x) = 1 + μ·∂F_d/∂a, at every Runge–Kutta stage. F_d,0 = F_d at rest (gas
//! preload) belongs to the static balance, as gravity does.
//!
//! The state carries the road work W = ∫ k1(z0 − z1)·ż0 dt and the damper energy
//! E = ∫ F_d·l̇ dt, so that W = ΔE_stored + E − F_d,0·Δl holds as a check.

use crate::features::{Base, Feature, FeatureState, Raw, Transform};
use crate::line::Line;
use crate::model::MAX_INPUTS;
use crate::newton::{self, Convergence, NewtonError};
use crate::params::Damper;
use crate::ride::{self, Modal, RideFigures, RidePoint, RideState};
use crate::wellposed::{self, Budget, Certificate, SolveCertifier};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use std::sync::{Arc, Mutex};
use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum QcError {
    #[error("invalid parameter {name} = {value}: {expected}")]
    Parameter { name: &'static str, value: f64, expected: &'static str },
    #[error("the implicit acceleration equation is ill-posed for m1 = {m1} kg, m2 = {m2} kg: 1 + μ·∂F/∂a falls to {margin:.4} at {at} (it must stay > {min}); use a heavier wheel or a damper model with a smaller ∂F/∂a")]
    IllPosed { m1: f64, m2: f64, margin: f64, at: String, min: f64 },
    #[error("the implicit acceleration equation cannot be proven well-posed for m1 = {m1} kg, m2 = {m2} kg: the certified lower bound of 1 + μ·∂F/∂a over the model's box is {bound:.4} after {boxes} boxes (it must be > {min}; the smallest margin found is {worst:.4} at {at})")]
    Unproven { m1: f64, m2: f64, bound: f64, worst: f64, at: String, boxes: usize, min: f64 },
    #[error("at t = {t} s the implicit acceleration cannot be proven unique for m1 = {m1} kg, m2 = {m2} kg at the damper's inputs: the certified lower bound of 1 + μ·∂F/∂a over the acceleration's range is {bound:.4} (the smallest value found {margin:.4} at {at})")]
    NotProvenHere { t: f64, m1: f64, m2: f64, bound: f64, margin: f64, at: String },
    #[error("at t = {t} s the acceleration equation has lost its unique root: ∂R/∂l̈ = 1 + μ·∂F/∂a = {margin:.4} ≤ 0 at the solution")]
    NotUnique { t: f64, margin: f64 },
    #[error("at t = {t} s (l = {l:e} m, l̇ = {l_dot:e} m/s, z1 − z0 = {tyre:e} m): {source}")]
    Newton { t: f64, l: f64, l_dot: f64, tyre: f64, source: NewtonError },
    #[error("the state became non-finite at t = {t} s")]
    NonFinite { t: f64 },
    #[error("doStep from t = {t} s over {h} s needs {stages:.3e} stage evaluations, more than the budget max_stages = {budget}: take a shorter communication step, a larger internal_step or a larger max_stages")]
    Budget { t: f64, h: f64, stages: f64, budget: u64 },
    #[error("doStep from t = {t} s over {h} s spent its budget of max_stages = {budget} stage evaluations by t = {reached} s: take a shorter communication step or a larger max_stages (the step is discarded, the state kept at t = {t} s)")]
    BudgetSpent { t: f64, h: f64, reached: f64, budget: u64 },
    #[error("the adaptive step fell to {step:e} s at t = {t} s without meeting the tolerance")]
    StepTooSmall { t: f64, step: f64 },
    #[error("the integration ran away in the doStep from t = {t} s: the stored energy reached {stored:.3e} J, beyond twice the {bound:.3e} J that the road work and the damper allow (tighten rtol or atol)")]
    Diverged { t: f64, stored: f64, bound: f64 },
    #[error("internal_step = {h} s is beyond the fixed RK4 stability limit {limit:.4e} s of the linearized quarter car (damper slopes ∂F/∂v = {c:.1} N·s/m, ∂F/∂a = {md:.2} kg); use a step below the limit or integrator = 0 (adaptive)")]
    Unstable { h: f64, limit: f64, c: f64, md: f64 },
}

/// Road models, selected by the integer parameter `road`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum RoadKind {
    External,
    Harmonic,
    Iso8608,
    Bump,
}

impl RoadKind {
    pub fn from_code(c: i32) -> Option<RoadKind> {
        match c {
            0 => Some(RoadKind::External),
            1 => Some(RoadKind::Harmonic),
            2 => Some(RoadKind::Iso8608),
            3 => Some(RoadKind::Bump),
            _ => None,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QcParams {
    pub m1: f64,
    pub m2: f64,
    pub k1: f64,
    pub k2: f64,
    pub road: RoadKind,
    pub road_frequency: f64,
    pub road_amplitude: f64,
    /// ISO 8608 class 1 = A … 8 = H
    pub road_class: i32,
    pub vehicle_speed: f64,
    pub road_seed: i32,
    pub bump_length: f64,
    pub bump_start: f64,
    pub internal_step: f64,
    /// damper length at static equilibrium, in the coordinates of the training data
    pub damper_length_offset: f64,
    pub integrator: Integrator,
    /// relative and absolute tolerance of the adaptive integrator's local error
    pub rtol: f64,
    pub atol: f64,
    /// stage evaluations one `advance` may spend
    pub max_stages: u64,
    /// the ride figures count from this time on (the transient before it is left out) [s]
    pub metrics_start: f64,
}

impl Default for QcParams {
    fn default() -> Self {
        QcParams {
            m1: 40.0,
            m2: 300.0,
            k1: 200e3,
            k2: 20e3,
            road: RoadKind::Harmonic,
            road_frequency: 2.0,
            road_amplitude: 0.005,
            road_class: 3,
            vehicle_speed: 20.0,
            road_seed: 1,
            bump_length: 0.5,
            bump_start: 0.5,
            internal_step: 1e-4,
            damper_length_offset: 0.0,
            integrator: Integrator::Adaptive,
            rtol: 1e-6,
            atol: 1e-9,
            max_stages: 10_000_000,
            metrics_start: 0.0,
        }
    }
}

/// SplitMix64 (Steele, Lea, Flood 2014): the road phases need a seeded, portable sequence, not
/// a cryptographic one, and this keeps the model free of a random-number crate.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1), 53 bits.
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

/// Built-in road profiles as analytic functions of time (z0, ż0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Road {
    kind: RoadKind,
    sines: Vec<(f64, f64, f64)>,
    bump: (f64, f64, f64),
}

impl Road {
    pub fn new(p: &QcParams) -> Road {
        let mut sines = Vec::new();
        match p.road {
            RoadKind::Harmonic => sines.push((p.road_amplitude, 2.0 * PI * p.road_frequency, 0.0)),
            RoadKind::Iso8608 => {
                // Gd(n) = Gd(n0)·(n/n0)^−2, n0 = 0.1 cycle/m, Gd(n0) = 16e-6·4^(class−1) m³;
                // 0.011–2.83 cycle/m in log-spaced bands, random phases from the seed.
                let gd0 = 16e-6 * 4f64.powi(p.road_class - 1);
                let mut rng = SplitMix64(p.road_seed as u64);
                let (n_lo, n_hi, bands) = (0.011f64, 2.83f64, 200);
                for i in 0..bands {
                    let a = n_lo * (n_hi / n_lo).powf(i as f64 / bands as f64);
                    let b = n_lo * (n_hi / n_lo).powf((i + 1) as f64 / bands as f64);
                    let n = (a * b).sqrt();
                    let gd = gd0 * (n / 0.1).powi(-2);
                    let amp = (2.0 * gd * (b - a)).sqrt();
                    sines.push((amp, 2.0 * PI * n * p.vehicle_speed, rng.unit() * 2.0 * PI));
                }
            }
            _ => {}
        }
        let dur = p.bump_length / p.vehicle_speed;
        Road { kind: p.road, sines, bump: (p.road_amplitude, p.bump_start, dur) }
    }

    /// z0, ż0 at time t (external: zero; the caller supplies it).
    pub fn eval(&self, t: f64) -> (f64, f64) {
        match self.kind {
            RoadKind::External => (0.0, 0.0),
            RoadKind::Harmonic | RoadKind::Iso8608 => {
                let mut z = 0.0;
                let mut dz = 0.0;
                for &(a, w, ph) in &self.sines {
                    let (s, c) = (w * t + ph).sin_cos();
                    z += a * s;
                    dz += a * w * c;
                }
                if self.kind == RoadKind::Iso8608 {
                    // Remove the offset at t = 0 so the car starts at rest on the profile.
                    let z00: f64 = self.sines.iter().map(|&(a, _, ph)| a * ph.sin()).sum();
                    z -= z00;
                }
                (z, dz)
            }
            RoadKind::Bump => {
                let (h, t0, d) = self.bump;
                if t < t0 || t > t0 + d {
                    (0.0, 0.0)
                } else {
                    let w = 2.0 * PI / d;
                    (0.5 * h * (1.0 - (w * (t - t0)).cos()), 0.5 * h * w * (w * (t - t0)).sin())
                }
            }
        }
    }
}

/// Indices into the state vector.
pub const Z1: usize = 0;
pub const V1: usize = 1;
pub const Z2: usize = 2;
pub const V2: usize = 3;
pub const WROAD: usize = 4;
pub const EDAMP: usize = 5;

/// Everything that changes during a run: save it, restore it, continue bit-identically.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QcState {
    pub t: f64,
    pub y: [f64; 6],
    pub features: FeatureState,
    pub x_prev: f64,
    /// smallest 1 + μ·∂F/∂a seen (f64::MAX before the first step: JSON has no infinity)
    pub min_margin: f64,
    pub last_iterations: usize,
    pub total_iterations: u64,
    pub total_solves: u64,
    pub max_iterations: usize,
    /// external inputs: road z0, control u, temperature T
    pub z0_ext: f64,
    pub ext: [f64; 2],
    /// the adaptive integrator's next step
    #[serde(default)]
    pub h_next: f64,
    /// internal steps taken
    #[serde(default)]
    pub total_steps: u64,
    /// steepest ∂F/∂l̇ met so far (fixed mode checks its stability limit against it)
    #[serde(default)]
    pub max_df_dv: f64,
    /// d l̈/dt over the last step: Newton's predictor
    #[serde(default)]
    pub x_rate: f64,
    /// the last adaptive step's final stage, which is the next step's first ("first same as
    /// last") while nothing but the integrator changes the state
    #[serde(default)]
    pub fsal: Option<Fsal>,
    /// the W_k filter's states and the ride figures accumulated so far
    #[serde(default)]
    pub ride: RideState,
}

/// A stage kept for the next step: its derivatives and its acceleration solution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fsal {
    k: [f64; 6],
    sol: AccSolution,
}

/// A trial step: the new state, its error estimate (relative to the tolerance; 0 for a fixed
/// step) and the four stage solutions.
struct Trial {
    h: f64,
    yn: [f64; 6],
    err: f64,
    stages: [AccSolution; 7],
    /// stages used
    n: usize,
    /// the last stage's derivatives (at t + h, the new state, for DOPRI5)
    k_last: [f64; 6],
    /// the body acceleration at the step's start (the first stage's)
    u_first: f64,
    /// the first stage came from the previous step
    reused: bool,
}

/// A Butcher tableau: nodes, the stage matrix by rows, weights, error weights (empty: none).
#[derive(Clone, Copy)]
struct Tableau {
    c: &'static [f64],
    a: &'static [&'static [f64]],
    b: &'static [f64],
    e: &'static [f64],
}

const RK4: Tableau = Tableau { c: &RK4_C, a: &RK4_A, b: &RK4_B, e: &[] };
const DOPRI5: Tableau = Tableau { c: &DP_C, a: &DP_A, b: &DP_B, e: &DP_E };

/// Classical RK4.
const RK4_C: [f64; 4] = [0.0, 0.5, 0.5, 1.0];
const RK4_A: [&[f64]; 4] = [&[], &[0.5], &[0.0, 0.5], &[0.0, 0.0, 1.0]];
const RK4_B: [f64; 4] = [1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0];

/// Dormand–Prince 5(4) (Hairer, Nørsett, Wanner, Solving ODEs I, Table 5.2): the fifth-order
/// solution, and E = b − b̂ for the error estimate.
const DP_C: [f64; 7] = [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0];
const DP_A: [&[f64]; 7] = [
    &[],
    &[1.0 / 5.0],
    &[3.0 / 40.0, 9.0 / 40.0],
    &[44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0],
    &[19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0],
    &[9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0],
    &[35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0],
];
const DP_B: [f64; 7] = [35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0, 0.0];
const DP_E: [f64; 7] = [71.0 / 57600.0, 0.0, -71.0 / 16695.0, 71.0 / 1920.0, -17253.0 / 339200.0, 22.0 / 525.0, -1.0 / 40.0];

/// Values at the current time (after solving the acceleration there).
#[derive(Debug, Clone, Copy, Default)]
pub struct QcOutputs {
    pub z0: f64,
    pub z1: f64,
    pub z2: f64,
    pub z1_dot: f64,
    pub z2_dot: f64,
    pub z1_ddot: f64,
    pub z2_ddot: f64,
    pub l: f64,
    pub l_dot: f64,
    pub l_ddot: f64,
    pub f_d: f64,
    pub f_tyre: f64,
    /// the road's power on the tyre, der(W_road)
    pub p_road: f64,
    pub margin: f64,
}

#[derive(Debug, Clone)]
pub struct QuarterCar {
    pub p: QcParams,
    pub damper: Damper,
    road: Road,
    a_index: Option<usize>,
    v_index: Option<usize>,
    /// the acceleration's input, when no other input depends on l̈: Newton then iterates on
    /// the model's line along it ([`Line`])
    line_input: Option<usize>,
    /// the inputs a step holds at every stage (lags, external inputs): the line keeps their
    /// share of its sums from stage to stage
    held_inputs: u32,
    /// the feature states hold nothing a step changes besides (t, y): FSAL is exact
    fsal_ok: bool,
    f_d0: f64,
    certificate: Option<Certificate>,
    /// the guarantee at every solve, when the box proof does not hold (see [`Guarantee`]);
    /// its cache of proven cells is shared by clones (it depends on the model and masses only)
    per_solve: Option<SharedCertifier>,
    /// the ISO 2631-1 W_k weighting in modal form (the comfort figure's filter)
    modal: Modal,
    pub conv: Convergence,
    pub state: QcState,
}

/// The relative acceleration solved at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct AccSolution {
    /// l̈ [m/s²]
    pub l_ddot: f64,
    /// damper force there [N]
    pub f_d: f64,
    /// ∂F/∂l̇ there [N·s/m], for the fixed integrator's stability limit (0 under the adaptive one)
    pub df_dv: f64,
    /// ∂R/∂l̈ = 1 + μ·∂F/∂a there: the well-posedness margin met
    pub margin: f64,
    pub iterations: usize,
}

/// The damper force and its slopes at one point.
#[derive(Debug, Clone, Copy)]
struct DamperEval {
    f: f64,
    df_dv: f64,
    df_da: f64,
}

/// How the quarter car integrates between communication points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Integrator {
    /// Dormand–Prince 5(4) with error control (`rtol`, `atol`); `internal_step` is the first try.
    Adaptive,
    /// Classical RK4 with the fixed step `internal_step`, refused beyond its stability limit.
    FixedRk4,
}

/// Refuse below this well-posedness margin.
pub const MIN_MARGIN: f64 = 0.02;
/// Boxes the branch and bound of the well-posedness proof may examine.
pub const CERTIFY_BUDGET: usize = 200_000;
/// Work (pairs of local models weighed) the box proof of a model with memory inputs may spend
/// at initialization before the guarantee moves to every solve (about 0.2 s).
pub const MEMORY_BOX_WORK: f64 = 5e6;

/// Whether a damper has derived or memory inputs (lags, delays, Dahl or heat states, `vsign`):
/// the product box of its inputs then holds combinations no trajectory reaches.
pub fn has_memory_inputs(features: &[Feature]) -> bool {
    features.iter().any(|f| f.transform != Transform::Raw || !matches!(f.base, Base::V | Base::A | Base::L | Base::External(_)))
}

/// What the box proof at initialization may spend on a damper with these inputs.
pub fn box_budget(features: &[Feature]) -> Budget {
    let work = if has_memory_inputs(features) { MEMORY_BOX_WORK } else { f64::INFINITY };
    Budget { boxes: CERTIFY_BUDGET, work }
}

/// The per-solve certificate's cache, shared by clones of one quarter car.
type SharedCertifier = Arc<Mutex<SolveCertifier>>;

thread_local! {
    /// The line a solve iterates on, reused from solve to solve.
    static LINE: std::cell::RefCell<Line> = std::cell::RefCell::new(Line::default());
}

/// The well-posedness guarantee that holds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Guarantee {
    /// F does not depend on l̈: nothing to solve
    Explicit,
    /// 1 + μ·∂F/∂a > MIN_MARGIN proven over the model's whole box at initialization
    Box,
    /// the model has memory inputs (lags, delays, Dahl or heat states): the product box of its
    /// inputs holds combinations no trajectory reaches (v now against v 20 ms ago), where the
    /// margin may fall; so at every solve the margin is proven over the whole acceleration
    /// range at the inputs the solve has (on the solve's own line, see [`SolveCertifier`]), and a solve
    /// where it cannot be is refused with its point
    PerSolve(wellposed::SolveStats),
}

/// Box proofs made in this process, by (damper fingerprint, implicit input, μ bits): the proof
/// is a function of those alone, so a restored state, a reset or another instance of the same
/// damper and masses takes it as made (it cost a deserialize about 15 ms). The oldest goes
/// beyond `BOX_PROOFS_KEPT`.
type ProofKey = (u64, usize, u64);
static BOX_PROOFS: Mutex<Vec<(ProofKey, Certificate)>> = Mutex::new(Vec::new());
const BOX_PROOFS_KEPT: usize = 64;

fn box_proof(fingerprint: u64, ia: usize, mu: f64, prove: impl FnOnce() -> Certificate) -> Certificate {
    let key = (fingerprint, ia, mu.to_bits());
    let hit = BOX_PROOFS.lock().ok().and_then(|c| c.iter().find(|(k, _)| *k == key).map(|(_, c)| c.clone()));
    if let Some(c) = hit {
        return c;
    }
    let c = prove();
    if let Ok(mut cache) = BOX_PROOFS.lock() {
        if cache.len() >= BOX_PROOFS_KEPT {
            cache.remove(0);
        }
        cache.push((key, c.clone()));
    }
    c
}

/// Whether the box proof for this damper, implicit input and μ is already made in this process.
pub fn box_proof_cached(fingerprint: u64, ia: usize, mu: f64) -> bool {
    BOX_PROOFS.lock().is_ok_and(|c| c.iter().any(|(k, _)| *k == (fingerprint, ia, mu.to_bits())))
}

impl QuarterCar {
    pub fn new(p: QcParams, damper: Damper) -> Result<Self, QcError> {
        for (name, value) in [("m1", p.m1), ("m2", p.m2), ("k1", p.k1), ("k2", p.k2), ("internal_step", p.internal_step)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(QcError::Parameter { name, value, expected: "must be a positive number" });
            }
        }
        if p.integrator == Integrator::Adaptive {
            if !(p.rtol.is_finite() && p.rtol > 0.0 && p.rtol < 1.0) {
                return Err(QcError::Parameter { name: "rtol", value: p.rtol, expected: "must be in (0, 1)" });
            }
            // above a millimetre (a millijoule) the error control no longer controls anything
            if !(p.atol.is_finite() && p.atol > 0.0 && p.atol <= 1e-3) {
                return Err(QcError::Parameter { name: "atol", value: p.atol, expected: "must be in (0, 1e-3]" });
            }
        }
        if p.max_stages < 7 {
            return Err(QcError::Parameter { name: "max_stages", value: p.max_stages as f64, expected: "must be at least 7 (one step)" });
        }
        // Only what the chosen road uses is checked.
        if p.road != RoadKind::External && !(p.road_amplitude.is_finite()) {
            return Err(QcError::Parameter { name: "road_amplitude", value: p.road_amplitude, expected: "must be finite" });
        }
        if p.road == RoadKind::Harmonic && !(p.road_frequency.is_finite() && p.road_frequency >= 0.0) {
            return Err(QcError::Parameter { name: "road_frequency", value: p.road_frequency, expected: "must be ≥ 0 Hz" });
        }
        if matches!(p.road, RoadKind::Iso8608 | RoadKind::Bump) && !(p.vehicle_speed.is_finite() && p.vehicle_speed > 0.0) {
            return Err(QcError::Parameter { name: "vehicle_speed", value: p.vehicle_speed, expected: "must be > 0 m/s" });
        }
        if p.road == RoadKind::Iso8608 && !(1..=8).contains(&p.road_class) {
            return Err(QcError::Parameter { name: "road_class", value: p.road_class as f64, expected: "must be 1 (A) … 8 (H)" });
        }
        if p.road == RoadKind::Bump {
            if !(p.bump_length.is_finite() && p.bump_length > 0.0) {
                return Err(QcError::Parameter { name: "bump_length", value: p.bump_length, expected: "must be > 0 m" });
            }
            if !p.bump_start.is_finite() {
                return Err(QcError::Parameter { name: "bump_start", value: p.bump_start, expected: "must be finite" });
            }
        }
        let a_index = damper.features.iter().position(|f| f.base == Base::A && f.transform == Transform::Raw);
        let v_index = damper.features.iter().position(|f| f.base == Base::V && f.transform == Transform::Raw);
        let line_input = a_index.filter(|&ia| damper.features.iter().enumerate().all(|(k, f)| k == ia || f.base != Base::A));
        let fsal_ok = damper.features.iter().all(|f| f.transform == Transform::Raw && !matches!(f.base, Base::Travel | Base::Jerk));
        let held_inputs = damper
            .features
            .iter()
            .enumerate()
            .filter(|(_, f)| match f.transform {
                Transform::Lowpass(_) | Transform::Dahl(_) | Transform::Leak(_) => true,
                Transform::Raw => matches!(f.base, Base::External(_) | Base::Jerk),
                Transform::Delay(_) => false,
            })
            .fold(0u32, |m, (k, _)| m | 1 << k);
        let features = FeatureState::new(&damper.features, damper.fmu_ext.clone());
        let road = Road::new(&p);
        let mut qc = QuarterCar {
            p,
            damper,
            road,
            a_index,
            v_index,
            line_input,
            held_inputs,
            fsal_ok,
            f_d0: 0.0,
            certificate: None,
            per_solve: None,
            modal: Modal::wk(),
            conv: Convergence::default(),
            state: QcState {
                t: 0.0,
                y: [0.0; 6],
                features,
                x_prev: 0.0,
                min_margin: f64::MAX,
                last_iterations: 0,
                total_iterations: 0,
                total_solves: 0,
                max_iterations: 0,
                z0_ext: 0.0,
                ext: [0.0; 2],
                h_next: 0.0,
                total_steps: 0,
                max_df_dv: 0.0,
                x_rate: 0.0,
                fsal: None,
                ride: RideState::default(),
            },
        };
        (qc.certificate, qc.per_solve) = qc.check_well_posed()?;
        qc.f_d0 = qc.damper_force(0.0, 0.0, 0.0, 0.0, 0.0, &qc.state).f;
        if qc.p.integrator == Integrator::FixedRk4 {
            // The steepest damping met at rest and in the proof's worst point: a first estimate
            // that every step then raises to the steepest slope it meets (and checks again).
            let c0 = qc.damper_force(0.0, 0.0, 0.0, 0.0, 0.0, &qc.state).df_dv;
            qc.state.max_df_dv = c0.max(0.0);
            let limit = qc.rk4_stability_limit(qc.state.max_df_dv, qc.min_df_da());
            if qc.p.internal_step > limit {
                return Err(QcError::Unstable { h: qc.p.internal_step, limit, c: qc.state.max_df_dv, md: qc.min_df_da() });
            }
        }
        Ok(qc)
    }

    pub fn mu(&self) -> f64 {
        1.0 / self.p.m1 + 1.0 / self.p.m2
    }

    pub fn f_d0(&self) -> f64 {
        self.f_d0
    }

    /// The certified well-posedness bound over the model's whole box (None when the damper does
    /// not depend on l̈); under [`Guarantee::PerSolve`] the box attempt that did not hold.
    pub fn certificate(&self) -> Option<&Certificate> {
        self.certificate.as_ref()
    }

    /// Which well-posedness guarantee holds for this damper and these masses.
    pub fn guarantee(&self) -> Guarantee {
        match (&self.certificate, &self.per_solve) {
            (None, _) => Guarantee::Explicit,
            (Some(_), None) => Guarantee::Box,
            (Some(_), Some(pc)) => Guarantee::PerSolve(pc.lock().map(|g| g.stats).unwrap_or_default()),
        }
    }

    /// Proves 1 + μ·∂F/∂a > MIN_MARGIN over the damper model's whole box, or refuses; for a
    /// model with memory inputs whose box is beyond the proof, the guarantee moves to every
    /// solve (see [`Guarantee`]).
    fn check_well_posed(&self) -> Result<(Option<Certificate>, Option<SharedCertifier>), QcError> {
        let Some(ia) = self.a_index else { return Ok((None, None)) };
        let m = &self.damper.model;
        let memory = has_memory_inputs(&self.damper.features);
        let c = box_proof(self.damper.file.fingerprint(), ia, self.mu(), || {
            wellposed::certify_within(m, ia, self.mu(), MIN_MARGIN, box_budget(&self.damper.features))
        });
        if c.proven {
            return Ok((Some(c), None));
        }
        if memory {
            // at a solve's own inputs uniqueness itself is proven: 1 + μ·∂F/∂a > 0 over the
            // whole acceleration range
            return Ok((Some(c), Some(Arc::new(Mutex::new(SolveCertifier::new(m, ia, self.mu(), 0.0))))));
        }
        let at = self.describe_point(&c.worst_point);
        let (m1, m2) = (self.p.m1, self.p.m2);
        if c.worst <= MIN_MARGIN {
            return Err(QcError::IllPosed { m1, m2, margin: c.worst, at, min: MIN_MARGIN });
        }
        Err(QcError::Unproven { m1, m2, bound: c.bound, worst: c.worst, at, boxes: c.boxes, min: MIN_MARGIN })
    }

    fn describe_point(&self, x: &[f64]) -> String {
        self.damper.features.iter().zip(x).map(|(f, x)| format!("{f} = {x:.4e} {}", f.unit())).collect::<Vec<_>>().join(", ")
    }

    /// The damper model's inputs for the given kinematics, with the feature states of `st`.
    fn features_at(&self, t: f64, l: f64, l_dot: f64, x: f64, energy: f64, st: &QcState) -> [f64; MAX_INPUTS] {
        let d = self.damper.n_inputs();
        let mut feat = [0.0; MAX_INPUTS];
        let raw = Raw { t, v: l_dot, a: x, l: l + self.p.damper_length_offset, ext: &st.ext };
        st.features.values_with_energy(&raw, energy, &mut feat[..d]);
        feat
    }

    /// F_d and ∂F_d/∂a for the given kinematics, with the feature states of `st`.
    fn damper_force(&self, t: f64, l: f64, l_dot: f64, x: f64, energy: f64, st: &QcState) -> DamperEval {
        let d = self.damper.n_inputs();
        let feat = self.features_at(t, l, l_dot, x, energy, st);
        let mut g = [0.0; MAX_INPUTS];
        let f = self.damper.model.eval_grad(&feat[..d], &mut g[..d]);
        DamperEval { f, df_dv: self.v_index.map_or(0.0, |i| g[i]), df_da: self.a_index.map_or(0.0, |i| g[i]) }
    }

    /// The damper model's inputs at the current state, with the solved acceleration `l_ddot`.
    pub fn model_inputs(&self, l_ddot: f64) -> Vec<f64> {
        let s = &self.state;
        let raw = Raw { t: s.t, v: s.y[V2] - s.y[V1], a: l_ddot, l: s.y[Z2] - s.y[Z1] + self.p.damper_length_offset, ext: &s.ext };
        let mut x = vec![0.0; self.damper.n_inputs()];
        s.features.values_with_energy(&raw, s.y[EDAMP], &mut x);
        x
    }

    fn road_at(&self, t: f64) -> (f64, f64) {
        match self.p.road {
            RoadKind::External => (self.state.z0_ext, 0.0),
            _ => self.road.eval(t),
        }
    }

    /// Solves the implicit acceleration at (t, y), starting Newton from `x0`.
    fn solve_acc(&self, t: f64, y: &[f64; 6], st: &QcState, x0: f64) -> Result<AccSolution, QcError> {
        let (z0, _) = self.road_at(t);
        let l = y[Z2] - y[Z1];
        let l_dot = y[V2] - y[V1];
        let mu = self.mu();
        let tyre = self.p.k1 * (y[Z1] - z0) / self.p.m1;
        let k2l = self.p.k2 * l;
        let energy = y[EDAMP];
        let newton_error = |source| QcError::Newton { t, l, l_dot, tyre: y[Z1] - z0, source };
        let d = self.damper.n_inputs();
        let Some(ia) = self.line_input else {
            let mut res = |x: f64| {
                let e = self.damper_force(t, l, l_dot, x, energy, st);
                (x + mu * (e.f - self.f_d0 + k2l) - tyre, 1.0 + mu * e.df_da)
            };
            let sol = newton::solve(&mut res, x0, &self.conv).map_err(newton_error)?;
            if !(sol.derivative > 0.0) {
                return Err(QcError::NotUnique { t, margin: sol.derivative });
            }
            if self.per_solve.is_some() {
                let feat = self.features_at(t, l, l_dot, sol.x, energy, st);
                let line = Line::new(&self.damper.model, &feat[..d], self.a_index.unwrap_or(0));
                self.check_per_solve(t, &line, &feat[..d])?;
            }
            let e = self.damper_force(t, l, l_dot, sol.x, energy, st);
            return Ok(AccSolution { l_ddot: sol.x, f_d: e.f, df_dv: e.df_dv, margin: sol.derivative, iterations: sol.iterations });
        };
        // Only l̈ moves while Newton iterates: the model along it, summed once per solve (into
        // this thread's buffers, so a solve allocates nothing).
        let feat = self.features_at(t, l, l_dot, x0, energy, st);
        LINE.with_borrow_mut(|line| {
            line.rebuild_held(&self.damper.model, &feat[..d], ia, self.held_inputs);
            // uniqueness first: Newton then runs on an equation proven to have one root (and
            // where it is not, the refusal names the point rather than a Newton failure)
            if self.per_solve.is_some() {
                self.check_per_solve(t, line, &feat[..d])?;
            }
            // Newton's last evaluation is at its answer: kept instead of evaluating again
            let mut last_f = (f64::NAN, f64::NAN);
            let mut res = |x: f64| {
                let (f, df_da) = line.eval_grad(x);
                last_f = (x, f);
                (x + mu * (f - self.f_d0 + k2l) - tyre, 1.0 + mu * df_da)
            };
            let sol = newton::solve(&mut res, x0, &self.conv).map_err(newton_error)?;
            // A unique root needs R' > 0 where Newton stopped: checked at every solve, because
            // outside the certified box (extrapolation) the proof does not reach.
            if !(sol.derivative > 0.0) {
                return Err(QcError::NotUnique { t, margin: sol.derivative });
            }
            let (f_d, df_dv) = if self.p.integrator == Integrator::FixedRk4 {
                // the fixed integrator's step control needs ∂F/∂v, the adaptive one does not
                let e = self.damper_force(t, l, l_dot, sol.x, energy, st);
                (e.f, e.df_dv)
            } else if last_f.0 == sol.x {
                (last_f.1, 0.0)
            } else {
                (line.eval_grad(sol.x).0, 0.0)
            };
            Ok(AccSolution { l_ddot: sol.x, f_d, df_dv, margin: sol.derivative, iterations: sol.iterations })
        })
    }

    /// The per-solve certificate on the line through the solve's inputs `feat`.
    fn check_per_solve(&self, t: f64, line: &Line, feat: &[f64]) -> Result<(), QcError> {
        let Some(pc) = &self.per_solve else { return Ok(()) };
        let refused = |bound: f64, margin: f64, at: String| QcError::NotProvenHere { t, m1: self.p.m1, m2: self.p.m2, bound, margin, at };
        let checked = pc.lock().map_err(|_| refused(f64::NAN, f64::NAN, "a poisoned proof cache".into()))?.check_line(line, feat);
        checked.map_err(|c| refused(c.bound, c.worst, self.describe_point(&c.worst_point)))
    }

    /// State derivatives at (t, y), with the acceleration solution they rest on.
    fn rhs(&self, t: f64, y: &[f64; 6], st: &QcState, x0: f64) -> Result<([f64; 6], AccSolution), QcError> {
        let acc = self.solve_acc(t, y, st, x0)?;
        let (x, f) = (acc.l_ddot, acc.f_d);
        let (z0, dz0) = self.road_at(t);
        let m = self.p.m1 + self.p.m2;
        let tyre_force = self.p.k1 * (z0 - y[Z1]);
        let zs_dd = tyre_force / m;
        let z2_dd = zs_dd + self.p.m1 / m * x;
        let z1_dd = zs_dd - self.p.m2 / m * x;
        let l_dot = y[V2] - y[V1];
        Ok(([y[V1], z1_dd, y[V2], z2_dd, tyre_force * dz0, f * l_dot], acc))
    }

    /// One trial step of length h from the current state; nothing is changed.
    fn trial(&self, h: f64) -> Result<Trial, QcError> {
        let st = &self.state;
        let (t, y) = (st.t, st.y);
        let Tableau { c, a, b, e } = match self.p.integrator {
            Integrator::FixedRk4 => RK4,
            Integrator::Adaptive => DOPRI5,
        };
        let mut k = [[0.0; 6]; 7];
        let mut stages = [AccSolution::default(); 7];
        for s in 0..c.len() {
            let mut ys = y;
            for (r, w) in a[s].iter().enumerate() {
                for i in 0..6 {
                    ys[i] += h * w * k[r][i];
                }
            }
            // Newton starts from l̈ extrapolated along its last rate of change: on long steps
            // that saves an iteration a stage.
            let x0 = st.x_prev + st.x_rate * c[s] * h;
            let (ks, sol) = match (&st.fsal, s) {
                (Some(f), 0) if !e.is_empty() => (f.k, f.sol),
                _ => self.rhs(t + c[s] * h, &ys, st, x0)?,
            };
            k[s] = ks;
            stages[s] = sol;
        }
        let mut yn = y;
        for (r, w) in b.iter().enumerate() {
            for i in 0..6 {
                yn[i] += h * w * k[r][i];
            }
        }
        // Error-controlled: the embedded pair's difference against atol + rtol·|y|.
        let mut err: f64 = 0.0;
        if !e.is_empty() {
            for i in 0..6 {
                let d: f64 = e.iter().enumerate().map(|(r, w)| w * k[r][i]).sum::<f64>() * h;
                let sc = self.p.atol + self.p.rtol * y[i].abs().max(yn[i].abs());
                err = err.max((d / sc).abs());
            }
        }
        if yn.iter().any(|v| !v.is_finite()) || !err.is_finite() {
            return Err(QcError::NonFinite { t: t + h });
        }
        let reused = st.fsal.is_some() && !e.is_empty();
        Ok(Trial { h, yn, err, stages, n: c.len(), k_last: k[c.len() - 1], u_first: k[0][V2], reused })
    }

    /// The ride figures' inputs at (t, y) with body acceleration `body_acc`.
    fn ride_point(&self, t: f64, y: &[f64; 6], body_acc: f64) -> RidePoint {
        let z0 = match self.p.road {
            RoadKind::External => self.state.z0_ext,
            _ => self.road.eval(t).0,
        };
        let static_load = (self.p.m1 + self.p.m2) * ride::G;
        RidePoint { t, body_acc, tyre: self.p.k1 * (z0 - y[Z1]) / static_load, travel: y[Z2] - y[Z1], energy: y[EDAMP] }
    }

    /// The ride figures over the window so far.
    pub fn ride(&self) -> RideFigures {
        self.state.ride.figures()
    }

    /// Moves the ride figures to the end of an accepted step, from its start if they have none.
    fn ride_step(&mut self, start: Option<RidePoint>, end: RidePoint) {
        let (modal, from) = (self.modal, self.p.metrics_start);
        let r = &mut self.state.ride;
        if r.last.is_none() {
            if let Some(p) = start {
                r.update(&modal, p, from);
            }
        }
        r.update(&modal, end, from);
    }

    /// Takes an accepted trial: the state moves to t + h.
    fn accept(&mut self, tr: Trial) {
        // the body acceleration at the step's ends: the first stage's, and the last one's (exact
        // at the new state for DOPRI5, whose last stage is there; RK4's last stage is at
        // y + h·k3, an O(h⁴) neighbour). The tyre force there comes from the same stage
        // (m·z̈1 + m2·l̈), so a step evaluates the road no more often than before; the start
        // point is needed once, when the figures have none.
        let start = self.state.ride.last.is_none().then(|| self.ride_point(self.state.t, &self.state.y, tr.u_first));
        let m = self.p.m1 + self.p.m2;
        let tyre_force = m * tr.k_last[V1] + self.p.m2 * tr.stages[tr.n - 1].l_ddot;
        let end = RidePoint {
            t: self.state.t + tr.h,
            body_acc: tr.k_last[V2],
            tyre: tyre_force / (m * ride::G),
            travel: tr.yn[Z2] - tr.yn[Z1],
            energy: tr.yn[EDAMP],
        };
        self.ride_step(start, end);
        let p_off = self.p.damper_length_offset;
        let s = &mut self.state;
        let y = s.y;
        let s1 = tr.stages[0];
        // Feature states (lags, travel, …) advance with the start-of-step values held; stage 1
        // already has the damper force there.
        s.features.set_energy(y[EDAMP]);
        let raw = Raw { t: s.t, v: y[V2] - y[V1], a: s1.l_ddot, l: y[Z2] - y[Z1] + p_off, ext: &s.ext };
        s.features.advance(&raw, s1.f_d, tr.h);
        s.features.set_energy(tr.yn[EDAMP]);
        s.t += tr.h;
        s.y = tr.yn;
        let stages = &tr.stages[..tr.n];
        s.x_prev = stages[tr.n - 1].l_ddot;
        s.x_rate = (stages[tr.n - 1].l_ddot - stages[0].l_ddot) / tr.h;
        s.min_margin = stages.iter().fold(s.min_margin, |m, st| m.min(st.margin));
        s.last_iterations = stages.iter().map(|st| st.iterations).max().unwrap_or(0);
        s.max_iterations = s.max_iterations.max(s.last_iterations);
        s.total_iterations += stages.iter().map(|st| st.iterations as u64).sum::<u64>();
        s.total_solves += tr.n as u64 - tr.reused as u64;
        s.fsal = (self.fsal_ok && self.p.integrator == Integrator::Adaptive).then(|| Fsal { k: tr.k_last, sol: tr.stages[tr.n - 1] });
        s.total_steps += 1;
    }

    /// The largest stable RK4 step of the quarter car linearized with damper slopes
    /// c = ∂F/∂l̇ and m_d = ∂F/∂l̈: every eigenvalue λ must keep |R(hλ)| ≤ 1.
    pub fn rk4_stability_limit(&self, c: f64, md: f64) -> f64 {
        let p = &self.p;
        let mu = self.mu();
        let m = p.m1 + p.m2;
        let den = 1.0 + mu * md;
        // l̈ = (μ c (v1 − v2) + μ k2 (z1 − z2) + k1/m1 z1) / den, for z0 = 0.
        let x = [(mu * p.k2 + p.k1 / p.m1) / den, mu * c / den, -mu * p.k2 / den, -mu * c / den];
        let mut a = nalgebra::Matrix4::<f64>::zeros();
        a[(0, 1)] = 1.0;
        a[(2, 3)] = 1.0;
        for j in 0..4 {
            a[(1, j)] = -p.m2 / m * x[j];
            a[(3, j)] = p.m1 / m * x[j];
        }
        a[(1, 0)] -= p.k1 / m;
        a[(3, 0)] -= p.k1 / m;
        let r = |z: nalgebra::Complex<f64>| (1.0 + z + z * z / 2.0 + z * z * z / 6.0 + z * z * z * z / 24.0).norm();
        let mut limit = f64::INFINITY;
        for lam in a.complex_eigenvalues().iter() {
            if lam.norm() == 0.0 || lam.re > 0.0 {
                continue;
            }
            // The stability region is star-shaped along a ray from 0: bisect for its edge.
            let (mut lo, mut hi) = (0.0, 4.0 / lam.norm());
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if r(*lam * mid) <= 1.0 {
                    lo = mid
                } else {
                    hi = mid
                }
            }
            limit = limit.min(lo);
        }
        limit
    }

    /// Advances by `h`: adaptive steps under error control, or fixed RK4 steps of at most
    /// `internal_step`. At most `max_stages` stage evaluations; on any error the state is
    /// unchanged.
    pub fn advance(&mut self, h: f64) -> Result<(), QcError> {
        let saved = self.state.clone();
        let result = match self.p.integrator {
            Integrator::FixedRk4 => self.advance_fixed(h),
            Integrator::Adaptive => self.advance_adaptive(h),
        };
        if result.is_err() {
            self.state = saved;
        }
        result
    }

    fn advance_fixed(&mut self, h: f64) -> Result<(), QcError> {
        let t_end = self.state.t + h;
        let hi = self.p.internal_step;
        let n = (h / hi - 1e-9).ceil().max(1.0);
        if 4.0 * n > self.p.max_stages as f64 {
            return Err(QcError::Budget { t: self.state.t, h, stages: 4.0 * n, budget: self.p.max_stages });
        }
        for k in 0..n as usize {
            // the last step from the step count, not from t: at a large start time t_end − t
            // is rounded to the clock's resolution
            let step = if k + 1 == n as usize { h - hi * (n - 1.0) } else { hi };
            if step > 0.0 {
                let tr = self.trial(step)?;
                // A slope steeper than any met so far: the stability limit is checked again.
                // (5 % headroom, so a slowly rising slope costs few eigenvalue solves).
                let c = tr.stages[..tr.n].iter().map(|s| s.df_dv).fold(0.0, f64::max);
                if c > self.state.max_df_dv {
                    self.state.max_df_dv = 1.05 * c;
                    let limit = self.rk4_stability_limit(self.state.max_df_dv, self.min_df_da());
                    if hi > limit {
                        return Err(QcError::Unstable { h: hi, limit, c: self.state.max_df_dv, md: self.min_df_da() });
                    }
                }
                self.accept(tr);
            }
        }
        self.state.t = t_end;
        Ok(())
    }

    fn advance_adaptive(&mut self, h: f64) -> Result<(), QcError> {
        // Time within the step is counted from its start: at a large start time (a Unix clock,
        // 1.7e9 s) t itself resolves only 2.4e-7 s, and an end test relative to |t| would
        // swallow every step.
        let (t0, t_end) = (self.state.t, self.state.t + h);
        let energy0 = self.energy_snapshot();
        let mut done = 0.0;
        let mut stages = 0u64;
        let mut step = if self.state.h_next > 0.0 { self.state.h_next } else { self.p.internal_step };
        while h - done > 1e-12 * h {
            if stages + 7 > self.p.max_stages {
                return Err(QcError::BudgetSpent { t: t0, h, reached: self.state.t, budget: self.p.max_stages });
            }
            let left = h - done;
            // Land on the communication point without leaving a sliver for the next step.
            let hs = if step >= 0.99 * left { left } else { step.min(0.5 * left).max(step.min(left)) };
            stages += 7;
            let (err, tr) = match self.trial(hs) {
                Ok(tr) => (tr.err, Some(tr)),
                // A Newton failure on a long trial: a shorter one may converge.
                Err(QcError::Newton { .. }) if hs > 1e-9 => (f64::INFINITY, None),
                Err(e) => return Err(e),
            };
            let factor = if err == 0.0 { 5.0 } else { (0.9 * err.powf(-0.2)).clamp(0.2, 5.0) };
            match tr {
                Some(tr) if err <= 1.0 => {
                    self.accept(tr);
                    done += hs;
                    self.state.t = t0 + done;
                    // The next try grows from the step just taken, not from a shortened last one.
                    step = (if hs < step { step } else { hs }) * factor;
                }
                _ => {
                    step = hs * if err.is_finite() { factor.min(0.9) } else { 0.25 };
                    // too small for the step, or for the clock to move
                    if step < 1e-14 * h || self.state.t + step == self.state.t {
                        return Err(QcError::StepTooSmall { t: self.state.t, step });
                    }
                }
            }
        }
        self.state.h_next = step;
        self.state.t = t_end;
        self.check_energy(t0, energy0)
    }

    /// Stored energy, road work, damper energy and length: what the adaptive path's guard compares.
    fn energy_snapshot(&self) -> [f64; 4] {
        let y = &self.state.y;
        [self.stored_energy(), y[WROAD], y[EDAMP], y[Z2] - y[Z1]]
    }

    /// The adaptive path's physical guard (the fixed path has its stability limit): over a step
    /// W = ΔE_stored + ΔE_d − F_d,0·Δl, so the stored energy grows by at most |ΔW| + |ΔE_d| +
    /// |F_d,0·Δl|. Beyond twice that, the integration runs away (error control gave out), and no
    /// physics does; an accurate run stays below it by construction, a loose one (rtol 0.1) too.
    fn check_energy(&self, t0: f64, e0: [f64; 4]) -> Result<(), QcError> {
        let e1 = self.energy_snapshot();
        let bound = e0[0] + (e1[1] - e0[1]).abs() + (e1[2] - e0[2]).abs() + (self.f_d0 * (e1[3] - e0[3])).abs();
        if e1[0] > 2.0 * bound + 1e-9 {
            return Err(QcError::Diverged { t: t0, stored: e1[0], bound });
        }
        Ok(())
    }

    /// The most negative ∂F/∂a over the model's box, from the proof (the margin's bound).
    fn min_df_da(&self) -> f64 {
        match (&self.certificate, &self.per_solve) {
            (Some(c), None) => (c.bound - 1.0) / self.mu(),
            // the box attempt's smallest value found: a first estimate that steps raise
            (Some(c), Some(_)) => (c.worst.min(1.0) - 1.0) / self.mu(),
            (None, _) => 0.0,
        }
    }

    /// Sets the external road; the jump's work on the tyre spring enters the road work.
    pub fn set_z0(&mut self, z0: f64) {
        self.state.fsal = None;
        let k1 = self.p.k1;
        let z1 = self.state.y[Z1];
        let old = self.state.z0_ext;
        if self.p.road == RoadKind::External {
            self.state.y[WROAD] += 0.5 * k1 * ((z1 - z0).powi(2) - (z1 - old).powi(2));
        }
        self.state.z0_ext = z0;
    }

    /// Sets the external control and temperature inputs u, T.
    pub fn set_ext(&mut self, ext: [f64; 2]) {
        if ext != self.state.ext {
            self.state.fsal = None;
        }
        self.state.ext = ext;
    }

    pub fn outputs(&self) -> Result<QcOutputs, QcError> {
        let s = &self.state;
        let AccSolution { l_ddot: x, f_d: f, margin, .. } = self.solve_acc(s.t, &s.y, s, s.x_prev)?;
        let (z0, dz0) = self.road_at(s.t);
        let m = self.p.m1 + self.p.m2;
        let f_tyre = self.p.k1 * (z0 - s.y[Z1]);
        Ok(QcOutputs {
            p_road: f_tyre * dz0,
            z0,
            z1: s.y[Z1],
            z2: s.y[Z2],
            z1_dot: s.y[V1],
            z2_dot: s.y[V2],
            z1_ddot: f_tyre / m - self.p.m2 / m * x,
            z2_ddot: f_tyre / m + self.p.m1 / m * x,
            l: s.y[Z2] - s.y[Z1],
            l_dot: s.y[V2] - s.y[V1],
            l_ddot: x,
            f_d: f,
            f_tyre,
            margin,
        })
    }

    /// The first time after `t` at which the road's profile has a kink (the bump's start and
    /// end): a variable-step integrator must stop there, or it may step over the whole bump.
    pub fn next_road_event(&self, t: f64) -> Option<f64> {
        if self.p.road != RoadKind::Bump {
            return None;
        }
        let (_, t0, d) = self.road.bump;
        [t0, t0 + d].into_iter().find(|&e| e > t + 1e-12 * (1.0 + t.abs()))
    }

    /// The state derivatives at the current time and state (Model Exchange's right-hand side),
    /// in the order of [`QcState::y`].
    pub fn derivatives(&self) -> Result<[f64; 6], QcError> {
        let s = &self.state;
        self.rhs(s.t, &s.y, s, s.x_prev).map(|(dy, _)| dy)
    }

    /// Model Exchange: the master took a step from `anchor` to the current time and state.
    /// The feature states advance over it with the anchor's values held (as [`Self::advance`]
    /// does at its internal steps); the statistics count the two solves.
    pub fn complete_step(&mut self, anchor: &QcState) -> Result<(), QcError> {
        let h = self.state.t - anchor.t;
        let start = self.solve_acc(anchor.t, &anchor.y, anchor, anchor.x_prev)?;
        let p_off = self.p.damper_length_offset;
        let s = &mut self.state;
        if h > 0.0 {
            let y0 = anchor.y;
            s.features = anchor.features.clone();
            s.features.set_energy(y0[EDAMP]);
            let raw = Raw { t: anchor.t, v: y0[V2] - y0[V1], a: start.l_ddot, l: y0[Z2] - y0[Z1] + p_off, ext: &anchor.ext };
            s.features.advance(&raw, start.f_d, h);
        }
        s.features.set_energy(s.y[EDAMP]);
        let now = self.solve_acc(self.state.t, &self.state.y, &self.state, start.l_ddot)?;
        let s = &mut self.state;
        s.x_rate = if h > 0.0 { (now.l_ddot - start.l_ddot) / h } else { 0.0 };
        s.x_prev = now.l_ddot;
        s.min_margin = s.min_margin.min(start.margin).min(now.margin);
        s.last_iterations = start.iterations.max(now.iterations);
        s.max_iterations = s.max_iterations.max(s.last_iterations);
        s.total_iterations += (start.iterations + now.iterations) as u64;
        s.total_solves += 2;
        s.total_steps += 1;
        s.fsal = None;
        // the ride figures over the master's step, the body acceleration at both ends solved
        let m = self.p.m1 + self.p.m2;
        let body = |qc: &Self, t: f64, y: &[f64; 6], x: f64| {
            let (z0, _) = match qc.p.road {
                RoadKind::External => (qc.state.z0_ext, 0.0),
                _ => qc.road.eval(t),
            };
            qc.p.k1 * (z0 - y[Z1]) / m + qc.p.m1 / m * x
        };
        let a0 = body(self, anchor.t, &anchor.y, start.l_ddot);
        let p0 = self.ride_point(anchor.t, &anchor.y, a0);
        let (t, y) = (self.state.t, self.state.y);
        let a1 = body(self, t, &y, now.l_ddot);
        let p1 = self.ride_point(t, &y, a1);
        self.ride_step(Some(p0), p1);
        Ok(())
    }

    /// Stored mechanical energy: kinetic + suspension spring + tyre.
    pub fn stored_energy(&self) -> f64 {
        let y = &self.state.y;
        let (z0, _) = self.road_at(self.state.t);
        0.5 * self.p.m1 * y[V1].powi(2)
            + 0.5 * self.p.m2 * y[V2].powi(2)
            + 0.5 * self.p.k2 * (y[Z2] - y[Z1]).powi(2)
            + 0.5 * self.p.k1 * (y[Z1] - z0).powi(2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::Feature;
    use crate::model::{LocalModel, LoliModel};
    use crate::params::{ParamsFile, Provenance};

    /// F = c·v + m_d·a over a box, as a one-model LOLI file.
    pub fn linear_damper(c: f64, md: f64) -> Damper {
        let (vl, vh, al, ah) = (-2.0, 2.0, -200.0, 200.0);
        // y = w0 + w1 z_v + w2 z_a with z = (x − lo)/(hi − lo).
        let w1 = c * (vh - vl);
        let w2 = md * (ah - al);
        let w0 = c * vl + md * al;
        let model = LoliModel::new(
            vec![vl, al],
            vec![vh, ah],
            vec![LocalModel { centre: vec![0.5, 0.5], sigma: vec![0.33, 0.33], weights: vec![w0, w1, w2] }],
        )
        .unwrap();
        let f = ParamsFile::from_model(&[Feature::raw(Base::V), Feature::raw(Base::A)], &model, 0.33, Provenance::default());
        f.to_damper(std::path::Path::new("linear")).unwrap()
    }

    #[test]
    fn a_run_away_adaptive_integration_is_refused_by_the_energy_guard() {
        // error control switched off beyond the declared range (atol = 1e300 ran to |z1| = 1e32 m)
        let mut qc = QuarterCar::new(QcParams { road_frequency: 5.0, ..Default::default() }, linear_damper(1500.0, 0.0)).unwrap();
        qc.p.atol = 1e300;
        qc.p.internal_step = 0.05;
        let r = (0..200).try_for_each(|_| qc.advance(0.05));
        assert!(matches!(r, Err(QcError::Diverged { .. })), "{r:?} z1 = {}", qc.state.y[Z1]);
        // the same run within the declared range passes the guard, with the energy balance closed
        let mut ok =
            QuarterCar::new(QcParams { road_frequency: 5.0, rtol: 0.1, atol: 1e-3, ..Default::default() }, linear_damper(1500.0, 0.0))
                .unwrap();
        (0..200).try_for_each(|_| ok.advance(0.05)).unwrap();
        assert!(ok.state.y[Z1].abs() < 0.05, "{}", ok.state.y[Z1]);
    }

    #[test]
    fn a_box_proof_is_made_once_per_damper_and_masses() {
        // a damper of its own (no other test's instance fills the cache for it)
        let d = linear_damper(1234.5, 2.5);
        let fp = d.file.fingerprint();
        let p = QcParams { m1: 41.0, ..Default::default() };
        let mu = 1.0 / p.m1 + 1.0 / p.m2;
        assert!(!box_proof_cached(fp, 1, mu));
        let first = QuarterCar::new(p.clone(), d.clone()).unwrap();
        assert!(box_proof_cached(fp, 1, mu));
        let again = QuarterCar::new(p.clone(), d.clone()).unwrap();
        assert_eq!(first.certificate(), again.certificate());
        assert!(first.certificate().is_some_and(|c| c.proven));
        // other masses are another proof: they decide the margin
        let heavier = QcParams { m1: 80.0, ..p };
        assert!(!box_proof_cached(fp, 1, 1.0 / heavier.m1 + 1.0 / heavier.m2));
        let other = QuarterCar::new(heavier, d).unwrap();
        assert_ne!(other.certificate().unwrap().bound, first.certificate().unwrap().bound);
    }

    #[test]
    fn a_unix_clock_start_time_integrates_as_a_start_at_zero() {
        // A road step held by the external input: the response does not depend on the clock.
        let run = |t0: f64, h: f64| {
            let p = QcParams { road: RoadKind::External, ..Default::default() };
            let mut qc = QuarterCar::new(p, linear_damper(1500.0, 0.0)).unwrap();
            qc.state.t = t0;
            qc.set_z0(0.005);
            (0..(0.2 / h).round() as usize).map(|_| qc.advance(h).map(|_| qc.state.y[Z1])).collect::<Result<Vec<f64>, _>>().unwrap()
        };
        for h in [1e-3, 2e-3] {
            let (a, b) = (run(0.0, h), run(1.7e9, h));
            let peak = a.iter().fold(0.0f64, |m, z| m.max(z.abs()));
            assert!(peak > 1e-3, "the wheel moves: {peak}");
            let diff = a.iter().zip(&b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
            // the stage times at 1.7e9 s are rounded to 2.4e-7 s, of a 1e-3 s step
            assert!(diff <= 1e-3 * peak, "h = {h}: {diff} against a peak of {peak}");
        }
    }

    #[test]
    fn energy_balance_closes() {
        let mut qc = QuarterCar::new(QcParams { rtol: 1e-10, atol: 1e-13, ..Default::default() }, linear_damper(1500.0, 5.0)).unwrap();
        for _ in 0..200 {
            qc.advance(0.01).unwrap();
        }
        let w = qc.state.y[WROAD];
        let e = qc.state.y[EDAMP] - qc.f_d0() * (qc.state.y[Z2] - qc.state.y[Z1]);
        let bal = w - qc.stored_energy() - e;
        assert!(bal.abs() < 1e-6 * w.abs(), "imbalance {bal} of road work {w}");
    }

    #[test]
    fn reusing_the_last_stage_changes_nothing_but_the_work() {
        let damper = linear_damper(1500.0, -5.0);
        let mut with = QuarterCar::new(QcParams::default(), damper.clone()).unwrap();
        let mut without = QuarterCar::new(QcParams::default(), damper).unwrap();
        without.fsal_ok = false;
        for _ in 0..500 {
            with.advance(1e-3).unwrap();
            without.advance(1e-3).unwrap();
        }
        for (a, b) in with.state.y.iter().zip(&without.state.y) {
            assert!((a - b).abs() <= 1e-9 * (1e-3 + a.abs()), "{:?} vs {:?}", with.state.y, without.state.y);
        }
        assert_eq!(with.state.total_steps, without.state.total_steps);
        assert_eq!(with.state.total_solves, without.state.total_solves - with.state.total_steps + 1);
        // An external input that changes between steps drops the kept stage.
        with.set_ext([1.0, 20.0]);
        assert!(with.state.fsal.is_none());
    }

    #[test]
    fn ill_posed_masses_are_refused_with_the_numbers() {
        // ∂F/∂a = −30 kg: 1 + μ·(−30) < 0 for a 20 kg wheel.
        let e = QuarterCar::new(QcParams { m1: 20.0, ..Default::default() }, linear_damper(1500.0, -30.0)).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("m1 = 20 kg") && msg.contains("ill-posed") && msg.contains("a = "), "{msg}");
        assert!(QuarterCar::new(QcParams { m1: 40.0, ..Default::default() }, linear_damper(1500.0, -30.0)).is_ok());
    }
}
