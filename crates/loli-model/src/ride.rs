//! Ride and road-holding figures accumulated over a run, so that one output at its end is
//! enough: the ISO 2631-1 W_k-weighted RMS of the body's vertical acceleration (comfort), the
//! RMS of the dynamic tyre load over the static load and the fraction of time the tyre lifts off
//! (road holding), the RMS and maximum of the suspension travel (rattle space), and the damper's
//! mean dissipated power.
//!
//! The W_k weighting is the standard's analogue filter (ISO 2631-1:1997, Annex A): band limiting
//! (2nd-order Butterworth high-pass at f1 and low-pass at f2), the acceleration–velocity
//! transition (f3, f4, Q4) and the upward step (f5, Q5, f6, Q6). It is integrated with the car's
//! state, step by step: in its modal (partial-fraction) form, each mode is advanced exactly over
//! a step for an input that is linear across it (first-order hold between the body
//! accelerations at the step's ends). That is exact for any step length, so the filter's 100 Hz
//! poles never limit the integrator's step, and it costs four complex exponentials a step.

use nalgebra::Complex;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

type C = Complex<f64>;

/// ISO 2631-1 W_k (vertical, seated): (f1, f2, f3, f4, Q4, f5, Q5, f6, Q6) [Hz].
pub const WK: [f64; 9] = [0.4, 100.0, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91];

/// Standard gravity, for the static tyre load (m1 + m2)·g.
pub const G: f64 = 9.80665;

/// One second-order section (b2 s² + b1 s + b0) / (s² + a1 s + a0).
#[derive(Debug, Clone, Copy)]
struct Section {
    b: [f64; 3],
    a: [f64; 2],
}

impl Section {
    fn eval(&self, s: C) -> C {
        let [b2, b1, b0] = self.b;
        let [a1, a0] = self.a;
        (s * s * b2 + s * b1 + b0) / (s * s + s * a1 + a0)
    }

    /// The root of the denominator with a positive imaginary part (the sections here are
    /// underdamped: Q > 1/2).
    fn pole(&self) -> C {
        let [a1, a0] = self.a;
        let disc = a1 * a1 - 4.0 * a0;
        assert!(disc < 0.0, "a W_k section is underdamped");
        C::new(-0.5 * a1, 0.5 * (-disc).sqrt())
    }
}

/// The four sections of W_k, from the standard's frequencies and quality factors.
fn sections() -> [Section; 4] {
    let [f1, f2, f3, f4, q4, f5, q5, f6, q6] = WK;
    let w = |f: f64| 2.0 * PI * f;
    let (w1, w2, w3, w4, w5, w6) = (w(f1), w(f2), w(f3), w(f4), w(f5), w(f6));
    let r2 = std::f64::consts::SQRT_2;
    [
        // high-pass 1 / (1 + √2 ω1/s + (ω1/s)²)
        Section { b: [1.0, 0.0, 0.0], a: [r2 * w1, w1 * w1] },
        // low-pass 1 / (1 + √2 s/ω2 + (s/ω2)²)
        Section { b: [0.0, 0.0, w2 * w2], a: [r2 * w2, w2 * w2] },
        // transition (1 + s/ω3) / (1 + s/(Q4 ω4) + (s/ω4)²)
        Section { b: [0.0, w4 * w4 / w3, w4 * w4], a: [w4 / q4, w4 * w4] },
        // upward step (1 + s/(Q5 ω5) + (s/ω5)²) / (1 + s/(Q6 ω6) + (s/ω6)²) · (ω5/ω6)²
        Section { b: [1.0, w5 / q5, w5 * w5], a: [w6 / q6, w6 * w6] },
    ]
}

/// W_k(s) as the product of its sections (the reference the modal form is checked against).
pub fn wk_response(s: C) -> C {
    sections().iter().map(|sec| sec.eval(s)).product()
}

/// W_k in modal form: H(s) = Σ_k r_k/(s − p_k) + c.c., one pole of each conjugate pair.
#[derive(Debug, Clone, Copy)]
pub struct Modal {
    pub poles: [C; 4],
    pub residues: [C; 4],
}

