//! `tanh` for the predictor's training in f32, as a loop the compiler vectorises.
//!
//! dfdx's `Tanh` calls libm's scalar `tanhf` per entry (through `expm1f`): in a profile of
//! `train --shield` those two took 20 % of the run, all of it in the predictor's refits (the
//! policy's networks are ReLU). This is Eigen's `generic_fast_tanh_float`, the rational
//! approximation its and XLA's CPU kernels use: an odd degree-13 numerator over an even
//! degree-6 denominator on `[−7.9053, 7.9053]` (beyond which `tanh` is 1 in f32) and `x` itself
//! below 4e-4. Its error against f64's `tanh` is a few f32 units in the last place (the test below
//! holds it under 5e-7 absolute and 8 ulps), far below what the predictor's f32 training resolves. The
//! derivative is `1 − y²` of the output, as dfdx's own `Tanh` takes it.
//!
//! The op goes through dfdx's public tape API (`split_tape`, `add_backward_op`), so the
//! predictor stays a dfdx network: `(Linear, FastTanh)` blocks are a dfdx module like any other.

use dfdx::nn::{Module, NonMutableModule, ZeroSizedModule};
use dfdx::prelude::*;

/// Eigen's clamp: `tanh(±7.90531110763549805)` rounds to ±1 in f32.
const CLAMP: f32 = 7.905_311;
/// Below this `tanh(x)` is `x` in f32.
const TINY: f32 = 4e-4;
const ALPHA: [f32; 7] = [
    4.893_524_6e-3,
    6.372_619_3e-4,
    1.485_722_4e-5,
    5.122_297e-8,
    -8.604_672e-11,
    2.000_188e-13,
    -2.760_768_5e-16,
];
const BETA: [f32; 4] = [4.893_525e-3, 2.268_434_6e-3, 1.185_347e-4, 1.198_258_4e-6];

/// `tanh(x)` to a few f32 units in the last place, without a branch the compiler cannot turn
/// into a select.
#[inline(always)]
pub fn tanh_f32(x: f32) -> f32 {
    let c = x.clamp(-CLAMP, CLAMP);
    let x2 = c * c;
    let mut p = ALPHA[6];
    for a in ALPHA[..6].iter().rev() {
        p = p * x2 + a;
    }
    let p = p * c;
    let q = ((BETA[3] * x2 + BETA[2]) * x2 + BETA[1]) * x2 + BETA[0];
    if x.abs() < TINY { x } else { p / q }
}

fn tanh_all(x: &[f32]) -> Vec<f32> {
    x.iter().map(|&v| tanh_f32(v)).collect()
}

/// `y = tanh(x)` entrywise, with `∂x += ∂y · (1 − y²)` on the tape.
pub fn fast_tanh<S: Shape, T: Tape<f32, Cpu>>(x: Tensor<S, f32, Cpu, T>) -> Tensor<S, f32, Cpu, T> {
    let (x, mut tape) = x.split_tape();
    // The input is a layer's fresh output, stored in its logical order: its physical data (one
    // memcpy) is what `as_vec` gives element by element through dfdx's index iterator, which took
    // a tenth of a predictor refit (checked in debug builds).
    let mut xs = vec![0.0; x.shape().num_elements()];
    x.copy_into(&mut xs);
    debug_assert!(xs == x.as_vec(), "fast_tanh needs a contiguous input");
    let values = tanh_all(&xs);
    let y = x.device().tensor_from_vec(values.clone(), *x.shape());
    if T::OWNS_TAPE {
        let (x_id, y_id) = (x.clone(), y.clone());
        // The backward pass reads the outputs kept here rather than the tensor back.
        tape.add_backward_op(move |grads| {
            let grad_y = grads.get_or_alloc_mut(&y_id)?.to_vec();
            let grad_x = grads.get_or_alloc_mut(&x_id)?;
            for ((gx, gy), y) in grad_x.iter_mut().zip(grad_y).zip(&values) {
                *gx += gy * (1.0 - y * y);
            }
            Ok(())
        });
    }
    y.put_tape(tape)
}

/// The activation module: [`fast_tanh`] in place of dfdx's `Tanh`.
#[derive(Default, Debug, Clone, Copy)]
pub struct FastTanh;

impl ZeroSizedModule for FastTanh {}
impl NonMutableModule for FastTanh {}

impl<S: Shape, T: Tape<f32, Cpu>> Module<Tensor<S, f32, Cpu, T>> for FastTanh {
    type Output = Tensor<S, f32, Cpu, T>;
    type Error = <Cpu as HasErr>::Err;

    fn try_forward(&self, input: Tensor<S, f32, Cpu, T>) -> Result<Self::Output, Self::Error> {
        Ok(fast_tanh(input))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tanh_f32_is_tanh_to_a_few_ulps_everywhere() {
        let (mut worst, mut worst_ulps) = (0.0f64, 0.0f64);
        let mut x = -12.0f64;
        while x <= 12.0 {
            let exact = (x as f32 as f64).tanh();
            let err = (tanh_f32(x as f32) as f64 - exact).abs();
            let ulp =
                f32::EPSILON as f64 * (exact.abs() as f32 as f64).max(f32::MIN_POSITIVE as f64);
            worst = worst.max(err);
            worst_ulps = worst_ulps.max(err / ulp);
            x += 1.3e-4;
        }
        eprintln!("largest error {worst:e} ({worst_ulps:.1} ulp)");
        assert!(
            worst < 5e-7 && worst_ulps < 8.0,
            "largest error {worst:e} ({worst_ulps} ulp)"
        );
        assert_eq!(tanh_f32(0.0), 0.0);
        assert_eq!(tanh_f32(1e-5), 1e-5);
        assert_eq!(tanh_f32(f32::INFINITY), 1.0);
        assert_eq!(tanh_f32(f32::NEG_INFINITY), -1.0);
        assert!(tanh_f32(f32::NAN).is_nan());
    }

    #[test]
    fn the_gradient_is_one_minus_y_squared() {
        let dev = Cpu::default();
        let xs = vec![-3.0f32, -0.5, 0.0, 0.2, 1.7, 9.0];
        let x = dev.tensor_from_vec(xs.clone(), (6,));
        let y = fast_tanh(x.leaky_trace());
        let values = y.as_vec();
        let grads = y.sum().backward();
        for ((g, y), x) in grads.get(&x).as_vec().iter().zip(&values).zip(&xs) {
            assert_eq!(*g, 1.0 - y * y, "at {x}");
            assert!((*y as f64 - (*x as f64).tanh()).abs() < 3e-7);
        }
    }
}
