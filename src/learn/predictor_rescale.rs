//! A fitted predictor re-expressed in another input and output scaling, the same function.
//!
//! A warm-started refit starts from the last predictor's weights, but standardises the new
//! buffer with the new buffer's means and deviations. Rather than keep stale statistics (the
//! policy's states drift as it learns), the first and last layers absorb the change:
//!
//! - inputs: `x̂_old = (σ_new x̂_new + μ_new − μ_old) / σ_old`, so `W1' = W1 diag(σ_new / σ_old)`
//!   and `b1' = b1 + W1 ((μ_new − μ_old) / σ_old)`;
//! - outputs: `raw = μ_old + σ_old ŷ_old` and `ŷ_new = (raw − μ_new) / σ_new`, so
//!   `W3' = diag(σ_old / σ_new) W3` and `b3' = (σ_old b3 + μ_old − μ_new) / σ_new`.
//!
//! The rescaled network maps raw `(s, a)` to the same raw `(s' − s, v)` up to rounding; the
//! refit's gradient steps then start from what the filter already planned with.

use super::predictor::{DenseLayer, Predictor};
use crate::error::{Error, Result};

/// Standardisation of the predictor's features and targets (the fields of [`Predictor`]).
pub(crate) struct Standardisation<'a> {
    pub(crate) input_mean: &'a [f64],
    pub(crate) input_std: &'a [f64],
    pub(crate) output_mean: &'a [f64],
    pub(crate) output_std: &'a [f64],
}

/// `p`'s layers in the scaling `to`: the same raw-unit function, as the module docs derive.
pub(crate) fn rescaled_layers(p: &Predictor, to: &Standardisation) -> Result<Vec<DenseLayer>> {
    let (Some(first), Some(last)) = (p.layers.first(), p.layers.last()) else {
        return Err(Error::Config(
            "a warm start needs a predictor with layers".into(),
        ));
    };
    let shaped =
        |l: &DenseLayer| l.weight.len() == l.inputs * l.outputs && l.bias.len() == l.outputs;
    if p.layers.len() < 2
        || !p.layers.iter().all(shaped)
        || [to.input_mean, to.input_std, &p.input_mean, &p.input_std]
            .iter()
            .any(|v| v.len() != first.inputs)
        || [to.output_mean, to.output_std, &p.output_mean, &p.output_std]
            .iter()
            .any(|v| v.len() != last.outputs)
    {
        return Err(Error::Config(format!(
            "a warm start from a predictor of {} features and {} outputs does not fit this data",
            first.inputs, last.outputs
        )));
    }
    let mut layers = p.layers.clone();
    let n_in = first.inputs;
    let l1 = &mut layers[0];
    for o in 0..l1.outputs {
        let row = &mut l1.weight[o * n_in..(o + 1) * n_in];
        for (i, w) in row.iter_mut().enumerate() {
            l1.bias[o] += *w * (to.input_mean[i] - p.input_mean[i]) / p.input_std[i];
            *w *= to.input_std[i] / p.input_std[i];
        }
    }
    let l3 = layers.last_mut().expect("at least two layers");
    let h = l3.inputs;
    for j in 0..l3.outputs {
        let (s_old, s_new) = (p.output_std[j], to.output_std[j]);
        l3.weight[j * h..(j + 1) * h]
            .iter_mut()
            .for_each(|w| *w *= s_old / s_new);
        l3.bias[j] = (s_old * l3.bias[j] + p.output_mean[j] - to.output_mean[j]) / s_new;
    }
    Ok(layers)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::TaskId;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_layer(rng: &mut ChaCha8Rng, inputs: usize, outputs: usize) -> DenseLayer {
        DenseLayer {
            inputs,
            outputs,
            weight: (0..inputs * outputs)
                .map(|_| rng.gen_range(-0.5..0.5))
                .collect(),
            bias: (0..outputs).map(|_| rng.gen_range(-0.5..0.5)).collect(),
        }
    }

    fn positive(rng: &mut ChaCha8Rng, n: usize) -> Vec<f64> {
        (0..n).map(|_| rng.gen_range(0.2..3.0)).collect()
    }

    fn signed(rng: &mut ChaCha8Rng, n: usize) -> Vec<f64> {
        (0..n).map(|_| rng.gen_range(-2.0..2.0)).collect()
    }

    #[test]
    fn a_rescaled_predictor_predicts_what_the_original_does() {
        // The Swimmer's shapes: S 10, A 2 (F = 12 + 1 angle embedded twice), V 1.
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (f, h, o) = (13, 64, 11);
        let p = Predictor {
            task: TaskId::Swimmer2x1,
            state_dim: 10,
            action_dim: 2,
            velocity_dim: 1,
            angle_inputs: vec![2],
            layers: vec![
                random_layer(&mut rng, f, h),
                random_layer(&mut rng, h, h),
                random_layer(&mut rng, h, o),
            ],
            input_mean: signed(&mut rng, f),
            input_std: positive(&mut rng, f),
            output_mean: signed(&mut rng, o),
            output_std: positive(&mut rng, o),
            training: String::new(),
        };
        let (im, is, om, os) = (
            signed(&mut rng, f),
            positive(&mut rng, f),
            signed(&mut rng, o),
            positive(&mut rng, o),
        );
        let to = Standardisation {
            input_mean: &im,
            input_std: &is,
            output_mean: &om,
            output_std: &os,
        };
        let q = Predictor {
            layers: rescaled_layers(&p, &to).unwrap(),
            input_mean: im.clone(),
            input_std: is.clone(),
            output_mean: om.clone(),
            output_std: os.clone(),
            ..p.clone()
        };
        for _ in 0..20 {
            let s = signed(&mut rng, 10);
            let a = signed(&mut rng, 2);
            let (ps, pv) = p.predict(&s, &a).unwrap();
            let (qs, qv) = q.predict(&s, &a).unwrap();
            for (x, y) in ps.iter().chain(&pv).zip(qs.iter().chain(&qv)) {
                assert!((x - y).abs() <= 1e-9 * (1.0 + x.abs()), "{x} vs {y}");
            }
        }
        // A scaling of other dimensions is refused, not read out of bounds.
        let short = Standardisation {
            input_mean: &im[..3],
            ..to
        };
        assert!(rescaled_layers(&p, &short).is_err());
    }
}