impl Modal {
    pub fn wk() -> Modal {
        let secs = sections();
        let mut poles = [C::new(0.0, 0.0); 4];
        let mut residues = [C::new(0.0, 0.0); 4];
        for (j, sec) in secs.iter().enumerate() {
            let p = sec.pole();
            let [b2, b1, b0] = sec.b;
            // the section's residue at p (its denominator is (s − p)(s − p̄)), times the others
            let mut r = (p * p * b2 + p * b1 + b0) / (p - p.conj());
            for (i, other) in secs.iter().enumerate() {
                if i != j {
                    r *= other.eval(p);
                }
            }
            poles[j] = p;
            residues[j] = r;
        }
        // every section but the high-pass is proper and the low-pass strictly so: no direct term
        Modal { poles, residues }
    }

    pub fn response(&self, s: C) -> C {
        self.poles.iter().zip(&self.residues).map(|(&p, &r)| r / (s - p) + r.conj() / (s - p.conj())).sum()
    }
}

/// The accumulated figures and the filter's modal states: part of the car's saved state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct RideState {
    /// the modal states of W_k (re, im)
    pub modes: [(f64, f64); 4],
    /// values at the last update point: time, body acceleration, weighted acceleration, dynamic
    /// tyre load over the static one, travel, damper energy
    pub last: Option<[f64; 6]>,
    /// the metrics window so far [s], ∫a_w², ∫(ΔF_z/F_z)², lift-off time, ∫travel², max |travel|
    pub window: f64,
    pub aw2: f64,
    pub tyre2: f64,
    pub liftoff: f64,
    pub travel2: f64,
    pub travel_max: f64,
    /// damper energy at the window's start
    pub energy0: Option<f64>,
    pub energy: f64,
}

/// The figures as the FMU outputs them.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RideFigures {
    pub comfort_wk_rms: f64,
    pub tyre_load_dyn_rms: f64,
    pub tyre_liftoff_fraction: f64,
    pub travel_rms: f64,
    pub travel_max: f64,
    pub damper_power_mean: f64,
}

/// What the car knows at an update point.
#[derive(Debug, Clone, Copy)]
pub struct RidePoint {
    pub t: f64,
    /// body vertical acceleration z̈2 [m/s²]
    pub body_acc: f64,
    /// dynamic tyre load over the static one, k1 (z0 − z1) / ((m1 + m2) g)
    pub tyre: f64,
    /// suspension travel z2 − z1 [m]
    pub travel: f64,
    /// dissipated damper energy [J]
    pub energy: f64,
}

/// ∫ over [0, h] of the square of the line from a to b.
fn square_integral(a: f64, b: f64, h: f64) -> f64 {
    h * (a * a + a * b + b * b) / 3.0
}

/// The part of [0, h] where the line from a to b lies below `level`.
fn time_below(a: f64, b: f64, h: f64, level: f64) -> f64 {
    match (a < level, b < level) {
        (true, true) => h,
        (false, false) => 0.0,
        (true, false) => h * (level - a) / (b - a),
        (false, true) => h * (level - b) / (a - b),
    }
}

impl RideState {
    /// The weighted acceleration the modal states give.
    fn weighted(&self, m: &Modal) -> f64 {
        m.residues.iter().zip(&self.modes).map(|(r, &(re, im))| 2.0 * (r * C::new(re, im)).re).sum()
    }

