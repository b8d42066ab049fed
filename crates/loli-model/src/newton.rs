//! A safeguarded scalar Newton solver. It knows a residual and its derivative, nothing of the
//! quarter car (diffsol/argmin style: the solver is not the problem).

use thiserror::Error;

/// A scalar equation R(x) = 0 with its exact derivative.
pub trait Residual {
    /// R(x) and R'(x).
    fn eval(&mut self, x: f64) -> (f64, f64);
}

impl<F: FnMut(f64) -> (f64, f64)> Residual for F {
    fn eval(&mut self, x: f64) -> (f64, f64) {
        self(x)
    }
}

/// When to stop: |Δx| ≤ rtol·(1 + |x|), or the step Newton would take next, |R/R'| (the
/// error of x to first order), is that small and at most half the last one (convergence has set
/// in), or |R| ≤ atol; at most `max_iter` Newton steps. Either way x is within about
/// rtol·(1 + |x|) of the root, and the second test saves the evaluation that would only confirm it.
#[derive(Debug, Clone, Copy)]
pub struct Convergence {
    pub rtol: f64,
    pub atol: f64,
    pub max_iter: usize,
}

impl Default for Convergence {
    fn default() -> Self {
        Convergence { rtol: 1e-10, atol: 0.0, max_iter: 20 }
    }
}

/// The convergence test's verdict on one iterate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Progress {
    Converged,
    Continue,
}

impl Convergence {
    pub fn check(&self, x: f64, dx: f64, r: f64, dr: f64) -> Progress {
        let tol = self.rtol * (1.0 + x.abs());
        let next = if dr != 0.0 { (r / dr).abs() } else { f64::INFINITY };
        if dx.abs() <= tol || (next <= tol && next <= 0.5 * dx.abs()) || r.abs() <= self.atol {
            Progress::Converged
        } else {
            Progress::Continue
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Solution {
    pub x: f64,
    pub iterations: usize,
    /// R'(x) at the solution
    pub derivative: f64,
    /// true when Newton alone did not converge and the bracketing fallback did
    pub fallback: bool,
}

#[derive(Debug, Error, Clone, PartialEq)]
pub enum NewtonError {
    #[error("Newton did not converge in {iterations} iterations (x = {x:e}, residual {residual:e}) and no sign change was found to bracket the root")]
    NoBracket { x: f64, residual: f64, iterations: usize },
    #[error("the residual is not finite at x = {x:e}")]
    NonFinite { x: f64 },
    #[error("bisection did not converge (bracket [{lo:e}, {hi:e}], residual {residual:e})")]
    MaxIterations { lo: f64, hi: f64, residual: f64 },
}

/// Newton from `x0`; on failure to converge, bracket the root by expanding steps from the best
/// point seen and finish by bisection with Newton steps where they stay inside (rtsafe).
pub fn solve(r: &mut impl Residual, x0: f64, conv: &Convergence) -> Result<Solution, NewtonError> {
    let mut x = x0;
    let (mut f, mut df) = r.eval(x);
    if !f.is_finite() || !df.is_finite() {
        return Err(NewtonError::NonFinite { x });
    }
    let mut best = (x, f);
    for it in 1..=conv.max_iter {
        if f == 0.0 {
            return Ok(Solution { x, iterations: it - 1, derivative: df, fallback: false });
        }
        if df == 0.0 {
            break;
        }
        let dx = -f / df;
        x += dx;
        let (nf, ndf) = r.eval(x);
        if !nf.is_finite() || !ndf.is_finite() {
            return Err(NewtonError::NonFinite { x });
        }
        f = nf;
        df = ndf;
        if f.abs() < best.1.abs() {
            best = (x, f);
        }
        if conv.check(x, dx, f, df) == Progress::Converged {
            return Ok(Solution { x, iterations: it, derivative: df, fallback: false });
        }
    }
    // Fallback: find a sign change around the best point.
    let (xb, fb) = best;
    let mut step = 1e-3 * (1.0 + xb.abs());
    let mut bracket = None;
    for _ in 0..60 {
        for cand in [xb + step, xb - step] {
            let (fc, _) = r.eval(cand);
            if !fc.is_finite() {
                continue;
            }
            if fc.signum() != fb.signum() {
                bracket = Some(if cand > xb { (xb, cand, fb) } else { (cand, xb, r.eval(cand).0) });
                break;
            }
        }
        if bracket.is_some() {
            break;
        }
        step *= 2.0;
    }
    let Some((mut lo, mut hi, flo)) = bracket else {
        return Err(NewtonError::NoBracket { x: xb, residual: fb, iterations: conv.max_iter });
    };
    let lo_sign = flo.signum();
    let mut x = 0.5 * (lo + hi);
    for iters in conv.max_iter + 1..=conv.max_iter + 200 {
        let (f, df) = r.eval(x);
        if f == 0.0 || (hi - lo) <= conv.rtol * (1.0 + x.abs()) {
            return Ok(Solution { x, iterations: iters, derivative: df, fallback: true });
        }
        if f.signum() == lo_sign {
            lo = x;
        } else {
            hi = x;
        }
        let newton = if df != 0.0 { x - f / df } else { f64::NAN };
        let next = if newton > lo && newton < hi { newton } else { 0.5 * (lo + hi) };
        if (next - x).abs() <= conv.rtol * (1.0 + x.abs()) {
            let (_, df) = r.eval(next);
            return Ok(Solution { x: next, iterations: iters, derivative: df, fallback: true });
        }
        x = next;
    }
    Err(NewtonError::MaxIterations { lo, hi, residual: r.eval(x).0 })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn converges_quadratically_on_a_smooth_root() {
        let mut r = |x: f64| (x * x * x - 2.0 * x - 5.0, 3.0 * x * x - 2.0);
        let s = solve(&mut r, 2.0, &Convergence::default()).unwrap();
        let tol = Convergence::default().rtol * (1.0 + s.x.abs());
        assert!((s.x - 2.0945514815423265).abs() <= tol, "{s:?}");
        assert!(s.iterations <= 5 && !s.fallback);
    }

    #[test]
    fn falls_back_to_bracketing_when_newton_cycles() {
        // atan: Newton diverges from |x0| > 1.39; the fallback still finds x = 0.
        let mut r = |x: f64| (x.atan(), 1.0 / (1.0 + x * x));
        let s = solve(&mut r, 3.0, &Convergence { max_iter: 5, ..Default::default() }).unwrap();
        assert!(s.x.abs() < 1e-9 && s.fallback, "{s:?}");
    }

    #[test]
    fn reports_no_root_with_the_state() {
        let mut r = |x: f64| (x * x + 1.0, 2.0 * x);
        let e = solve(&mut r, 0.5, &Convergence::default()).unwrap_err();
        assert!(matches!(e, NewtonError::NoBracket { .. }));
        assert!(e.to_string().contains("residual"));
    }
}
