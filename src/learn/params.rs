//! Parameters as flat vectors: reading and writing a dfdx model's tensors, its gradients, Adam
//! and global-norm gradient clipping.
//!
//! dfdx 0.13's `Adam` keeps its moments private (keyed by tensor ids that change on reload), so a
//! checkpoint could not restore it and a resumed run would differ. This Adam works on the flat
//! parameter vector in dfdx's visiting order, which makes its state plain data. The update rule is
//! PyTorch's (`p -= lr · m̂ / (√v̂ + ε)`), the one SafePO runs.

use dfdx::nn::tensor_collection::{
    RecursiveWalker, TensorCollection, TensorOptions, TensorVisitor, ViewTensorMut, ViewTensorRef,
};
use dfdx::prelude::*;
use serde::{Deserialize, Serialize};

use super::nets::Dev;

struct Reader<'a>(&'a mut Vec<f32>);
impl TensorVisitor<f32, Dev> for Reader<'_> {
    type Viewer = ViewTensorRef;
    type Err = <Dev as HasErr>::Err;
    type E2 = f32;
    type D2 = Dev;
    fn visit<S: Shape>(
        &mut self,
        _: TensorOptions<S, f32, Dev>,
        t: &Tensor<S, f32, Dev>,
    ) -> Result<Option<Tensor<S, f32, Dev>>, Self::Err> {
        // A parameter's storage is contiguous in its logical order, so its physical data (one
        // memcpy) is what `as_vec` would give element by element through dfdx's index iterator
        // (which took a tenth of a predictor refit).
        let start = self.0.len();
        self.0.resize(start + t.shape().num_elements(), 0.0);
        t.copy_into(&mut self.0[start..]);
        Ok(None)
    }
}

struct Writer<'a> {
    src: &'a [f32],
    at: usize,
}
impl TensorVisitor<f32, Dev> for Writer<'_> {
    type Viewer = ViewTensorMut;
    type Err = <Dev as HasErr>::Err;
    type E2 = f32;
    type D2 = Dev;
    fn visit<S: Shape>(
        &mut self,
        _: TensorOptions<S, f32, Dev>,
        t: &mut Tensor<S, f32, Dev>,
    ) -> Result<Option<Tensor<S, f32, Dev>>, Self::Err> {
        let n = t.shape().num_elements();
        t.copy_from(&self.src[self.at..self.at + n]);
        self.at += n;
        Ok(None)
    }
}

struct GradReader<'a> {
    grads: &'a mut Gradients<f32, Dev>,
    out: &'a mut Vec<f32>,
}
impl TensorVisitor<f32, Dev> for GradReader<'_> {
    type Viewer = ViewTensorRef;
    type Err = <Dev as HasErr>::Err;
    type E2 = f32;
    type D2 = Dev;
    fn visit<S: Shape>(
        &mut self,
        _: TensorOptions<S, f32, Dev>,
        t: &Tensor<S, f32, Dev>,
    ) -> Result<Option<Tensor<S, f32, Dev>>, Self::Err> {
        // A parameter the loss did not touch has a zero gradient.
        let g = self.grads.get_or_alloc_mut(t)?;
        self.out.extend_from_slice(g);
        Ok(None)
    }
}

/// All trainable values of `model`, in dfdx's visiting order.
pub fn read_params<M: TensorCollection<f32, Dev>>(model: &M) -> Vec<f32> {
    let mut out = Vec::new();
    M::iter_tensors(&mut RecursiveWalker {
        m: model,
        f: &mut Reader(&mut out),
    })
    .expect("reading CPU tensors cannot fail");
    out
}

/// Number of trainable values of a model.
pub fn param_count<M: TensorCollection<f32, Dev>>(model: &M) -> usize {
    read_params(model).len()
}

/// Overwrites all values of `model` from `src` (length must be [`param_count`]).
pub fn write_params<M: TensorCollection<f32, Dev>>(model: &mut M, src: &[f32]) {
    let mut w = Writer { src, at: 0 };
    M::iter_tensors(&mut RecursiveWalker {
        m: model,
        f: &mut w,
    })
    .expect("writing CPU tensors cannot fail");
    assert_eq!(w.at, src.len(), "parameter vector length mismatch");
}

