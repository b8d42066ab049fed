//! Error measures of a fit.

/// RMS error divided by the standard deviation of the measurement.
pub fn nrmse(y: &[f64], yhat: &[f64]) -> f64 {
    let n = y.len() as f64;
    let mean = y.iter().sum::<f64>() / n;
    let var = y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    let mse = y.iter().zip(yhat).map(|(a, b)| (a - b).powi(2)).sum::<f64>() / n;
    (mse / var).sqrt()
}

#[cfg(test)]
mod tests {
    use approx::assert_relative_eq;

    #[test]
    fn nrmse_is_rms_error_over_standard_deviation() {
        // y has mean 0 and standard deviation 1; an error of 0.5 everywhere gives 0.5.
        let y = [1.0, -1.0, 1.0, -1.0];
        let yhat = [1.5, -0.5, 1.5, -0.5];
        assert_relative_eq!(super::nrmse(&y, &yhat), 0.5, epsilon = 1e-15);
        assert_relative_eq!(super::nrmse(&y, &y), 0.0);
    }
}
