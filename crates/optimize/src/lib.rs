//! Derivative-free optimisation for tuning controllers: CMA-ES (the covariance matrix
//! adaptation evolution strategy, (μ/μ_w, λ) with rank-one and rank-μ updates and cumulative
//! step-size adaptation, with the default constants of Hansen's tutorial, arXiv:1604.00772).
//!
//! Why CMA-ES: a controller's objective (the slowest settling time of a run, penalised for
//! chattering and faults) is noisy in shape, non-smooth and has no gradient; CMA-ES is the
//! well-studied default for 2–100 parameters, invariant to scaling, and its population is
//! evaluated in parallel — every candidate is a whole simulation.
//!
//! Owns the search only, as ask/tell: [`Cmaes::ask`] gives a generation's candidates,
//! [`Cmaes::tell`] takes their costs. The caller evaluates (in parallel or not), maps the
//! search space to parameters and keeps bounds. Deterministic: generation `g` draws from
//! `NoiseSource::new(seed, g)`, so a resumed search ([`Cmaes::state`], [`Cmaes::from_state`])
//! continues exactly as an uninterrupted one.
//!
//! Must not touch: scenes, files, the ECS.

use ferroclimb_model::noise::NoiseSource;
use nalgebra::{DMatrix, DVector, SymmetricEigen};
use serde::{Deserialize, Serialize};

/// The search's state: everything needed to continue it (plain numbers, for a file).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct State {
    /// Seed of the draws.
    pub seed: u64,
    /// Generations told so far.
    pub generation: u64,
    /// Candidates evaluated so far.
    pub evaluations: u64,
    /// Population size λ.
    pub lambda: usize,
    /// The distribution's mean m.
    pub mean: Vec<f64>,
    /// The step size σ.
    pub sigma: f64,
    /// The covariance C, row-major n × n.
    pub covariance: Vec<f64>,
    /// The evolution path of σ, p_σ.
    pub path_sigma: Vec<f64>,
    /// The evolution path of C, p_c.
    pub path_c: Vec<f64>,
    /// The best candidate seen and its cost.
    pub best: Option<(Vec<f64>, f64)>,
}

/// CMA-ES over ℝⁿ, minimising.
#[derive(Clone, Debug)]
pub struct Cmaes {
    n: usize,
    lambda: usize,
    weights: Vec<f64>,
    mu_eff: f64,
    c_sigma: f64,
    d_sigma: f64,
    c_c: f64,
    c_1: f64,
    c_mu: f64,
    chi_n: f64,
    seed: u64,
    generation: u64,
    evaluations: u64,
    mean: DVector<f64>,
    sigma: f64,
    c: DMatrix<f64>,
    /// C = B D² Bᵀ, kept from the last update.
    b: DMatrix<f64>,
    d: DVector<f64>,
    path_sigma: DVector<f64>,
    path_c: DVector<f64>,
    best: Option<(DVector<f64>, f64)>,
}

impl Cmaes {
    /// A search from `x0` with step size `sigma0` and the default population
    /// λ = 4 + ⌊3 ln n⌋.
    pub fn new(x0: &[f64], sigma0: f64, seed: u64) -> Self {
        let n = x0.len().max(1);
        Self::with_population(x0, sigma0, seed, 4 + (3.0 * (n as f64).ln()).floor() as usize)
    }