    /// Moves the filter and the figures from the last update point to `p` (the body
    /// acceleration linear in between); the figures count only the part after `start`.
    pub fn update(&mut self, m: &Modal, p: RidePoint, start: f64) {
        let Some([t0, u0, aw0, tyre0, tr0, e0]) = self.last else {
            self.last = Some([p.t, p.body_acc, self.weighted(m), p.tyre, p.travel, p.energy]);
            if p.t >= start {
                self.energy0 = Some(p.energy);
            }
            return;
        };
        let h = p.t - t0;
        if !(h > 0.0) {
            return;
        }
        let du = (p.body_acc - u0) / h;
        for (k, &pk) in m.poles.iter().enumerate() {
            let z = C::new(self.modes[k].0, self.modes[k].1);
            let ph = pk * h;
            let e = ph.exp();
            // ∫0^h e^{pσ} dσ and ∫0^h e^{pσ} (h − σ) dσ, by series where ph is small
            let (g0, g1) = if ph.norm() < 1e-3 {
                (C::new(h, 0.0) * (1.0 + ph / 2.0 + ph * ph / 6.0), C::new(h * h, 0.0) * (0.5 + ph / 6.0 + ph * ph / 24.0))
            } else {
                ((e - 1.0) / pk, (e - 1.0 - ph) / (pk * pk))
            };
            let zn = e * z + g0 * u0 + g1 * du;
            self.modes[k] = (zn.re, zn.im);
        }
        let aw1 = self.weighted(m);
        // the window's part of this step: the lines clipped to [max(t0, start), t]
        if p.t > start {
            let s = ((start - t0) / h).clamp(0.0, 1.0);
            let at = |a: f64, b: f64| a + s * (b - a);
            let hw = h * (1.0 - s);
            self.window += hw;
            self.aw2 += square_integral(at(aw0, aw1), aw1, hw);
            self.tyre2 += square_integral(at(tyre0, p.tyre), p.tyre, hw);
            self.liftoff += time_below(at(tyre0, p.tyre), p.tyre, hw, -1.0);
            self.travel2 += square_integral(at(tr0, p.travel), p.travel, hw);
            self.travel_max = self.travel_max.max(at(tr0, p.travel).abs()).max(p.travel.abs());
            if self.energy0.is_none() {
                self.energy0 = Some(at(e0, p.energy));
            }
            self.energy = p.energy;
        }
        self.last = Some([p.t, p.body_acc, aw1, p.tyre, p.travel, p.energy]);
    }

