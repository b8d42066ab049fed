//! A physics-based damper test rig: the "measured" data we do not have from a real
//! passenger-car rig.
//!
//! The hydraulic damper is a Maxwell element: the valve characteristic F = f(v_valve) in series
//! with the compliance k_s of oil, gas and top mount, so dF/dt = k_s·(v − g(F)), g = f⁻¹.
//! The valve is digressive and asymmetric, f(v) = sign(v)·c·v₀·ln(1 + |v|/v₀), with c larger in
//! rebound than in compression. The series compliance makes the force lag the velocity
//! increasingly with frequency: the hysteresis that makes F(v, a) beat F(v) at 10 Hz.
//!
//! Switchable effects (each `None` by default, documented defaults in their `Default`):
//! gas spring, thermal fade, progressive end stops, seal friction, force-sensor delay,
//! semi-active control with a first-order field lag.

use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use std::f64::consts::PI;

/// Digressive, asymmetric valve (or a linear one, for tests with a closed form).
#[derive(Debug, Clone, Copy)]
pub struct Valve {
    /// low-speed damping in rebound (extension) [N·s/m]
    pub c_rebound: f64,
    /// low-speed damping in compression [N·s/m]
    pub c_compression: f64,
    /// digressive knee velocity [m/s]; `f64::INFINITY` makes the valve linear
    pub v0: f64,
}

impl Default for Valve {
    /// 792 N at +0.5 m/s, 317 N at −0.5 m/s: rebound 2.5× compression, typical of a
    /// passenger-car rear damper.
    fn default() -> Self {
        Valve { c_rebound: 5000.0, c_compression: 2000.0, v0: 0.08 }
    }
}

impl Valve {
    pub fn linear(c: f64) -> Self {
        Valve { c_rebound: c, c_compression: c, v0: f64::INFINITY }
    }
    pub fn force(&self, v: f64) -> f64 {
        let c = if v >= 0.0 { self.c_rebound } else { self.c_compression };
        if self.v0.is_infinite() {
            c * v
        } else {
            v.signum() * c * self.v0 * (v.abs() / self.v0).ln_1p()
        }
    }
    /// Valve velocity that produces force `f` (the inverse characteristic g).
    pub fn velocity(&self, f: f64) -> f64 {
        let c = if f >= 0.0 { self.c_rebound } else { self.c_compression };
        if self.v0.is_infinite() {
            f / c
        } else {
            f.signum() * self.v0 * ((f.abs() / (c * self.v0)).min(50.0)).exp_m1()
        }
    }
}

/// Gas spring: the pressurised gas pushes the rod out (a compressive, negative force) and
/// stiffens as the damper compresses. F_gas = −(F₀ − k·l).
#[derive(Debug, Clone, Copy)]
pub struct GasSpring {
    pub preload: f64,
    pub stiffness: f64,
}
impl Default for GasSpring {
    /// 300 N preload, 4 N/mm rate (a monotube with a high gas pressure).
    fn default() -> Self {
        GasSpring { preload: 300.0, stiffness: 4000.0 }
    }
}

/// Thermal fade: C·dT/dt = F·v − h·(T − T_amb); the valve forces scale by 1 − α·(T − T_amb).
#[derive(Debug, Clone, Copy)]
pub struct Thermal {
    pub capacity: f64,
    pub cooling: f64,
    pub alpha: f64,
    pub ambient: f64,
}
impl Default for Thermal {
    /// α = 0.6 %/K (oil viscosity loss through the valve, on the strong side of what is
    /// reported); C = 40 J/K, h = 0.3 W/K: a small body, so the fade shows within a minute.
    fn default() -> Self {
        Thermal { capacity: 40.0, cooling: 0.3, alpha: 0.006, ambient: 20.0 }
    }
}

/// Progressive end stops (rebound stop and bump rubber): F = ±k·δ² beyond ±`free`.
#[derive(Debug, Clone, Copy)]
pub struct EndStop {
    pub free: f64,
    pub k: f64,
}
impl Default for EndStop {
    /// Free travel ±15 mm, 300 N at 10 mm into the stop (a rig run that works the stops).
    fn default() -> Self {
        EndStop { free: 0.015, k: 3.0e6 }
    }
}

