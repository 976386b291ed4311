//! Fixed-step integration.

use nalgebra::SVector;

/// One classical Runge–Kutta 4 step of `ẋ = f(t, x)` from `t` over `h`.
///
/// `f` is evaluated at t, t + h/2 (twice) and t + h, so a time-varying input such as a
/// disturbance is sampled inside the step rather than held.
pub fn rk4_step<const N: usize, F>(f: F, t: f64, x: &SVector<f64, N>, h: f64) -> SVector<f64, N>
where
    F: Fn(f64, &SVector<f64, N>) -> SVector<f64, N>,
{
    let k1 = f(t, x);
    let k2 = f(t + 0.5 * h, &(x + k1 * (0.5 * h)));
    let k3 = f(t + 0.5 * h, &(x + k2 * (0.5 * h)));
    let k4 = f(t + h, &(x + k3 * h));
    x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector1;

    #[test]
    fn rk4_is_fourth_order_on_exponential_growth() {
        // Halving h must shrink the global error by about 2^4.
        let f = |_t: f64, x: &Vector1<f64>| *x;
        let run = |h: f64| {
            let n = (1.0 / h).round() as usize;
            let mut x = Vector1::new(1.0);
            for k in 0..n {
                x = rk4_step(f, k as f64 * h, &x, h);
            }
            (x[0] - 1f64.exp()).abs()
        };
        let ratio = run(0.1) / run(0.05);
        assert!((14.0..18.0).contains(&ratio), "error ratio {ratio}");
    }

    #[test]
    fn rk4_samples_time_inside_the_step() {
        // ẋ = t integrates exactly (polynomial of degree 1 in t): x(1) = 1/2 in one step.
        let x = rk4_step(|t, _x: &Vector1<f64>| Vector1::new(t), 0.0, &Vector1::new(0.0), 1.0);
        assert!((x[0] - 0.5).abs() < 1e-15);
    }
}
