//! Any predictor's point-mass agents (vehicles and cyclists) held to ‖a‖ ≤ μg after the fact, by
//! the bound the model's kinematic layers put on their own trajectories (paper Sec. III-D,
//! [`crate::model::kinematics::held_path`]). Scoring a predictor with and without it tells how
//! much of its accuracy rests on moves a car cannot make: Table III's rows without the kinematic
//! layers are judged once more this way.

use crate::model::kinematics::held_path;
use crate::predict::{AgentPrediction, Predictor};
use crate::sample::{Sample, SampleSet};
use crate::scene::Class;

pub struct Held<'a> {
    pub inner: &'a dyn Predictor,
}

impl Predictor for Held<'_> {
    fn name(&self) -> String {
        format!("{} (held to μg)", self.inner.name())
    }

    fn predict(&self, set: &SampleSet, sample: &Sample) -> crate::Result<Vec<AgentPrediction>> {
        let mut out = self.inner.predict(set, sample)?;
        let dt = set.config.dt as f32;
        for (agent, pred) in sample.agents.iter().zip(&mut out) {
            let (Some(now), false) = (agent.history.last(), agent.agent_type.class() == Class::Pedestrian) else {
                continue;
            };
            // The tracker's velocity along its heading, as the kinematic layers start from it.
            let v0 = [now[2].cos() * now[3], now[2].sin() * now[3]];
            for mode in &mut pred.modes {
                let relative: Vec<[f32; 2]> = mode.iter().map(|p| [p[0] - now[0], p[1] - now[1]]).collect();
                mode.clear();
                held_path(&relative, v0, dt, mode);
                mode.iter_mut().for_each(|p| *p = [p[0] + now[0], p[1] + now[1]]);
            }
        }
        Ok(out)
    }
}