    /// As [`Cmaes::new`] with population `lambda` (at least 4: a larger one searches more
    /// globally, and fills more cores).
    pub fn with_population(x0: &[f64], sigma0: f64, seed: u64, lambda: usize) -> Self {
        let n = x0.len();
        assert!(n > 0, "CMA-ES needs at least one dimension");
        let lambda = lambda.max(4);
        let mu = lambda / 2;
        let raw: Vec<f64> = (1..=mu).map(|i| (mu as f64 + 0.5).ln() - (i as f64).ln()).collect();
        let total: f64 = raw.iter().sum();
        let weights: Vec<f64> = raw.iter().map(|w| w / total).collect();
        let mu_eff = 1.0 / weights.iter().map(|w| w * w).sum::<f64>();
        let nf = n as f64;
        let c_sigma = (mu_eff + 2.0) / (nf + mu_eff + 5.0);
        let d_sigma = 1.0 + 2.0 * (((mu_eff - 1.0) / (nf + 1.0)).sqrt() - 1.0).max(0.0) + c_sigma;
        let c_c = (4.0 + mu_eff / nf) / (nf + 4.0 + 2.0 * mu_eff / nf);
        let c_1 = 2.0 / ((nf + 1.3).powi(2) + mu_eff);
        let c_mu = (1.0 - c_1).min(2.0 * (mu_eff - 2.0 + 1.0 / mu_eff) / ((nf + 2.0).powi(2) + mu_eff));
        Self {
            n,
            lambda,
            weights,
            mu_eff,
            c_sigma,
            d_sigma,
            c_c,
            c_1,
            c_mu,
            chi_n: nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf)),
            seed,
            generation: 0,
            evaluations: 0,
            mean: DVector::from_column_slice(x0),
            sigma: sigma0,
            c: DMatrix::identity(n, n),
            b: DMatrix::identity(n, n),
            d: DVector::from_element(n, 1.0),
            path_sigma: DVector::zeros(n),
            path_c: DVector::zeros(n),
            best: None,
        }
    }

    /// Population size λ.
    pub fn lambda(&self) -> usize {
        self.lambda
    }

    /// Generations told so far.
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// Candidates told so far.
    pub fn evaluations(&self) -> u64 {
        self.evaluations
    }

    /// The step size σ.
    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    /// The distribution's mean.
    pub fn mean(&self) -> &[f64] {
        self.mean.as_slice()
    }

    /// The best candidate told so far and its cost.
    pub fn best(&self) -> Option<(&[f64], f64)> {
        self.best.as_ref().map(|(x, f)| (x.as_slice(), *f))
    }

    /// σ times the largest axis of C: the search's spread, for a stopping rule.
    pub fn spread(&self) -> f64 {
        self.sigma * self.d.max()
    }

    /// This generation's λ candidates, x_k = m + σ B D z_k with z_k ~ N(0, I) (eq. 38–40 of
    /// the tutorial). The same for the same state.
    pub fn ask(&self) -> Vec<Vec<f64>> {
        let mut rng = NoiseSource::new(self.seed, self.generation);
        (0..self.lambda)
            .map(|_| {
                let z = DVector::from_fn(self.n, |_, _| rng.gaussian(1.0));
                let y = &self.b * z.component_mul(&self.d);
                (&self.mean + y * self.sigma).as_slice().to_vec()
            })
            .collect()
    }

    /// Takes the costs of the candidates [`Cmaes::ask`] gave (in its order) and moves the
    /// distribution. A non-finite cost counts as worse than every finite one.
    pub fn tell(&mut self, candidates: &[Vec<f64>], costs: &[f64]) {
        assert_eq!(candidates.len(), costs.len(), "one cost per candidate");
        let n = self.n as f64;
        let mut order: Vec<usize> = (0..costs.len()).collect();
        let key = |i: usize| if costs[i].is_finite() { costs[i] } else { f64::INFINITY };
        order.sort_by(|&a, &b| key(a).total_cmp(&key(b)).then(a.cmp(&b)));
        self.evaluations += costs.len() as u64;
        let first = order[0];
        if self.best.as_ref().is_none_or(|(_, f)| key(first) < *f) {
            self.best = Some((DVector::from_column_slice(&candidates[first]), key(first)));
        }
        // y_i = (x_i − m) / σ of the μ best.
        let ys: Vec<DVector<f64>> = order
            .iter()
            .take(self.weights.len())
            .map(|&i| (DVector::from_column_slice(&candidates[i]) - &self.mean) / self.sigma)
            .collect();
        let y_w = ys
            .iter()
            .zip(&self.weights)
            .fold(DVector::zeros(self.n), |acc, (y, w)| acc + y * *w);
        self.mean += &y_w * self.sigma;
        // C^{-1/2} = B D⁻¹ Bᵀ.
        let inv_sqrt = &self.b * DMatrix::from_diagonal(&self.d.map(|d| 1.0 / d)) * self.b.transpose();
        self.path_sigma = &self.path_sigma * (1.0 - self.c_sigma)
            + inv_sqrt * &y_w * (self.c_sigma * (2.0 - self.c_sigma) * self.mu_eff).sqrt();
        let g = self.generation as f64 + 1.0;
        let norm = self.path_sigma.norm() / (1.0 - (1.0 - self.c_sigma).powf(2.0 * g)).sqrt();
        let h_sigma = if norm < (1.4 + 2.0 / (n + 1.0)) * self.chi_n {
            1.0
        } else {
            0.0
        };
        self.path_c =
            &self.path_c * (1.0 - self.c_c) + &y_w * (h_sigma * (self.c_c * (2.0 - self.c_c) * self.mu_eff).sqrt());
        let rank_mu = ys
            .iter()
            .zip(&self.weights)
            .fold(DMatrix::zeros(self.n, self.n), |acc, (y, w)| {
                acc + y * y.transpose() * *w
            });
        let lost = (1.0 - h_sigma) * self.c_c * (2.0 - self.c_c);
        self.c = &self.c * (1.0 - self.c_1 - self.c_mu)
            + (&self.path_c * self.path_c.transpose() + &self.c * lost) * self.c_1
            + rank_mu * self.c_mu;
        self.c = (&self.c + self.c.transpose()) * 0.5;
        self.sigma *= ((self.c_sigma / self.d_sigma) * (self.path_sigma.norm() / self.chi_n - 1.0)).exp();
        self.generation += 1;
        self.decompose();
    }

    /// C = B D² Bᵀ; eigenvalues are floored so that round-off never makes D imaginary.
    fn decompose(&mut self) {
        let eig = SymmetricEigen::new(self.c.clone());
        self.b = eig.eigenvectors;
        self.d = eig.eigenvalues.map(|l| l.max(1e-300).sqrt());
    }

    /// The state, to save and continue from.
    pub fn state(&self) -> State {
        State {
            seed: self.seed,
            generation: self.generation,
            evaluations: self.evaluations,
            lambda: self.lambda,
            mean: self.mean.as_slice().to_vec(),
            sigma: self.sigma,
            covariance: self.c.transpose().as_slice().to_vec(),
            path_sigma: self.path_sigma.as_slice().to_vec(),
            path_c: self.path_c.as_slice().to_vec(),
            best: self.best.as_ref().map(|(x, f)| (x.as_slice().to_vec(), *f)),
        }
    }

    /// A search continued from `state`; refused if its parts disagree on the dimension.
    pub fn from_state(state: &State) -> Result<Self, String> {
        let n = state.mean.len();
        if n == 0
            || state.covariance.len() != n * n
            || state.path_sigma.len() != n
            || state.path_c.len() != n
            || state.best.as_ref().is_some_and(|(x, _)| x.len() != n)
            || !(state.sigma.is_finite() && state.sigma > 0.0)
        {
            return Err(format!(
                "a search state of {n} dimensions whose covariance, paths, best or step size do not match"
            ));
        }
        let mut s = Self::with_population(&state.mean, state.sigma, state.seed, state.lambda);
        s.generation = state.generation;
        s.evaluations = state.evaluations;
        s.c = DMatrix::from_row_slice(n, n, &state.covariance);
        s.path_sigma = DVector::from_column_slice(&state.path_sigma);
        s.path_c = DVector::from_column_slice(&state.path_c);
        s.best = state.best.as_ref().map(|(x, f)| (DVector::from_column_slice(x), *f));
        s.decompose();
        Ok(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn minimise(mut es: Cmaes, f: impl Fn(&[f64]) -> f64, budget: u64) -> Cmaes {
        while es.evaluations() < budget && es.spread() > 1e-12 {
            let xs = es.ask();
            let fs: Vec<f64> = xs.iter().map(|x| f(x)).collect();
            es.tell(&xs, &fs);
        }
        es
    }

    fn sphere(x: &[f64]) -> f64 {
        x.iter().map(|v| v * v).sum()
    }

    fn rosenbrock(x: &[f64]) -> f64 {
        x.windows(2)
            .map(|w| 100.0 * (w[1] - w[0] * w[0]).powi(2) + (1.0 - w[0]).powi(2))
            .sum()
    }

    /// Condition number 10⁶: only a search that learns the axes' scales solves it in budget.
    fn ellipsoid(x: &[f64]) -> f64 {
        let n = x.len() as f64 - 1.0;
        x.iter()
            .enumerate()
            .map(|(i, v)| 1e6f64.powf(i as f64 / n) * v * v)
            .sum()
    }

    #[test]
    fn it_finds_the_minimum_of_a_sphere() {
        let es = minimise(Cmaes::new(&[3.0, -2.0, 1.0, 4.0, -1.0], 1.0, 1), sphere, 4000);
        let (x, f) = es.best().unwrap();
        assert!(f < 1e-12, "{f} at {x:?} after {}", es.evaluations());
    }

    #[test]
    fn it_follows_rosenbrocks_valley() {
        let es = minimise(Cmaes::new(&[-1.0, 2.0, -1.5, 0.5], 0.5, 2), rosenbrock, 20_000);
        let (x, f) = es.best().unwrap();
        assert!(f < 1e-10, "{f} at {x:?}");
        assert!(x.iter().all(|v| (v - 1.0).abs() < 1e-4), "{x:?}");
    }

    #[test]
    fn it_learns_an_ill_conditioned_ellipsoid() {
        let es = minimise(Cmaes::new(&[1.0; 6], 0.5, 3), ellipsoid, 15_000);
        let (_, f) = es.best().unwrap();
        assert!(f < 1e-10, "{f} after {}", es.evaluations());
    }

    #[test]
    fn the_same_seed_gives_the_same_search_and_another_another() {
        let run = |seed| minimise(Cmaes::new(&[2.0, 2.0, 2.0], 0.5, seed), rosenbrock, 600).state();
        assert_eq!(run(7), run(7));
        assert_ne!(run(7), run(8));
    }

    #[test]
    fn a_resumed_search_continues_exactly() {
        let start = Cmaes::new(&[2.0, -1.0, 0.5], 0.3, 5);
        let straight = minimise(start.clone(), rosenbrock, 300);
        let half = minimise(start, rosenbrock, 150);
        let saved = half.state();
        let resumed = minimise(Cmaes::from_state(&saved).unwrap(), rosenbrock, 300);
        assert_eq!(resumed.state(), straight.state());
        let mut bad = saved.clone();
        bad.covariance.pop();
        assert!(Cmaes::from_state(&bad).is_err());
    }

    #[test]
    fn non_finite_costs_rank_last() {
        let mut es = Cmaes::new(&[0.0, 0.0], 1.0, 4);
        let xs = es.ask();
        let fs: Vec<f64> = (0..xs.len())
            .map(|i| if i == 0 { f64::NAN } else { i as f64 })
            .collect();
        es.tell(&xs, &fs);
        assert_eq!(es.best().unwrap().1, 1.0);
        assert!(es.mean().iter().all(|m| m.is_finite()) && es.sigma().is_finite());
    }
}
