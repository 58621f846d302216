//! AdamW (decoupled weight decay, Loshchilov & Hutter) whose state can be saved and restored, so
//! that `--resume` continues a run exactly where it stopped. Candle's own AdamW keeps its moments
//! private; this one does the same arithmetic in the same order (a run is bit-for-bit the one
//! candle's optimizer gave) and names every moment after its variable.

use crate::{Error, Result};
use candle_core::backprop::GradStore;
use candle_core::{Device, Tensor, Var};
use std::collections::HashMap;
use std::path::Path;

/// The step counter's key in a saved state; moments are `m.NAME` and `v.NAME`.
const STEP: &str = "step";

#[derive(Clone, Copy, Debug)]
pub struct Params {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    pub weight_decay: f64,
}

impl Default for Params {
    /// PyTorch's defaults (and candle's).
    fn default() -> Params {
        Params { lr: 0.001, beta1: 0.9, beta2: 0.999, eps: 1e-8, weight_decay: 0.01 }
    }
}

struct Slot {
    name: String,
    var: Var,
    m: Var,
    v: Var,
}

pub struct AdamW {
    slots: Vec<Slot>,
    step: usize,
    pub params: Params,
}

impl AdamW {
    /// An optimizer over the named variables, its moments zero.
    pub fn new(vars: Vec<(String, Var)>, params: Params) -> Result<AdamW> {
        let slots = vars
            .into_iter()
            .map(|(name, var)| {
                let zeros = || Var::zeros(var.shape(), var.dtype(), var.device());
                Ok(Slot { m: zeros()?, v: zeros()?, name, var })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(AdamW { slots, step: 0, params })
    }

    /// The variables it updates, in the order given.
    pub fn vars(&self) -> impl Iterator<Item = &Var> + Clone {
        self.slots.iter().map(|s| &s.var)
    }

    /// One update of every variable that has a gradient in `grads`.
    pub fn step(&mut self, grads: &GradStore) -> Result<()> {
        self.step += 1;
        let Params { lr, beta1, beta2, eps, weight_decay } = self.params;
        let scale_m = 1.0 / (1.0 - beta1.powi(self.step as i32));
        let scale_v = 1.0 / (1.0 - beta2.powi(self.step as i32));
        for slot in &self.slots {
            let Some(g) = grads.get(slot.var.as_tensor()) else { continue };
            let m = ((slot.m.as_tensor() * beta1)? + (g * (1.0 - beta1))?)?;
            let v = ((slot.v.as_tensor() * beta2)? + (g.sqr()? * (1.0 - beta2))?)?;
            let decayed = (slot.var.as_tensor() * (1.0 - lr * weight_decay))?;
            let update = ((&m * scale_m)? / ((&v * scale_v)?.sqrt()? + eps)?)?;
            slot.var.set(&(decayed - (update * lr)?)?)?;
            slot.m.set(&m)?;
            slot.v.set(&v)?;
        }
        Ok(())
    }

    /// Writes the moments and the step counter to `path`.
    pub fn save(&self, path: &Path) -> Result<()> {
        let mut tensors: HashMap<String, Tensor> = HashMap::new();
        tensors.insert(STEP.into(), Tensor::new(&[self.step as u32], &Device::Cpu)?);
        for s in &self.slots {
            tensors.insert(format!("m.{}", s.name), s.m.as_tensor().clone());
            tensors.insert(format!("v.{}", s.name), s.v.as_tensor().clone());
        }
        candle_core::safetensors::save(&tensors, path).map_err(|e| Error::Invalid(format!("writing {}: {e}", path.display())))
    }

    /// Restores what [`AdamW::save`] wrote; every variable must find its two moments there.
    pub fn load(&mut self, path: &Path) -> Result<()> {
        if !path.exists() {
            return Err(Error::format(path, "file", "missing: without the optimizer's state the run cannot go on exactly"));
        }
        let device = self.slots.first().map_or(Device::Cpu, |s| s.var.device().clone());
        let tensors = candle_core::safetensors::load(path, &device).map_err(|e| Error::format(path, "file", e.to_string()))?;
        let get = |key: &str| tensors.get(key).ok_or_else(|| Error::format(path, key, "missing"));
        let step = get(STEP)?.to_vec1::<u32>().map_err(|e| Error::format(path, STEP, e.to_string()))?;
        self.step = *step.first().ok_or_else(|| Error::format(path, STEP, "empty"))? as usize;
        for s in &self.slots {
            for (prefix, moment) in [("m", &s.m), ("v", &s.v)] {
                let key = format!("{prefix}.{}", s.name);
                let saved = get(&key)?;
                if saved.shape() != moment.shape() {
                    return Err(Error::format(
                        path,
                        &key,
                        format!("shape {:?}, the model has {:?}", saved.dims(), moment.dims()),
                    ));
                }
                moment.set(saved)?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_nn::Optimizer;

    fn problem() -> (Var, Tensor) {
        let w = Var::from_vec(vec![0.5f32, -1.0, 2.0, 0.25], (2, 2), &Device::Cpu).unwrap();
        let x = Tensor::new(&[[1.0f32, 2.0], [-0.5, 3.0]], &Device::Cpu).unwrap();
        (w, x)
    }

    fn loss(w: &Var, x: &Tensor) -> GradStore {
        w.as_tensor().matmul(x).unwrap().sqr().unwrap().sum_all().unwrap().backward().unwrap()
    }

    #[test]
    fn steps_as_candles_adamw_does_and_resumes_exactly() {
        let params = Params { lr: 0.01, weight_decay: 0.1, ..Params::default() };
        let (theirs, x) = problem();
        let mut candle = candle_nn::AdamW::new(
            vec![theirs.clone()],
            candle_nn::ParamsAdamW { lr: params.lr, weight_decay: params.weight_decay, ..Default::default() },
        )
        .unwrap();
        let (ours, _) = problem();
        let mut opt = AdamW::new(vec![("w".into(), ours.clone())], params).unwrap();
        for _ in 0..3 {
            candle.step(&loss(&theirs, &x)).unwrap();
            opt.step(&loss(&ours, &x)).unwrap();
        }
        let values = |v: &Var| v.as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap();
        assert_eq!(values(&ours), values(&theirs));

        // Saved after three steps and restored into a fresh optimizer, the fourth step is the same.
        let path = std::env::temp_dir().join(format!("pd-adamw-{}.safetensors", std::process::id()));
        opt.save(&path).unwrap();
        let resumed = Var::from_tensor(ours.as_tensor()).unwrap();
        let mut again = AdamW::new(vec![("w".into(), resumed.clone())], params).unwrap();
        again.load(&path).unwrap();
        opt.step(&loss(&ours, &x)).unwrap();
        again.step(&loss(&resumed, &x)).unwrap();
        assert_eq!(values(&resumed), values(&ours));

        // A state for other variables is refused, naming the missing key.
        let mut other = AdamW::new(vec![("u".into(), problem().0)], params).unwrap();
        let err = other.load(&path).unwrap_err().to_string();
        assert!(err.contains("m.u"), "{err}");
        std::fs::remove_file(path).unwrap();
    }
}
