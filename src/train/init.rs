//! Seeded initialisation: each layer states how its weights start (see `model::blocks`), a
//! `VarBuilder` backend records those hints as the model is built, and [`reseed`] draws every
//! weight from its hint with one generator seeded by the run, in name order, so that training is
//! repeatable (candle's CPU generator cannot be seeded).

use crate::seeded::SeededRng;
use crate::{Error, Result};
use candle_core::{DType, Device, Shape, Tensor};
use candle_nn::var_builder::SimpleBackend;
use candle_nn::{Init, VarBuilder, VarMap};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

/// The hint of every weight, by name.
#[derive(Clone, Default)]
pub struct Hints(Arc<Mutex<BTreeMap<String, Init>>>);

/// A `VarMap` that remembers the hints its variables were made with.
struct Recorder {
    varmap: VarMap,
    hints: Hints,
}

impl SimpleBackend for Recorder {
    fn get(&self, s: Shape, name: &str, h: Init, dtype: DType, dev: &Device) -> candle_core::Result<Tensor> {
        self.hints.0.lock().expect("the hints are not poisoned").insert(name.to_string(), h);
        SimpleBackend::get(&self.varmap, s, name, h, dtype, dev)
    }

    fn get_unchecked(&self, name: &str, dtype: DType, dev: &Device) -> candle_core::Result<Tensor> {
        self.varmap.get_unchecked(name, dtype, dev)
    }

    fn contains_tensor(&self, name: &str) -> bool {
        self.varmap.contains_tensor(name)
    }
}

/// A builder over `varmap` whose hints land in the returned [`Hints`].
pub fn builder(varmap: &VarMap, device: &Device) -> (VarBuilder<'static>, Hints) {
    let hints = Hints::default();
    let recorder = Recorder { varmap: varmap.clone(), hints: hints.clone() };
    (VarBuilder::from_backend(Box::new(recorder), DType::F32, device.clone()), hints)
}

/// A builder over `varmap` in which the weights `trains` keeps are its variables and all others
/// plain tensors over the same values. A model built from it for a stage runs its frozen parts
/// as a loaded checkpoint runs them (the one-pass GRU, the convolution's taps, stacked layers),
/// and the backward pass stops at them instead of computing gradients no optimizer reads.
pub fn frozen_but(varmap: &VarMap, device: &Device, trains: impl Fn(&str) -> bool) -> VarBuilder<'static> {
    let data = varmap.data().lock().expect("the variable map is not poisoned");
    let tensors = data
        .iter()
        .map(|(name, var)| {
            let t = var.as_tensor();
            (name.clone(), if trains(name) { t.clone() } else { t.detach() })
        })
        .collect();
    VarBuilder::from_tensors(tensors, DType::F32, device)
}

/// Draws every variable of `varmap` from its hint, in name order, with a generator seeded by
/// `seed`; constants (layer norms) keep the values they were made with.
pub fn reseed(varmap: &VarMap, hints: &Hints, seed: u64) -> Result<()> {
    let mut rng = SeededRng::seed_from_u64(seed);
    let data = varmap.data().lock().expect("the variable map is not poisoned");
    let hints = hints.0.lock().expect("the hints are not poisoned");
    for (name, hint) in hints.iter() {
        let var = data.get(name).ok_or_else(|| Error::Invalid(format!("weight {name}: hinted but never made")))?;
        let n = var.elem_count();
        let values: Vec<f32> = match *hint {
            Init::Const(_) => continue,
            Init::Uniform { lo, up } => (0..n).map(|_| rng.random_range(lo as f32..=up as f32)).collect(),
            Init::Randn { mean, stdev } => {
                (0..n).map(|_| mean as f32 + stdev as f32 * Distribution::<f32>::sample(&StandardNormal, &mut rng)).collect()
            }
            Init::Kaiming { .. } => {
                return Err(Error::Invalid(format!("weight {name}: no seeded rule for a Kaiming hint; give its layer one")));
            }
        };
        var.set(&Tensor::from_vec(values, var.dims(), var.device())?)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Config, ParkDiffusion};
    use crate::sample::SampleConfig;

    #[test]
    fn every_weight_is_drawn_from_its_layers_hint_and_the_seed() {
        let draw = |seed: u64| {
            let varmap = VarMap::new();
            let (vb, hints) = builder(&varmap, &Device::Cpu);
            ParkDiffusion::new(Config::new(SampleConfig::default()), vb).unwrap();
            reseed(&varmap, &hints, seed).unwrap();
            let hints = hints.0.lock().unwrap().clone();
            let data = varmap.data().lock().unwrap();
            assert_eq!(hints.len(), data.len(), "every weight has its layer's hint");
            let values: BTreeMap<String, Vec<f32>> =
                data.iter().map(|(n, v)| (n.clone(), v.flatten_all().unwrap().to_vec1::<f32>().unwrap())).collect();
            (hints, values)
        };
        let (hints, values) = draw(7);
        let mut uniform = 0;
        for (name, hint) in &hints {
            let v = &values[name];
            match *hint {
                Init::Uniform { lo, up } => {
                    uniform += 1;
                    assert!(v.iter().all(|x| (lo as f32..=up as f32).contains(x)), "{name}");
                }
                Init::Const(c) => assert!(v.iter().all(|x| *x == c as f32), "{name}"),
                Init::Randn { .. } => assert!(name.ends_with("table.weight"), "{name}"),
                Init::Kaiming { .. } => panic!("{name}: no seeded rule"),
            }
        }
        assert!(uniform > 50);
        assert_eq!(draw(7).1, values, "the same seed draws the same weights");
        assert_ne!(draw(8).1, values);
    }
}