    pub fn figures(&self) -> RideFigures {
        if !(self.window > 0.0) {
            return RideFigures::default();
        }
        let t = self.window;
        RideFigures {
            comfort_wk_rms: (self.aw2 / t).sqrt(),
            tyre_load_dyn_rms: (self.tyre2 / t).sqrt(),
            tyre_liftoff_fraction: self.liftoff / t,
            travel_rms: (self.travel2 / t).sqrt(),
            travel_max: self.travel_max,
            damper_power_mean: (self.energy - self.energy0.unwrap_or(self.energy)) / t,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_modal_form_is_the_product_of_the_sections() {
        let m = Modal::wk();
        for f in [0.05, 0.4, 1.0, 2.37, 4.0, 8.0, 12.5, 31.5, 80.0, 100.0, 400.0] {
            let s = C::new(0.0, 2.0 * PI * f);
            let (a, b) = (wk_response(s), m.response(s));
            assert!((a - b).norm() <= 1e-12 * a.norm().max(1e-3), "{f} Hz: {a} vs {b}");
        }
        // the standard's shape: about 1 between 4 and 8 Hz, 0.5 at 1 Hz, falling above
        let g = |f: f64| wk_response(C::new(0.0, 2.0 * PI * f)).norm();
        assert!((g(6.0) - 1.0).abs() < 0.1 && (g(1.0) - 0.5).abs() < 0.05 && g(50.0) < 0.3, "{} {} {}", g(6.0), g(1.0), g(50.0));
    }

    /// The cascade's controllable canonical form integrated by fine RK4: a second path.
    fn cascade_response(u: impl Fn(f64) -> f64, t_end: f64, dt: f64) -> Vec<(f64, f64)> {
        let secs = sections();
        let f = |t: f64, x: &[f64; 8]| -> ([f64; 8], f64) {
            let mut d = [0.0; 8];
            let mut inp = u(t);
            for (i, s) in secs.iter().enumerate() {
                let (x1, x2) = (x[2 * i], x[2 * i + 1]);
                let [b2, b1, b0] = s.b;
                let [a1, a0] = s.a;
                d[2 * i] = x2;
                d[2 * i + 1] = -a0 * x1 - a1 * x2 + inp;
                inp = (b0 - b2 * a0) * x1 + (b1 - b2 * a1) * x2 + b2 * inp;
            }
            (d, inp)
        };
        let mut x = [0.0; 8];
        let mut out = vec![(0.0, f(0.0, &x).1)];
        let n = (t_end / dt).round() as usize;
        for k in 0..n {
            let t = k as f64 * dt;
            let add = |x: &[f64; 8], d: &[f64; 8], h: f64| std::array::from_fn::<f64, 8, _>(|i| x[i] + h * d[i]);
            let k1 = f(t, &x).0;
            let k2 = f(t + dt / 2.0, &add(&x, &k1, dt / 2.0)).0;
            let k3 = f(t + dt / 2.0, &add(&x, &k2, dt / 2.0)).0;
            let k4 = f(t + dt, &add(&x, &k3, dt)).0;
            x = std::array::from_fn(|i| x[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
            out.push((t + dt, f(t + dt, &x).1));
        }
        out
    }

    #[test]
    fn the_exact_step_update_follows_the_cascade_for_any_step_length() {
        let m = Modal::wk();
        let u = |t: f64| (2.0 * PI * 3.0 * t).sin() + 0.5 * (2.0 * PI * 17.0 * t).sin();
        let reference = cascade_response(u, 2.0, 1e-5);
        let peak = reference.iter().map(|r| r.1.abs()).fold(0.0, f64::max);
        for h in [1e-4f64, 1e-3, 7e-3] {
            let mut r = RideState::default();
            let n = (2.0 / h - 1e-9).floor() as usize;
            let mut worst: f64 = 0.0;
            for k in 0..=n {
                let t = k as f64 * h;
                r.update(&m, RidePoint { t, body_acc: u(t), tyre: 0.0, travel: 0.0, energy: 0.0 }, 0.0);
                let i = (t / 1e-5).round() as usize;
                worst = worst.max((r.weighted(&m) - reference[i].1).abs());
            }
            // exact for a linear input: the error is the input's curvature over a step (the
            // 7 ms steps are 40 times the 100 Hz pole's time constant)
            let tol = 1e-6 + 0.05 * (2.0 * PI * 17.0 * h).powi(2);
            assert!(worst <= tol * peak, "h = {h}: {worst} against peak {peak}");
        }
    }

    #[test]
    fn figures_of_known_signals() {
        let m = Modal::wk();
        let mut r = RideState::default();
        // travel a sine of 1 cm, tyre load a sine reaching −1.5 (lift-off a known fraction),
        // energy growing at 7 W; the window starts at 1 s
        let h = 1e-4;
        for k in 0..=40_000 {
            let t = k as f64 * h;
            let s = (2.0 * PI * 2.0 * t).sin();
            r.update(&m, RidePoint { t, body_acc: 0.0, tyre: 1.5 * s, travel: 0.01 * s, energy: 7.0 * t }, 1.0);
        }
        let f = r.figures();
        assert!((r.window - 3.0).abs() < 1e-9);
        assert!((f.travel_rms - 0.01 / 2f64.sqrt()).abs() < 1e-8, "{}", f.travel_rms);
        assert!((f.travel_max - 0.01).abs() < 1e-8);
        assert!((f.tyre_load_dyn_rms - 1.5 / 2f64.sqrt()).abs() < 1e-6);
        // 1.5 sin < −1 on a fraction (π − 2 asin(2/3)) / (2π) of each period
        let want = (PI - 2.0 * (2.0f64 / 3.0).asin()) / (2.0 * PI);
        assert!((f.tyre_liftoff_fraction - want).abs() < 1e-6, "{} vs {want}", f.tyre_liftoff_fraction);
        assert!((f.damper_power_mean - 7.0).abs() < 1e-9);
        assert_eq!(f.comfort_wk_rms, 0.0);
    }
}
