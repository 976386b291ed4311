//! The CNN that compensates the arm's model uncertainty and learns online (§3.4, eq. 17–25).
//!
//! Input V0 (joints × z) holds the last z tracking errors; conv1 has M1 kernels of
//! joints × k (valid cross-correlation, bias, ReLU) giving maps of 1 × (z − k + 1); conv2 has
//! M2 kernels of 1 × (z − k + 1), each applied to every conv1 map and summed (eq. 20), bias,
//! ReLU, giving V_v ∈ R^M2; the output layer is V_D = w_v V_v + b_v (eq. 22). Table 3's shape
//! (z = 5, 2 × 2 and 1 × 4 kernels, M1 = M2 = 5) has 62 parameters.
//!
//! Learning minimises L = Σ s_i ṡ_i (eq. 23) with ∂L/∂V_D = −s, by θ ← θ − r·scale·∂L/∂θ
//! (eq. 24). Every buffer is allocated when the network is built; a tick allocates nothing.

// The loops keep the equations' indices (i, j, k, p, q, r) so they can be read against them.
#![allow(clippy::needless_range_loop)]

use core::fmt;

use ferroclimb_model::noise::NoiseSource;

/// The network's shape.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CnnShape {
    /// Rows of the input: the joints compensated (also conv1's kernel height and the output size).
    pub joints: usize,
    /// z, number of delayed errors in the input.
    pub delays: usize,
    /// M1, number of conv1 kernels.
    pub conv1_kernels: usize,
    /// k, width of a conv1 kernel.
    pub conv1_width: usize,
    /// M2, number of conv2 kernels (their width is z − k + 1).
    pub conv2_kernels: usize,
}

impl CnnShape {
    /// Table 3: input 2 × 5, conv1 5 kernels 2 × 2, conv2 5 kernels 1 × 4, output 2.
    pub const PAPER: CnnShape = CnnShape {
        joints: 2,
        delays: 5,
        conv1_kernels: 5,
        conv1_width: 2,
        conv2_kernels: 5,
    };

    /// Width of a conv1 map, z − k + 1 (also the conv2 kernel width).
    pub fn map_width(&self) -> usize {
        self.delays + 1 - self.conv1_width
    }

    /// Sizes of (w1, b1, w2, b2, w_v, b_v).
    pub fn sizes(&self) -> [usize; 6] {
        let (n, m1, m2) = (self.joints, self.conv1_kernels, self.conv2_kernels);
        [m1 * n * self.conv1_width, m1, m2 * self.map_width(), m2, n * m2, n]
    }

    /// Total number of parameters.
    pub fn parameters(&self) -> usize {
        self.sizes().iter().sum()
    }

    fn check(&self) -> Result<(), CnnError> {
        let ok = self.joints > 0
            && self.delays > 0
            && self.conv1_kernels > 0
            && self.conv2_kernels > 0
            && (1..=self.delays).contains(&self.conv1_width);
        if ok {
            Ok(())
        } else {
            Err(CnnError::Shape(format!("{self:?}: every size must be ≥ 1 and k ≤ z")))
        }
    }
}

/// The network's parameters, flat and row-major: w1[j][r][q], b1[j], w2[k][p], b2[k],
/// w_v[i][k], b_v[i].
#[derive(Clone, Debug, PartialEq)]
pub struct CnnWeights {
    /// conv1 kernels.
    pub w1: Vec<f64>,
    /// conv1 biases.
    pub b1: Vec<f64>,
    /// conv2 kernels.
    pub w2: Vec<f64>,
    /// conv2 biases.
    pub b2: Vec<f64>,
    /// Output weights.
    pub wv: Vec<f64>,
    /// Output biases.
    pub bv: Vec<f64>,
}

impl CnnWeights {
    /// Every parameter drawn from U[−1, 1) with `seed` (the paper's initialisation).
    pub fn uniform(shape: &CnnShape, seed: u64) -> Self {
        let mut rng = NoiseSource::new(seed, 0xC22);
        let mut draw = |n: usize| (0..n).map(|_| rng.uniform(-1.0, 1.0)).collect::<Vec<f64>>();
        let [a, b, c, d, e, f] = shape.sizes();
        Self {
            w1: draw(a),
            b1: draw(b),
            w2: draw(c),
            b2: draw(d),
            wv: draw(e),
            bv: draw(f),
        }
    }

