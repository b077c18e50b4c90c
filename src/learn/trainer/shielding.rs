//! The trainer's side of training through a safety filter: handing the filter the online
//! predictor, and refitting that predictor on buffer D as the run goes (the paper's
//! Algorithm 1). The rollouts that execute through the filter are in `collect`.

use std::time::Instant;

use super::{ShieldProgress, Trainer};
use crate::error::{Error, Result};
use crate::learn::filter::ActionFilter;
use crate::learn::predictor_train::train_predictor_from;

impl<const O: usize, const A: usize, const S: usize> Trainer<O, A, S> {
    /// Rollouts execute through `filter` (requires `cfg.shield`).
    pub fn set_filter(&mut self, filter: Box<dyn ActionFilter>) -> Result<()> {
        if self.cfg.shield.is_none() {
            return Err(Error::Config(
                "a training filter needs MappoConfig.shield".into(),
            ));
        }
        let mut filter = filter;
        let envs = filter.envs().len();
        if envs != self.cfg.n_envs {
            return Err(Error::Config(format!(
                "the training filter has {envs} env filters for {} envs",
                self.cfg.n_envs
            )));
        }
        self.filter = Some(filter);
        self.push_model_to_filter()
    }

    /// Gives the filter the current online predictor, if there is one.
    pub(super) fn push_model_to_filter(&mut self) -> Result<()> {
        let model = self
            .progress
            .shield
            .as_ref()
            .and_then(|s| s.predictor.as_ref());
        if let (Some(f), Some(p)) = (self.filter.as_mut(), model) {
            f.set_model(p)?;
        }
        Ok(())
    }

    /// Refits the online predictor on buffer D after iteration 1 and every `refit_every`
    /// iterations; returns the seconds it took (0 when it was not time).
    pub(super) fn maybe_refit(&mut self) -> Result<f64> {
        let Some(sh) = self.cfg.shield.clone() else {
            return Ok(0.0);
        };
        let it = self.progress.iteration;
        let due = it == 1 || (it > 0 && it.is_multiple_of(sh.refit_every));
        if !due || self.transitions.is_empty() {
            return Ok(0.0);
        }
        let start = Instant::now();
        let mut pcfg = sh.predictor.clone();
        pcfg.seed = self
            .progress
            .seed
            .wrapping_mul(0x9e37_79b9)
            .wrapping_add(it as u64);
        let last = self
            .progress
            .shield
            .as_ref()
            .and_then(|s| s.predictor.as_ref());
        let warm = sh.warm_refit_epochs.zip(last);
        if let Some((epochs, _)) = warm {
            pcfg.epochs = epochs;
        }
        let fit = train_predictor_from(
            std::slice::from_ref(&self.transitions),
            &pcfg,
            warm.map(|(_, p)| p),
            &mut |_| {},
        )?;
        let best = fit
            .curve
            .iter()
            .find(|e| e.epoch == fit.best_epoch)
            .map(|e| e.val_velocity_rmse);
        let progress = self
            .progress
            .shield
            .get_or_insert_with(ShieldProgress::default);
        let mut predictor = fit.predictor;
        // The training summary carries wall-clock seconds: drop them, so that the checkpoint
        // (which holds this predictor) is the same however fast the machine ran.
        if let Ok(mut v) = serde_json::from_str::<serde_json::Value>(&predictor.training) {
            if let Some(o) = v.as_object_mut() {
                o.remove("seconds");
            }
            predictor.training = v.to_string();
        }
        progress.predictor = Some(predictor);
        progress.fits += 1;
        progress.fitted_at = it;
        progress.val_velocity_rmse = best;
        self.push_model_to_filter()?;
        Ok(start.elapsed().as_secs_f64())
    }
}