/// The gradient of every parameter of `model`, flat, in the same order as [`read_params`].
pub fn read_grads<M: TensorCollection<f32, Dev>>(
    model: &M,
    grads: &mut Gradients<f32, Dev>,
) -> Vec<f32> {
    let mut out = Vec::new();
    M::iter_tensors(&mut RecursiveWalker {
        m: model,
        f: &mut GradReader {
            grads,
            out: &mut out,
        },
    })
    .expect("reading CPU gradients cannot fail");
    out
}

/// Scales `g` so that its L2 norm is at most `max_norm` (PyTorch's `clip_grad_norm_`, which also
/// adds 1e-6 to the norm); returns the norm before clipping.
pub fn clip_grad_norm(g: &mut [f32], max_norm: f64) -> f64 {
    let norm = g
        .iter()
        .map(|&x| (x as f64) * (x as f64))
        .sum::<f64>()
        .sqrt();
    let coef = max_norm / (norm + 1e-6);
    if coef < 1.0 {
        g.iter_mut().for_each(|x| *x = (*x as f64 * coef) as f32);
    }
    norm
}

/// Adam over a flat parameter vector; serialisable so checkpoints resume exactly.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Adam {
    pub lr: f64,
    pub eps: f64,
    pub beta1: f64,
    pub beta2: f64,
    /// Updates taken so far.
    pub t: u64,
    #[serde(skip)]
    pub m: Vec<f32>,
    #[serde(skip)]
    pub v: Vec<f32>,
}

impl Adam {
    pub fn new(n_params: usize, lr: f64, eps: f64) -> Self {
        Self {
            lr,
            eps,
            beta1: 0.9,
            beta2: 0.999,
            t: 0,
            m: vec![0.0; n_params],
            v: vec![0.0; n_params],
        }
    }

    /// One step: `params -= lr · m̂ / (√v̂ + ε)`.
    pub fn step(&mut self, params: &mut [f32], grads: &[f32]) {
        assert_eq!(params.len(), grads.len());
        assert_eq!(params.len(), self.m.len());
        self.t += 1;
        let (b1, b2) = (self.beta1, self.beta2);
        let c1 = 1.0 - b1.powi(self.t as i32);
        let c2 = 1.0 - b2.powi(self.t as i32);
        for i in 0..params.len() {
            let g = grads[i] as f64;
            let m = b1 * self.m[i] as f64 + (1.0 - b1) * g;
            let v = b2 * self.v[i] as f64 + (1.0 - b2) * g * g;
            self.m[i] = m as f32;
            self.v[i] = v as f32;
            let update = self.lr * (m / c1) / ((v / c2).sqrt() + self.eps);
            params[i] = (params[i] as f64 - update) as f32;
        }
    }
}

/// Gradient step on a model: read grads, clip, Adam, write back. Returns the pre-clip norm, or
/// `None` when a gradient is not finite (the model is left unchanged).
pub fn apply_gradients<M: TensorCollection<f32, Dev>>(
    model: &mut M,
    grads: &mut Gradients<f32, Dev>,
    adam: &mut Adam,
    max_grad_norm: f64,
) -> Option<f64> {
    let mut g = read_grads(model, grads);
    let norm = clip_grad_norm(&mut g, max_grad_norm);
    if !norm.is_finite() {
        return None;
    }
    let mut p = read_params(model);
    adam.step(&mut p, &g);
    write_params(model, &p);
    Some(norm)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn params_read_by_memcpy_are_the_logical_values_and_round_trip() {
        let dev = Dev::default();
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(7);
        let mut net = super::super::nets::build_mlp::<17, 3>(&dev, 0.01, &mut rng);
        let fast = read_params(&net);
        // dfdx's element-by-element reading, each layer's weight then its bias.
        let slow: Vec<f32> = [
            net.0.0.weight.as_vec(),
            net.0.0.bias.as_vec(),
            net.1.0.weight.as_vec(),
            net.1.0.bias.as_vec(),
            net.2.weight.as_vec(),
            net.2.bias.as_vec(),
        ]
        .concat();
        assert_eq!(fast.len(), param_count(&net));
        assert_eq!(
            fast.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            slow.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        let shifted: Vec<f32> = fast.iter().map(|v| v + 1.0).collect();
        write_params(&mut net, &shifted);
        assert_eq!(read_params(&net), shifted);
    }
}