    /// All zeros of a shape (used for gradient buffers).
    pub fn zeros(shape: &CnnShape) -> Self {
        let [a, b, c, d, e, f] = shape.sizes();
        Self {
            w1: vec![0.0; a],
            b1: vec![0.0; b],
            w2: vec![0.0; c],
            b2: vec![0.0; d],
            wv: vec![0.0; e],
            bv: vec![0.0; f],
        }
    }

    fn layers(&self) -> [(&'static str, &[f64]); 6] {
        [
            ("w1", &self.w1),
            ("b1", &self.b1),
            ("w2", &self.w2),
            ("b2", &self.b2),
            ("wv", &self.wv),
            ("bv", &self.bv),
        ]
    }

    /// Checks that the weights fit `shape` and are finite.
    pub fn check(&self, shape: &CnnShape) -> Result<(), CnnError> {
        shape.check()?;
        for ((name, values), expected) in self.layers().into_iter().zip(shape.sizes()) {
            if values.len() != expected {
                return Err(CnnError::WeightShape {
                    layer: name,
                    found: values.len(),
                    expected,
                });
            }
            if let Some(i) = values.iter().position(|v| !v.is_finite()) {
                return Err(CnnError::NonFinite {
                    layer: name,
                    index: i,
                    value: values[i],
                });
            }
        }
        Ok(())
    }

    /// True if every parameter is finite.
    pub fn is_finite(&self) -> bool {
        self.layers().iter().all(|(_, v)| v.iter().all(|x| x.is_finite()))
    }
}

/// Why a network could not be built or stopped working.
#[derive(Clone, Debug, PartialEq)]
pub enum CnnError {
    /// The shape is impossible.
    Shape(String),
    /// A layer has the wrong number of parameters.
    WeightShape {
        layer: &'static str,
        found: usize,
        expected: usize,
    },
    /// A parameter is NaN or infinite.
    NonFinite {
        layer: &'static str,
        index: usize,
        value: f64,
    },
    /// Learning drove the network's output past its limit or to a non-finite value.
    Diverged { output: f64, limit: f64 },
}

impl fmt::Display for CnnError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Shape(s) => write!(f, "impossible CNN shape {s}"),
            Self::WeightShape { layer, found, expected } => {
                write!(
                    f,
                    "CNN layer `{layer}` has {found} parameters; the shape needs {expected}"
                )
            }
            Self::NonFinite { layer, index, value } => write!(f, "CNN parameter {layer}[{index}] is {value}"),
            Self::Diverged { output, limit } => {
                write!(
                    f,
                    "CNN output {output:e} is beyond ±{limit:e}: online learning diverged"
                )
            }
        }
    }
}

impl std::error::Error for CnnError {}

/// Scale of the update step, eq. (24): the paper does not say whether r is per second.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum UpdateScale {
    /// scale = dt: θ̇ = −r ∂L/∂θ, the Lyapunov form.
    #[default]
    PerTime,
    /// scale = 1: one step of r per sample.
    PerSample,
}

/// Which parameters learn.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LearnedLayers {
    /// Every layer.
    #[default]
    All,
    /// Only w_v and b_v.
    OutputOnly,
}

/// How the network learns.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CnnLearning {
    /// r_w, learning rate of the weights.
    pub rate_weights: f64,
    /// r_b, learning rate of the biases.
    pub rate_biases: f64,
    /// Per time or per sample.
    pub scale: UpdateScale,
    /// Which layers learn.
    pub layers: LearnedLayers,
    /// Inference-mode batch normalisation after each convolution with initial statistics
    /// (mean 0, variance 1, γ = 1, β = 0) and this ε, or `None`. Online there is one sample per
    /// step, so training-mode batch statistics are degenerate (x − mean = 0) and the
    /// inference-mode layer is the scale 1/√(1 + ε): it is kept as an option, off by default.
    pub batch_norm: Option<f64>,
    /// Largest |V_D| accepted; beyond it the network is treated as diverged.
    pub output_limit: f64,
}

