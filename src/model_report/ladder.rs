//! Table III's verdict (paper Sec. IV-D): the paper adds its components one at a time, vanilla
//! (LED) → + map encoder → + type embedding → + kinematics, and each step should improve the
//! all-agent minFDE. The other choices (frame, view of the map, the denoiser's context) stay
//! fixed along such a ladder, so the rows of Table III form one ladder per setting of them that
//! holds all four steps; rows of other settings are variants, shown but not judged. A step
//! repeated with other seeds is judged at the mean of its seeds.

use crate::model::{Architecture, Components, DenoiserContext, LossWeights, MapView, PedestrianAxis};
use crate::train::TrainConfig;
use serde::Serialize;

/// The paper's steps, in order.
const STEPS: [Components; 4] = [
    Components { map: false, types: false, kinematics: false },
    Components { map: true, types: false, kinematics: false },
    Components { map: true, types: true, kinematics: false },
    Components { map: true, types: true, kinematics: true },
];

#[derive(Debug, PartialEq, Serialize)]
pub struct Ladder {
    /// The setting its rows share.
    pub setting: String,
    /// Per step, the all-agent minFDE of each seed, in the order of the rows.
    pub steps: Vec<Vec<f64>>,
    /// Whether each step holds or improves the one before, at the mean of its seeds.
    pub holds: bool,
}

impl Ladder {
    pub fn means(&self) -> Vec<f64> {
        self.steps.iter().map(|s| s.iter().sum::<f64>() / s.len() as f64).collect()
    }
}

/// Whether a row of `step` in setting `row` belongs to the ladder of setting `ladder`: the same
/// frame, context and loss, and the same view of the map unless the row has no map to view.
fn belongs(row: &TrainConfig, ladder: &TrainConfig) -> bool {
    let frame = |a: &Architecture| (a.agent_frame, a.agent_frame && a.pedestrian_axis == PedestrianAxis::Motion);
    let (r, l) = (&row.model, &ladder.model);
    frame(r) == frame(l)
        && r.denoiser_context == l.denoiser_context
        && row.loss == ladder.loss
        && (!r.components.map || r.map_view == l.map_view)
}

/// The ladders among `rows` (each a model's training configuration and its all-agent minFDE),
/// one per setting of a full model's row that has every step, in the order of those rows.
pub fn ladders(rows: &[(&TrainConfig, f64)]) -> Vec<Ladder> {
    let mut out: Vec<Ladder> = Vec::new();
    let mut seen: Vec<&TrainConfig> = Vec::new();
    for &(top, _) in rows.iter().filter(|(t, _)| t.model.components == STEPS[3]) {
        if seen.iter().any(|s| belongs(top, s)) {
            continue;
        }
        seen.push(top);
        let steps: Vec<Vec<f64>> = STEPS
            .iter()
            .map(|step| rows.iter().filter(|(t, _)| t.model.components == *step && belongs(t, top)).map(|r| r.1).collect())
            .collect();
        if steps.iter().any(Vec::is_empty) {
            continue;
        }
        let mut ladder = Ladder { setting: setting_name(top), steps, holds: false };
        ladder.holds = ladder.means().windows(2).all(|w| w[1] <= w[0]);
        out.push(ladder);
    }
    out
}

/// The frame, the view of the map and what else differs from LED's, spelt out.
pub fn setting_name(t: &TrainConfig) -> String {
    let (frame, map, others) = setting_parts(t);
    [frame, map].into_iter().chain(others).collect::<Vec<_>>().join(", ")
}