/// Seal friction with a pre-sliding regime: F = F_c·sign(v)·(1 − exp(−s/x_s)), s the travel
/// since the last reversal.
#[derive(Debug, Clone, Copy)]
pub struct SealFriction {
    pub coulomb: f64,
    pub x_s: f64,
}
impl Default for SealFriction {
    /// 60 N Coulomb level, 0.5 mm pre-sliding travel.
    fn default() -> Self {
        SealFriction { coulomb: 60.0, x_s: 0.0005 }
    }
}

/// Semi-active damper: a control signal u ∈ [0, u_max] V (random steps), first-order field lag
/// τ, valve forces scaled by 1 + β·u_f.
#[derive(Debug, Clone, Copy)]
pub struct SemiActive {
    pub tau: f64,
    pub beta: f64,
    pub u_max: f64,
    pub hold_min: f64,
    pub hold_max: f64,
}
impl Default for SemiActive {
    /// 15 ms field lag (MR dampers: 5–25 ms), up to 2.2× force at 2.5 V.
    fn default() -> Self {
        SemiActive { tau: 0.015, beta: 0.5, u_max: 2.5, hold_min: 0.05, hold_max: 0.4 }
    }
}

#[derive(Debug, Clone, Copy, Default)]
pub struct Effects {
    pub gas: Option<GasSpring>,
    pub thermal: Option<Thermal>,
    /// also write the oil temperature as a column `T_oil` (°C)
    pub temperature_column: bool,
    pub end_stop: Option<EndStop>,
    pub friction: Option<SealFriction>,
    /// force-sensor delay [s]
    pub sensor_delay: Option<f64>,
    pub semi_active: Option<SemiActive>,
    /// force-sensor zero drift [N/s]: an offset growing in time (a warming bridge amplifier),
    /// added to the measured force — the additive counterpart of thermal fade
    pub sensor_drift: Option<f64>,
}