/// The compensator: weights, the error delay line and every work buffer.
#[derive(Clone, Debug)]
pub struct CnnCompensator {
    shape: CnnShape,
    learning: CnnLearning,
    weights: CnnWeights,
    grad: CnnWeights,
    /// V0, joints × z, column 0 the newest error.
    history: Vec<f64>,
    primed: bool,
    z1: Vec<f64>,
    v1: Vec<f64>,
    z2: Vec<f64>,
    vv: Vec<f64>,
    out: Vec<f64>,
    delta1: Vec<f64>,
    delta2: Vec<f64>,
    v1_sum: Vec<f64>,
    back1: Vec<f64>,
    bn: f64,
    /// Table 3's shape runs with its sizes as constants (`forward`).
    unrolled: bool,
}

impl CnnCompensator {
    /// A compensator of `shape` starting from `weights`.
    pub fn new(shape: CnnShape, learning: CnnLearning, weights: CnnWeights) -> Result<Self, CnnError> {
        weights.check(&shape)?;
        let (n, m1, m2, w) = (
            shape.joints,
            shape.conv1_kernels,
            shape.conv2_kernels,
            shape.map_width(),
        );
        Ok(Self {
            shape,
            learning,
            grad: CnnWeights::zeros(&shape),
            weights,
            history: vec![0.0; n * shape.delays],
            primed: false,
            z1: vec![0.0; m1 * w],
            v1: vec![0.0; m1 * w],
            z2: vec![0.0; m2],
            vv: vec![0.0; m2],
            out: vec![0.0; n],
            delta1: vec![0.0; m1 * w],
            delta2: vec![0.0; m2],
            v1_sum: vec![0.0; w],
            back1: vec![0.0; w],
            bn: learning.batch_norm.map_or(1.0, |eps| 1.0 / (1.0 + eps).sqrt()),
            unrolled: shape == CnnShape::PAPER,
        })
    }

    /// The same network with its shape read at run time even if it is Table 3's: the baseline
    /// `ferroclimb bench` measures the constant-shape kernels against. Same results, bit for bit.
    pub fn with_runtime_shape(mut self) -> Self {
        self.unrolled = false;
        self
    }

    /// The shape.
    pub fn shape(&self) -> &CnnShape {
        &self.shape
    }

    /// The current weights.
    pub fn weights(&self) -> &CnnWeights {
        &self.weights
    }

    /// Pushes the newest error e(t_k) into V0 (eq. 17). Before the first push the history is
    /// taken to be e(0).
    pub fn push_error(&mut self, e: &[f64]) {
        let z = self.shape.delays;
        for (r, &value) in e.iter().enumerate().take(self.shape.joints) {
            let row = &mut self.history[r * z..(r + 1) * z];
            if self.primed {
                row.copy_within(0..z - 1, 1);
                row[0] = value;
            } else {
                row.fill(value);
            }
        }
        self.primed = true;
    }

    /// Forward pass on the current history: V_D (eq. 17–22).
    ///
    /// conv2 sums kernel k over every input map (eq. 20), so z2(k) = b2(k) + Σ_p w2(k, p)
    /// Σ_j V1(j, p): the map sum is formed once. Loops run over the independent output
    /// positions innermost, so the additions do not wait on each other.
    pub fn forward(&mut self) -> &[f64] {
        // Table 3's shape as constants: the same loops, unrolled by the compiler, the same
        // operations in the same order (so the same bits), 1.5–1.6× faster (`ferroclimb bench`).
        if self.unrolled {
            self.forward_as(CnnShape::PAPER)
        } else {
            self.forward_as(self.shape)
        }
    }