/// The frame, the view of the map, and what else differs from LED's: the denoiser's context,
/// the loss's step weights and its other weights.
pub fn setting_parts(t: &TrainConfig) -> (String, String, Vec<String>) {
    let (a, loss, led) = (&t.model, &t.loss, LossWeights::default());
    let frame = match (a.agent_frame, a.pedestrian_axis) {
        (false, _) => "ego frame",
        (true, PedestrianAxis::Heading) => "agent frame",
        (true, PedestrianAxis::Motion) => "agent frame, pedestrians along their motion",
    };
    let map = match a.map_view {
        MapView::Scene => "the scene's polylines".to_string(),
        MapView::Local(n) => format!("each agent's {n} nearest polylines"),
    };
    let others = [
        (a.denoiser_context == DenoiserContext::Shared).then(|| "shared context".to_string()),
        (loss.steps != led.steps).then(|| format!("step weights {} → {}", loss.steps[0], loss.steps[1])),
        ((loss.distance, loss.variance, loss.probability) != (led.distance, led.variance, led.probability))
            .then(|| format!("loss weights {} / {} / {}", loss.distance, loss.variance, loss.probability)),
    ];
    (frame.to_string(), map, others.into_iter().flatten().collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arch(step: usize, agent_frame: bool, map_view: MapView) -> TrainConfig {
        let model = Architecture { components: STEPS[step], agent_frame, map_view, ..Architecture::default() };
        TrainConfig { model, ..TrainConfig::default() }
    }

    fn with(t: TrainConfig, change: impl FnOnce(&mut TrainConfig)) -> TrainConfig {
        let mut t = t;
        change(&mut t);
        t
    }

    #[test]
    fn each_setting_with_every_step_is_one_ladder_judged_at_the_mean_of_its_seeds() {
        let local = MapView::Local(8);
        let (ego, agent) = ([0, 1, 2, 3].map(|s| arch(s, false, MapView::Scene)), [0, 1, 2, 3].map(|s| arch(s, true, local)));
        let shared = with(arch(3, false, MapView::Scene), |t| t.model.denoiser_context = DenoiserContext::Shared);
        let even = with(arch(3, false, MapView::Scene), |t| t.loss.steps = [1.0, 1.0]);
        let agent_scene = arch(3, true, MapView::Scene);
        let rows = [
            (&ego[0], 0.70),
            (&ego[1], 0.72),
            (&ego[2], 0.69),
            (&ego[3], 0.68),
            // The second seed: + map worse than vanilla with the first, better on average.
            (&ego[0], 0.70),
            (&ego[1], 0.60),
            (&ego[2], 0.62),
            (&ego[3], 0.60),
            // The agent frame's vanilla row has no map, so it starts the local view's ladder;
            // the agent frame with the scene's polylines lacks its own + map step.
            (&agent[0], 0.66),
            (&agent[1], 0.62),
            (&agent[2], 0.63),
            (&agent[3], 0.58),
            (&agent_scene, 0.60),
            (&shared, 0.65),
            // Another loss is another setting, whose steps are not all there.
            (&even, 0.55),
        ];
        let found = ladders(&rows);
        assert_eq!(found.len(), 2, "{found:?}");
        assert_eq!(found[0].setting, "ego frame, the scene's polylines");
        assert_eq!(found[0].steps, [vec![0.70, 0.70], vec![0.72, 0.60], vec![0.69, 0.62], vec![0.68, 0.60]]);
        assert!(found[0].holds);
        assert_eq!(found[1].setting, "agent frame, each agent's 8 nearest polylines");
        assert_eq!(found[1].steps, [vec![0.66], vec![0.62], vec![0.63], vec![0.58]]);
        assert!(!found[1].holds, "+ type is worse than + map");
    }

    #[test]
    fn a_row_is_named_by_its_steps_and_what_differs_from_the_papers_setting() {
        use super::super::ablation_name;
        assert_eq!(ablation_name(&arch(0, false, MapView::Scene)), "vanilla (LED)");
        // A row without a map names no view of it.
        assert_eq!(ablation_name(&arch(0, true, MapView::Local(8))), "vanilla (LED), agent frame");
        let motion = with(arch(3, true, MapView::Scene), |t| t.model.pedestrian_axis = PedestrianAxis::Motion);
        assert_eq!(ablation_name(&motion), "+ kinematics (full), agent frame, pedestrians along their motion");
        assert_eq!(
            ablation_name(&arch(1, true, MapView::Local(8))),
            "+ map encoder, agent frame, each agent's 8 nearest polylines"
        );
        let shared = with(arch(3, false, MapView::Scene), |t| t.model.denoiser_context = DenoiserContext::Shared);
        assert_eq!(ablation_name(&shared), "+ kinematics (full), shared context");
        assert_eq!(setting_name(&shared), "ego frame, the scene's polylines, shared context");
        let even = with(arch(2, true, MapView::Local(8)), |t| t.loss.steps = [1.0, 1.0]);
        assert_eq!(ablation_name(&even), "+ type embedding, agent frame, each agent's 8 nearest polylines, step weights 1 → 1");
        let heavier = with(shared, |t| t.loss.distance = 10.0);
        assert_eq!(setting_name(&heavier), "ego frame, the scene's polylines, shared context, loss weights 10 / 1 / 1");
    }
}