impl Effects {
    /// Switches on the effect `loli rig --effects` names, at its defaults (`""`/`none`: none);
    /// the names expected otherwise.
    pub fn enable(&mut self, name: &str) -> Result<(), &'static str> {
        match name {
            "gas" => self.gas = Some(Default::default()),
            "thermal" => self.thermal = Some(Default::default()),
            "endstop" => self.end_stop = Some(Default::default()),
            "friction" => self.friction = Some(Default::default()),
            "delay" => self.sensor_delay = Some(0.002),
            "semiactive" => self.semi_active = Some(Default::default()),
            "drift" => self.sensor_drift = Some(5.0),
            "" | "none" => {}
            _ => return Err("gas, thermal, endstop, friction, delay, semiactive, drift"),
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Excitation {
    /// The seed's training signal: harmonic blocks 0.5–10 Hz, about 35 s.
    Training,
    /// Band-limited random (0.5–15 Hz, flat velocity spectrum), road-like.
    Random { duration: f64, v_rms: f64 },
    /// A long duty cycle: random excitation whose level changes every 10 s.
    Duty { duration: f64 },
    /// A single harmonic l = X·sin(2πf t) (for tests).
    Harmonic { freq: f64, amplitude: f64, duration: f64 },
}

#[derive(Debug, Clone)]
pub struct RigConfig {
    pub valve: Valve,
    /// series stiffness of oil, gas and top mount [N/m]
    pub k_series: f64,
    pub fs: f64,
    pub substeps: usize,
    pub noise_length: f64,
    pub noise_force: f64,
    pub effects: Effects,
    pub seed: u64,
}

impl Default for RigConfig {
    /// k_s = 1 MN/m gives a force lag c/k_s of 5 ms at low speed in rebound, 0.8 ms at 0.4 m/s
    /// (where the digressive valve's slope has fallen to 833 N·s/m); 1 kHz sampling;
    /// 10 µm length noise and 5 N force noise.
    fn default() -> Self {
        RigConfig {
            valve: Valve::default(),
            k_series: 1.0e6,
            fs: 1000.0,
            substeps: 10,
            noise_length: 10e-6,
            noise_force: 5.0,
            effects: Effects::default(),
            seed: 1,
        }
    }
}

/// Displacement with its analytic first and second derivatives.
struct Motion {
    parts: Vec<Part>,
    duration: f64,
}

struct Part {
    t0: f64,
    t1: f64,
    ramp: f64,
    sines: Vec<(f64, f64, f64)>, // (amplitude, ω, phase)
}

impl Part {
    /// Raised-cosine envelope and its derivatives, so l, v, a are continuous at block edges.
    fn envelope(&self, t: f64) -> (f64, f64, f64) {
        if t < self.t0 || t > self.t1 {
            return (0.0, 0.0, 0.0);
        }
        let r = self.ramp;
        let (x, sign) = if t < self.t0 + r {
            (t - self.t0, 1.0)
        } else if t > self.t1 - r {
            (self.t1 - t, -1.0)
        } else {
            return (1.0, 0.0, 0.0);
        };
        let w = PI / r;
        (0.5 * (1.0 - (w * x).cos()), sign * 0.5 * w * (w * x).sin(), 0.5 * w * w * (w * x).cos())
    }
}

impl Motion {
    /// v(time(i)) for i < count, on a grid of spacing `dt`: what `eval(time(i)).1` gives, with
    /// each sine advanced from point to point by a rotation and re-anchored every `ANCHOR`
    /// points (the rounding it adds stays near 1e-14 of the amplitude) — the rig's RK4 visits
    /// twenty such points a sample, and libm's sin_cos for each of 80 sines was a tenth of the
    /// test suite's time.
    fn velocity_grid(&self, count: usize, dt: f64, time: impl Fn(usize) -> f64) -> Vec<f64> {
        const ANCHOR: usize = 64;
        let mut out = vec![0.0; count];
        for p in &self.parts {
            // the points of the part's support, one more each side (the envelope decides)
            let i0 = ((p.t0 / dt).floor().max(0.0) as usize).saturating_sub(1).min(count);
            let i1 = (((p.t1 / dt).ceil().max(0.0) as usize).saturating_add(2)).min(count);
            let m = i1.saturating_sub(i0);
            let (mut s, mut ds) = (vec![0.0; m], vec![0.0; m]);
            for &(amp, w, ph) in &p.sines {
                let (rs, rc) = (w * dt).sin_cos();
                let (mut sn, mut cs) = (0.0, 1.0);
                for k in 0..m {
                    (sn, cs) = if k % ANCHOR == 0 { (w * time(i0 + k) + ph).sin_cos() } else { (sn * rc + cs * rs, cs * rc - sn * rs) };
                    s[k] += amp * sn;
                    ds[k] += amp * w * cs;
                }
            }
            for k in 0..m {
                let (e, de, dde) = p.envelope(time(i0 + k));
                if e == 0.0 && de == 0.0 && dde == 0.0 {
                    continue;
                }
                out[i0 + k] += de * s[k] + e * ds[k];
            }
        }
        out
    }

    fn eval(&self, t: f64) -> (f64, f64, f64) {
        let (mut l, mut v, mut a) = (0.0, 0.0, 0.0);
        for p in &self.parts {
            let (e, de, dde) = p.envelope(t);
            if e == 0.0 && de == 0.0 && dde == 0.0 {
                continue;
            }
            let (mut s, mut ds, mut dds) = (0.0, 0.0, 0.0);
            for &(amp, w, ph) in &p.sines {
                let (sn, cs) = (w * t + ph).sin_cos();
                s += amp * sn;
                ds += amp * w * cs;
                dds -= amp * w * w * sn;
            }
            l += e * s;
            v += de * s + e * ds;
            a += dde * s + 2.0 * de * ds + e * dds;
        }
        (l, v, a)
    }

    fn random(t0: f64, t1: f64, v_rms: f64, rng: &mut impl Rng) -> Part {
        let n = 80;
        let (f_lo, f_hi) = (0.5f64, 15.0f64);
        let each = v_rms * (2.0 / n as f64).sqrt();
        let sines = (0..n)
            .map(|i| {
                // Log-spaced with jitter: flat velocity spectrum per log band is road-like enough.
                let f = f_lo * (f_hi / f_lo).powf((i as f64 + rng.gen::<f64>()) / n as f64);
                let w = 2.0 * PI * f;
                (each / w * (f / 3.0).min(1.0).sqrt(), w, rng.gen::<f64>() * 2.0 * PI)
            })
            .collect();
        Part { t0, t1, ramp: 0.5, sines }
    }

    fn new(ex: Excitation, rng: &mut impl Rng) -> Motion {
        match ex {
            Excitation::Training => {
                let blocks = [
                    (0.5, 0.040, 5.0),
                    (1.0, 0.035, 4.0),
                    (2.0, 0.025, 4.0),
                    (3.0, 0.018, 4.0),
                    (5.0, 0.011, 5.0),
                    (7.0, 0.008, 5.0),
                    (10.0, 0.006, 6.0),
                ];
                let mut t = 0.2;
                let mut parts = Vec::new();
                for (f, amp, dur) in blocks {
                    parts.push(Part { t0: t, t1: t + dur, ramp: 0.4, sines: vec![(amp, 2.0 * PI * f, 0.0)] });
                    t += dur + 0.2;
                }
                Motion { parts, duration: t }
            }
            Excitation::Random { duration, v_rms } => Motion { parts: vec![Self::random(0.0, duration, v_rms, rng)], duration },
            Excitation::Duty { duration } => {
                let mut parts = Vec::new();
                let mut t = 0.0;
                while t < duration {
                    let level = 0.05 + 0.2 * rng.gen::<f64>();
                    let t1 = (t + 10.0).min(duration);
                    parts.push(Self::random(t, t1, level, rng));
                    t = t1;
                }
                Motion { parts, duration }
            }
            Excitation::Harmonic { freq, amplitude, duration } => Motion {
                parts: vec![Part { t0: -1.0, t1: duration + 1.0, ramp: 1e-9, sines: vec![(amplitude, 2.0 * PI * freq, 0.0)] }],
                duration,
            },
        }
    }
}

/// What the rig wrote: the "measurement" and the noise-free truth.
#[derive(Debug, Clone)]
pub struct RigOutput {
    pub t: Vec<f64>,
    pub l: Vec<f64>,
    pub f: Vec<f64>,
    pub v_true: Vec<f64>,
    pub a_true: Vec<f64>,
    pub f_true: Vec<f64>,
    /// Further measured columns (`u`, `T_oil`), by name.
    pub columns: Vec<(String, Vec<f64>)>,
    /// Internal states (oil temperature, filtered control), for the truth file.
    pub states: Vec<(String, Vec<f64>)>,
}

struct Controls {
    times: Vec<f64>,
    values: Vec<f64>,
}
impl Controls {
    fn at(&self, t: f64) -> f64 {
        match self.times.partition_point(|&s| s <= t) {
            0 => self.values[0],
            i => self.values[i - 1],
        }
    }
}

pub fn simulate(cfg: &RigConfig, ex: Excitation) -> RigOutput {
    // RK4 on the series spring is stable only while a substep is short against c/k_s, and a
    // digressive valve's slope c falls at speed: where the force leaves any bound the valve
    // sets (ten times its force at the fastest motion, the control's gain included), the
    // substeps are halved until it does not. A run that stays bounded is the run as it was.
    let base = cfg.substeps.max(1);
    let mut substeps = base;
    loop {
        let (out, hydraulic) = simulate_with(&RigConfig { substeps, ..cfg.clone() }, ex);
        let v_max = out.v_true.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let gain = cfg.effects.semi_active.map_or(1.0, |sa| 1.0 + sa.beta.abs() * sa.u_max.abs());
        let bound = 10.0 * gain * cfg.valve.force(v_max).abs().max(cfg.valve.force(-v_max).abs());
        if (hydraulic.is_finite() && hydraulic <= bound) || substeps >= 64 * base {
            return out;
        }
        substeps *= 2;
    }
}

/// [`simulate`] at the configuration's substeps; also returns the largest hydraulic force.
fn simulate_with(cfg: &RigConfig, ex: Excitation) -> (RigOutput, f64) {
    let mut rng = rand::rngs::StdRng::seed_from_u64(cfg.seed);
    let motion = Motion::new(ex, &mut rng);
    let fx = &cfg.effects;
    let controls = fx.semi_active.map(|sa| {
        let (mut times, mut values) = (vec![0.0], vec![rng.gen::<f64>() * sa.u_max]);
        let mut t = 0.0;
        while t < motion.duration + 1.0 {
            t += sa.hold_min + rng.gen::<f64>() * (sa.hold_max - sa.hold_min);
            times.push(t);
            values.push(rng.gen::<f64>() * sa.u_max);
        }
        Controls { times, values }
    });
    let n = (motion.duration * cfg.fs).floor() as usize + 1;
    let h = 1.0 / (cfg.fs * cfg.substeps as f64);
    let valve = cfg.valve;
    let ks = cfg.k_series;
    // State: hydraulic force F, oil temperature T, filtered control u_f.
    let t_amb = fx.thermal.map_or(20.0, |th| th.ambient);
    let mut y = [0.0, t_amb, controls.as_ref().map_or(0.0, |c| c.at(0.0))];
    // Start on the valve curve, at rest.
    let scale = |y: &[f64; 3]| -> f64 {
        let mut s = 1.0;
        if let Some(th) = fx.thermal {
            s *= (1.0 - th.alpha * (y[1] - th.ambient)).max(0.05);
        }
        if let Some(sa) = fx.semi_active {
            s *= 1.0 + sa.beta * y[2];
        }
        s
    };
    // The velocity on the half-substep grid that RK4 visits, computed once.
    let half = 2 * cfg.substeps;
    let v_grid = motion.velocity_grid(n * half + 1, 0.5 * h, |i| i as f64 * 0.5 * h);
    let rhs = |i: usize, t: f64, y: &[f64; 3]| -> [f64; 3] {
        let v = v_grid[i];
        let s = scale(y);
        let df = ks * (v - valve.velocity(y[0] / s));
        let dt = fx.thermal.map_or(0.0, |th| (y[0] * v - th.cooling * (y[1] - th.ambient)) / th.capacity);
        let du = match (fx.semi_active, &controls) {
            (Some(sa), Some(c)) => (c.at(t) - y[2]) / sa.tau,
            _ => 0.0,
        };
        [df, dt, du]
    };
    let noise_l = Normal::new(0.0, cfg.noise_length.max(1e-300)).unwrap();
    let noise_f = Normal::new(0.0, cfg.noise_force.max(1e-300)).unwrap();
    let mut out = RigOutput {
        t: Vec::with_capacity(n),
        l: Vec::with_capacity(n),
        f: Vec::with_capacity(n),
        v_true: Vec::with_capacity(n),
        a_true: Vec::with_capacity(n),
        f_true: Vec::with_capacity(n),
        columns: Vec::new(),
        states: Vec::new(),
    };
    let mut temp = Vec::new();
    let mut uf = Vec::new();
    let mut u_meas = Vec::new();
    let mut l_rev = 0.0;
    let mut last_sign = 0.0;
    let mut hydraulic = 0.0f64;
    for k in 0..n {
        let t = k as f64 / cfg.fs;
        if k > 0 {
            let t_prev = (k - 1) as f64 / cfg.fs;
            for s in 0..cfg.substeps {
                let ts = t_prev + s as f64 * h;
                let i = (k - 1) * half + 2 * s;
                let k1 = rhs(i, ts, &y);
                let y2 = add(&y, &k1, 0.5 * h);
                let k2 = rhs(i + 1, ts + 0.5 * h, &y2);
                let y3 = add(&y, &k2, 0.5 * h);
                let k3 = rhs(i + 1, ts + 0.5 * h, &y3);
                let y4 = add(&y, &k3, h);
                let k4 = rhs(i + 2, ts + h, &y4);
                for i in 0..3 {
                    y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
                }
            }
        }
        let (l, v, a) = motion.eval(t);
        hydraulic = if y[0].is_finite() { hydraulic.max(y[0].abs()) } else { f64::INFINITY };
        let mut f = y[0];
        if let Some(g) = fx.gas {
            f += -(g.preload - g.stiffness * l);
        }
        if let Some(es) = fx.end_stop {
            let over = l.abs() - es.free;
            if over > 0.0 {
                f += l.signum() * es.k * over * over;
            }
        }
        if let Some(fr) = fx.friction {
            let sign = if v > 0.0 {
                1.0
            } else if v < 0.0 {
                -1.0
            } else {
                last_sign
            };
            if sign != last_sign {
                l_rev = l;
                last_sign = sign;
            }
            f += fr.coulomb * sign * (1.0 - (-(l - l_rev).abs() / fr.x_s).exp());
        }
        out.t.push(t);
        out.l.push(l + noise_l.sample(&mut rng) * (cfg.noise_length > 0.0) as i32 as f64);
        out.v_true.push(v);
        out.a_true.push(a);
        out.f_true.push(f);
        temp.push(y[1]);
        uf.push(y[2]);
        if let Some(c) = &controls {
            u_meas.push(c.at(t));
        }
    }
    // The force sensor: optional delay, then noise.
    let delayed: Vec<f64> = match fx.sensor_delay {
        Some(d) if d > 0.0 => out.t.iter().map(|&t| interp(&out.t, &out.f_true, t - d)).collect(),
        _ => out.f_true.clone(),
    };
    let drift = fx.sensor_drift.unwrap_or(0.0);
    out.f =
        delayed.iter().zip(&out.t).map(|(f, t)| f + drift * t + noise_f.sample(&mut rng) * (cfg.noise_force > 0.0) as i32 as f64).collect();
    if fx.semi_active.is_some() {
        out.columns.push(("u".into(), u_meas));
        out.states.push(("u_filtered".into(), uf));
    }
    if fx.thermal.is_some() {
        if fx.temperature_column {
            out.columns.push(("T_oil".into(), temp.iter().map(|t| (t * 100.0).round() / 100.0).collect()));
        }
        out.states.push(("T_oil_true".into(), temp));
    }
    (out, hydraulic)
}

fn add(y: &[f64; 3], k: &[f64; 3], h: f64) -> [f64; 3] {
    [y[0] + h * k[0], y[1] + h * k[1], y[2] + h * k[2]]
}

fn interp(t: &[f64], x: &[f64], at: f64) -> f64 {
    if at <= t[0] {
        return x[0];
    }
    let i = t.partition_point(|&s| s <= at).min(t.len() - 1);
    let (t0, t1) = (t[i - 1], t[i]);
    x[i - 1] + (x[i] - x[i - 1]) * (at - t0) / (t1 - t0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 3 MN/m mount sampled at 500 Hz under fast random motion: with ten substeps a sample
    /// RK4 left its stability region where the digressive valve's slope falls (the force
    /// reached 4e22 N); the substeps halve until the force stays the valve's, and the same
    /// run with twice as many again agrees with it.
    #[test]
    fn a_stiff_mount_at_a_low_rate_stays_stable() {
        let cfg = RigConfig { fs: 500.0, k_series: 3e6, noise_length: 0.0, noise_force: 0.0, ..Default::default() };
        let ex = Excitation::Random { duration: 10.0, v_rms: 0.5 };
        let out = simulate(&cfg, ex);
        let v_max = out.v_true.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let f_max = out.f_true.iter().fold(0.0f64, |m, f| m.max(f.abs()));
        assert!(f_max.is_finite() && f_max <= 1.5 * cfg.valve.force(v_max).abs().max(cfg.valve.force(-v_max).abs()), "{f_max} N");
        let (fine, _) = simulate_with(&RigConfig { substeps: 160, ..cfg.clone() }, ex);
        let err = out.f_true.iter().zip(&fine.f_true).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(err <= 1e-3 * f_max, "{err} N against {f_max} N");
        // at the default rate nothing changes: ten substeps, as before
        let (ten, _) = simulate_with(&RigConfig::default(), ex);
        assert_eq!(simulate(&RigConfig::default(), ex).f, ten.f);
    }

    #[test]
    fn maxwell_element_matches_its_closed_form_harmonic_response() {
        // Linear valve c in series with k: F = c·jωX/(1 + jωc/k) in steady state.
        let (c, k, f, x) = (2000.0, 2.0e5, 5.0, 0.01);
        let cfg = RigConfig { valve: Valve::linear(c), k_series: k, noise_length: 0.0, noise_force: 0.0, ..Default::default() };
        let out = simulate(&cfg, Excitation::Harmonic { freq: f, amplitude: x, duration: 2.0 });
        let w = 2.0 * PI * f;
        let wt = w * c / k;
        // F(t) = |F| sin(ωt + φ) with F̂ = c·jωX/(1 + jωτ) = cωX·(jω τ... ) expanded:
        let (re, im) = (c * w * x * wt / (1.0 + wt * wt), c * w * x / (1.0 + wt * wt));
        let mut max_err: f64 = 0.0;
        for (i, &t) in out.t.iter().enumerate() {
            if t < 1.0 {
                continue; // transient (τ = 10 ms) long gone
            }
            let exact = re * (w * t).sin() + im * (w * t).cos();
            max_err = max_err.max((out.f[i] - exact).abs());
        }
        assert!(max_err < 1e-6 * c * w * x, "max error {max_err}");
    }

    #[test]
    fn valve_inverse_is_exact_and_rebound_is_stronger() {
        let v = Valve::default();
        for vel in [-0.8, -0.1, -1e-4, 0.0, 1e-3, 0.3, 1.2] {
            assert!((v.velocity(v.force(vel)) - vel).abs() < 1e-12);
        }
        assert!(v.force(0.5) > 2.0 * -v.force(-0.5));
    }

    #[test]
    fn training_signal_has_the_seeds_ranges() {
        let out = simulate(&RigConfig::default(), Excitation::Training);
        let dur = out.t.last().unwrap();
        assert!(*dur > 33.0 && *dur < 40.0);
        let vmax = out.v_true.iter().cloned().fold(0.0, f64::max);
        assert!(vmax > 0.3 && vmax < 0.6, "{vmax}");
        let fmax = out.f_true.iter().cloned().fold(0.0, f64::max);
        let fmin = out.f_true.iter().cloned().fold(0.0, f64::min);
        assert!(fmax > 400.0 && fmin < -150.0 && fmax > 1.8 * -fmin, "{fmax} {fmin}");
    }

    #[test]
    fn effects_change_the_force_as_documented() {
        let base = RigConfig { noise_force: 0.0, noise_length: 0.0, ..Default::default() };
        let ex = Excitation::Random { duration: 20.0, v_rms: 0.15 };
        let plain = simulate(&base, ex);
        let mut gas = base.clone();
        gas.effects.gas = Some(GasSpring::default());
        let g = simulate(&gas, ex);
        for i in (0..plain.t.len()).step_by(997) {
            let expect = plain.f_true[i] - 300.0 + 4000.0 * plain.l[i];
            assert!((g.f_true[i] - expect).abs() < 1e-9);
        }
        let mut th = base.clone();
        th.effects.thermal = Some(Thermal::default());
        th.effects.temperature_column = true;
        let h = simulate(&th, ex);
        let temp = &h.columns[0].1;
        let rms = |x: &[f64]| (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt();
        let rise = temp.last().unwrap() - temp[0];
        let vr = rms(&plain.v_true);
        assert!(rise > 10.0, "the oil heats up: {rise} K, v_rms {vr}");
        let n = plain.t.len();
        assert!(rms(&h.f_true[n - 3000..]) < 0.97 * rms(&plain.f_true[n - 3000..]), "and the force fades");
        let mut dl = base.clone();
        dl.effects.sensor_delay = Some(0.005);
        let d = simulate(&dl, ex);
        assert!((d.f[5000] - plain.f_true[4995]).abs() < 1e-9);
    }

    #[test]
    fn the_velocity_grid_is_the_motion_evaluated_point_by_point() {
        let h = 1.0 / 10_000.0;
        for ex in [
            Excitation::Training,
            Excitation::Random { duration: 12.0, v_rms: 0.15 },
            Excitation::Duty { duration: 25.0 },
            Excitation::Harmonic { freq: 7.0, amplitude: 0.01, duration: 3.0 },
        ] {
            let mut rng = rand::rngs::StdRng::seed_from_u64(5);
            let m = Motion::new(ex, &mut rng);
            let count = (m.duration / (0.5 * h)) as usize + 1;
            let time = |i: usize| i as f64 * 0.5 * h;
            let grid = m.velocity_grid(count, 0.5 * h, time);
            let scale = (0..count).step_by(101).map(|i| m.eval(time(i)).1.abs()).fold(0.0, f64::max);
            let worst = (0..count).step_by(7).map(|i| (grid[i] - m.eval(time(i)).1).abs()).fold(0.0, f64::max);
            assert!(worst <= 1e-12 * scale, "{ex:?}: {worst:e} against |v| up to {scale}");
        }
    }
}