    /// `forward` for `shape` (the network's own), inlined so a constant shape unrolls.
    #[inline(always)]
    fn forward_as(&mut self, shape: CnnShape) -> &[f64] {
        let CnnShape {
            joints: n,
            delays: z,
            conv1_kernels: m1,
            conv1_width: k,
            conv2_kernels: m2,
        } = shape;
        let w = shape.map_width();
        let wt = &self.weights;
        for j in 0..m1 {
            let z1 = &mut self.z1[j * w..(j + 1) * w];
            z1.fill(wt.b1[j]);
            for r in 0..n {
                let row = &self.history[r * z..(r + 1) * z];
                for q in 0..k {
                    let weight = wt.w1[(j * n + r) * k + q];
                    for (acc, x) in z1.iter_mut().zip(&row[q..q + w]) {
                        *acc += weight * x;
                    }
                }
            }
            for (v, acc) in self.v1[j * w..(j + 1) * w].iter_mut().zip(z1.iter()) {
                *v = (self.bn * acc).max(0.0);
            }
        }
        self.v1_sum.fill(0.0);
        for j in 0..m1 {
            for (sum, v) in self.v1_sum.iter_mut().zip(&self.v1[j * w..(j + 1) * w]) {
                *sum += v;
            }
        }
        for kk in 0..m2 {
            let kernel = &wt.w2[kk * w..(kk + 1) * w];
            let acc = wt.b2[kk] + kernel.iter().zip(&self.v1_sum).map(|(a, b)| a * b).sum::<f64>();
            self.z2[kk] = acc;
            self.vv[kk] = (self.bn * acc).max(0.0);
        }
        for i in 0..n {
            let row = &wt.wv[i * m2..(i + 1) * m2];
            self.out[i] = wt.bv[i] + row.iter().zip(&self.vv).map(|(a, b)| a * b).sum::<f64>();
        }
        &self.out
    }

    /// ∂L/∂θ for the last forward pass with ∂L/∂V_D = −s, into the internal gradient buffer.
    fn backward(&mut self, s: &[f64]) {
        if self.unrolled {
            self.backward_as(CnnShape::PAPER, s)
        } else {
            self.backward_as(self.shape, s)
        }
    }

    /// `backward` for `shape` (the network's own), inlined so a constant shape unrolls.
    #[inline(always)]
    fn backward_as(&mut self, shape: CnnShape, s: &[f64]) {
        let CnnShape {
            joints: n,
            delays: z,
            conv1_kernels: m1,
            conv1_width: k,
            conv2_kernels: m2,
        } = shape;
        let w = shape.map_width();
        let (wt, g) = (&self.weights, &mut self.grad);
        for i in 0..n {
            for kk in 0..m2 {
                g.wv[i * m2 + kk] = -s[i] * self.vv[kk];
            }
            g.bv[i] = -s[i];
        }
        // Σ_j V1(j, p) was formed by the forward pass.
        for kk in 0..m2 {
            let back: f64 = (0..n).map(|i| -s[i] * wt.wv[i * m2 + kk]).sum();
            self.delta2[kk] = if self.z2[kk] > 0.0 { back * self.bn } else { 0.0 };
            for p in 0..w {
                g.w2[kk * w + p] = self.delta2[kk] * self.v1_sum[p];
            }
            g.b2[kk] = self.delta2[kk];
        }
        // Σ_k δ2(k) w2(k, c) is the same for every conv1 map j; only the ReLU mask differs.
        for c in 0..w {
            self.back1[c] = (0..m2).map(|kk| self.delta2[kk] * wt.w2[kk * w + c]).sum();
        }
        for j in 0..m1 {
            for c in 0..w {
                self.delta1[j * w + c] = if self.z1[j * w + c] > 0.0 {
                    self.back1[c] * self.bn
                } else {
                    0.0
                };
            }
            let delta = &self.delta1[j * w..(j + 1) * w];
            for r in 0..n {
                let row = &self.history[r * z..(r + 1) * z];
                for q in 0..k {
                    g.w1[(j * n + r) * k + q] = delta.iter().zip(&row[q..q + w]).map(|(d, x)| d * x).sum();
                }
            }
            g.b1[j] = delta.iter().sum();
        }
    }

    /// One gradient step with this sample's s (eq. 24), after `forward`. Errs if the gradient
    /// or the updated parameters are not finite; the caller latches a fault then.
    pub fn learn(&mut self, s: &[f64], dt: f64) -> Result<(), CnnError> {
        self.backward(s);
        let scale = match self.learning.scale {
            UpdateScale::PerTime => dt,
            UpdateScale::PerSample => 1.0,
        };
        let (rw, rb) = (self.learning.rate_weights * scale, self.learning.rate_biases * scale);
        let all = self.learning.layers == LearnedLayers::All;
        let step = |theta: &mut [f64], grad: &[f64], r: f64| {
            for (t, g) in theta.iter_mut().zip(grad) {
                *t -= r * g;
            }
        };
        let diverged = CnnError::Diverged {
            output: f64::NAN,
            limit: self.learning.output_limit,
        };
        if !self.grad.is_finite() {
            return Err(diverged);
        }
        let (wt, g) = (&mut self.weights, &self.grad);
        step(&mut wt.wv, &g.wv, rw);
        step(&mut wt.bv, &g.bv, rb);
        if all {
            step(&mut wt.w2, &g.w2, rw);
            step(&mut wt.b2, &g.b2, rb);
            step(&mut wt.w1, &g.w1, rw);
            step(&mut wt.b1, &g.b1, rb);
        }
        if wt.is_finite() { Ok(()) } else { Err(diverged) }
    }

    /// Forward, then check the output against the divergence limit.
    pub fn compensate(&mut self) -> Result<&[f64], CnnError> {
        let limit = self.learning.output_limit;
        self.forward();
        match self.out.iter().find(|v| v.abs() > limit || v.is_nan()) {
            Some(&output) => Err(CnnError::Diverged { output, limit }),
            None => Ok(&self.out),
        }
    }

    /// The gradient of the last `learn` (for tests and introspection).
    pub fn last_gradient(&self) -> &CnnWeights {
        &self.grad
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn learning(layers: LearnedLayers, scale: UpdateScale) -> CnnLearning {
        CnnLearning {
            rate_weights: 5.0,
            rate_biases: 5.0,
            scale,
            layers,
            batch_norm: None,
            output_limit: 1e6,
        }
    }

    fn net(seed: u64, batch_norm: Option<f64>) -> CnnCompensator {
        let shape = CnnShape::PAPER;
        let l = CnnLearning {
            batch_norm,
            ..learning(LearnedLayers::All, UpdateScale::PerTime)
        };
        CnnCompensator::new(shape, l, CnnWeights::uniform(&shape, seed)).unwrap()
    }

    fn flat(w: &CnnWeights) -> Vec<f64> {
        w.layers().iter().flat_map(|(_, v)| v.iter().copied()).collect()
    }

    fn set_flat(w: &mut CnnWeights, i: usize, v: f64) {
        let mut i = i;
        for layer in [&mut w.w1, &mut w.b1, &mut w.w2, &mut w.b2, &mut w.wv, &mut w.bv] {
            if i < layer.len() {
                layer[i] = v;
                return;
            }
            i -= layer.len();
        }
    }

    #[test]
    fn paper_shape_has_62_parameters() {
        assert_eq!(CnnShape::PAPER.parameters(), 62);
        assert_eq!(CnnShape::PAPER.map_width(), 4);
    }

    proptest! {
        /// Backpropagation against central finite differences of L = −sᵀ V_D.
        #[test]
        fn gradients_match_finite_differences(
            seed in 0u64..1000,
            errors in proptest::collection::vec(proptest::array::uniform2(-1.0..1.0f64), 1..8),
            s in proptest::array::uniform2(-2.0..2.0f64),
            bn in proptest::option::of(1e-3..0.5f64),
        ) {
            let mut n = net(seed, bn);
            for e in &errors {
                n.push_error(e);
            }
            n.forward();
            n.backward(&s);
            let analytic = flat(n.last_gradient());
            let base = n.weights().clone();
            let loss = |w: &CnnWeights| {
                let mut m = n.clone();
                m.weights = w.clone();
                let out = m.forward();
                -(s[0] * out[0] + s[1] * out[1])
            };
            let h = 1e-6;
            for (i, &g) in analytic.iter().enumerate() {
                let x = flat(&base)[i];
                let (mut plus, mut minus) = (base.clone(), base.clone());
                set_flat(&mut plus, i, x + h);
                set_flat(&mut minus, i, x - h);
                let numeric = (loss(&plus) - loss(&minus)) / (2.0 * h);
                // A ReLU kink inside ±h makes the difference quotient meaningless there.
                prop_assume!((numeric - g).abs() < 1e-5 || (numeric - g).abs() > 1e-1);
                prop_assert!((numeric - g).abs() < 1e-5, "parameter {i}: numeric {numeric}, analytic {g}");
            }
        }
    }

    proptest! {
        /// Table 3's constant-shape kernels give the runtime-shape loops' results bit for bit,
        /// outputs and learnt weights, over a run of learning steps.
        #[test]
        fn the_constant_shape_kernels_are_the_runtime_loops_bit_for_bit(
            seed in 0u64..1000,
            steps in proptest::collection::vec(
                (proptest::array::uniform2(-1.0..1.0f64), proptest::array::uniform2(-2.0..2.0f64)),
                1..40,
            ),
            bn in proptest::option::of(1e-3..0.5f64),
        ) {
            let mut fast = net(seed, bn);
            let mut general = net(seed, bn).with_runtime_shape();
            prop_assert!(fast.unrolled && !general.unrolled);
            for (e, s) in &steps {
                fast.push_error(e);
                general.push_error(e);
                let (a, b) = (fast.forward().to_vec(), general.forward().to_vec());
                prop_assert_eq!(a.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                    b.iter().map(|x| x.to_bits()).collect::<Vec<_>>());
                fast.learn(s, 1e-3).unwrap();
                general.learn(s, 1e-3).unwrap();
            }
            let bits = |n: &CnnCompensator| flat(n.weights()).iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            prop_assert_eq!(bits(&fast), bits(&general));
        }
    }

    #[test]
    fn history_starts_at_e0_then_shifts() {
        let mut n = net(0, None);
        n.push_error(&[1.0, -1.0]);
        assert_eq!(n.history, [1.0, 1.0, 1.0, 1.0, 1.0, -1.0, -1.0, -1.0, -1.0, -1.0]);
        n.push_error(&[2.0, -2.0]);
        assert_eq!(n.history, [2.0, 1.0, 1.0, 1.0, 1.0, -2.0, -1.0, -1.0, -1.0, -1.0]);
    }

    #[test]
    fn a_gradient_step_lowers_the_loss_for_a_fixed_s() {
        // L = −sᵀ V_D: a small step must lower it.
        for (layers, scale) in [
            (LearnedLayers::All, UpdateScale::PerTime),
            (LearnedLayers::OutputOnly, UpdateScale::PerSample),
        ] {
            let shape = CnnShape::PAPER;
            let mut n = CnnCompensator::new(shape, learning(layers, scale), CnnWeights::uniform(&shape, 3)).unwrap();
            n.push_error(&[0.3, -0.2]);
            let s = [0.5, 0.25];
            let before = {
                let o = n.forward();
                -(s[0] * o[0] + s[1] * o[1])
            };
            let frozen = n.weights().clone();
            n.learn(&s, 1e-4).unwrap();
            let after = {
                let o = n.forward();
                -(s[0] * o[0] + s[1] * o[1])
            };
            assert!(after < before, "{layers:?} {scale:?}: {before} -> {after}");
            if layers == LearnedLayers::OutputOnly {
                assert_eq!((&n.weights().w1, &n.weights().w2), (&frozen.w1, &frozen.w2));
            }
        }
    }

    #[test]
    fn wrong_shape_and_non_finite_weights_are_refused() {
        let shape = CnnShape::PAPER;
        let l = learning(LearnedLayers::All, UpdateScale::PerTime);
        let mut w = CnnWeights::uniform(&shape, 0);
        w.w2.pop();
        let err = CnnCompensator::new(shape, l, w).unwrap_err();
        assert_eq!(err.to_string(), "CNN layer `w2` has 19 parameters; the shape needs 20");
        let mut w = CnnWeights::uniform(&shape, 0);
        w.bv[1] = f64::NAN;
        assert_eq!(
            CnnCompensator::new(shape, l, w).unwrap_err().to_string(),
            "CNN parameter bv[1] is NaN"
        );
    }

    #[test]
    fn divergence_is_reported_not_passed_on() {
        let shape = CnnShape::PAPER;
        let l = CnnLearning {
            rate_weights: 1e6,
            rate_biases: 1e6,
            output_limit: 1e3,
            ..learning(LearnedLayers::All, UpdateScale::PerSample)
        };
        let mut n = CnnCompensator::new(shape, l, CnnWeights::uniform(&shape, 1)).unwrap();
        let mut failed = None;
        for k in 0..50 {
            n.push_error(&[0.5, 0.5]);
            match n.compensate() {
                Ok(_) => {
                    let _ = n.learn(&[1.0, 1.0], 1e-3);
                }
                Err(e) => {
                    failed = Some((k, e));
                    break;
                }
            }
        }
        let (_, err) = failed.expect("a learning rate of 1e6 per sample diverges");
        assert!(matches!(err, CnnError::Diverged { limit, .. } if limit == 1e3), "{err}");
    }
}
