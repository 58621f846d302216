//! Table III's verdict (paper Sec. IV-D): the paper adds its components one at a time, vanilla
//! (LED) → + map encoder → + type embedding → + kinematics, and each step should improve the
//! all-agent minFDE. The other choices (frame, view of the map, the denoiser's context) stay
//! fixed along such a ladder, so the rows of Table III form one ladder per setting of them that
//! holds all four steps; rows of other settings are variants, shown but not judged. A step
//! repeated with other seeds is judged at the mean of its seeds.

use crate::model::{Architecture, Components, DenoiserContext, MapView, PedestrianAxis};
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
/// frame and context, and the same view of the map unless the row has no map to view.
fn belongs(row: &Architecture, ladder: &Architecture) -> bool {
    let frame = |a: &Architecture| (a.agent_frame, a.agent_frame && a.pedestrian_axis == PedestrianAxis::Motion);
    frame(row) == frame(ladder)
        && row.denoiser_context == ladder.denoiser_context
        && (!row.components.map || row.map_view == ladder.map_view)
}

/// The ladders among `rows` (each a model's architecture and its all-agent minFDE), one per
/// setting of a full model's row that has every step, in the order of those rows.
pub fn ladders(rows: &[(&Architecture, f64)]) -> Vec<Ladder> {
    let mut out: Vec<Ladder> = Vec::new();
    let mut seen: Vec<&Architecture> = Vec::new();
    for &(top, _) in rows.iter().filter(|(a, _)| a.components == STEPS[3]) {
        if seen.iter().any(|s| belongs(top, s)) {
            continue;
        }
        seen.push(top);
        let steps: Vec<Vec<f64>> = STEPS
            .iter()
            .map(|step| rows.iter().filter(|(a, _)| a.components == *step && belongs(a, top)).map(|r| r.1).collect())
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

/// The frame, the view of the map and the context of `a`, spelt out.
pub fn setting_name(a: &Architecture) -> String {
    let (frame, map, context) = setting_parts(a);
    [Some(frame), Some(map), context].into_iter().flatten().collect::<Vec<_>>().join(", ")
}

/// The frame, the view of the map and (when not LED's own) the denoiser's context.
pub fn setting_parts(a: &Architecture) -> (String, String, Option<String>) {
    let frame = match (a.agent_frame, a.pedestrian_axis) {
        (false, _) => "ego frame",
        (true, PedestrianAxis::Heading) => "agent frame",
        (true, PedestrianAxis::Motion) => "agent frame, pedestrians along their motion",
    };
    let map = match a.map_view {
        MapView::Scene => "the scene's polylines".to_string(),
        MapView::Local(n) => format!("each agent's {n} nearest polylines"),
    };
    let context = (a.denoiser_context == DenoiserContext::Shared).then(|| "shared context".to_string());
    (frame.to_string(), map, context)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arch(step: usize, agent_frame: bool, map_view: MapView) -> Architecture {
        Architecture { components: STEPS[step], agent_frame, map_view, ..Architecture::default() }
    }

    #[test]
    fn each_setting_with_every_step_is_one_ladder_judged_at_the_mean_of_its_seeds() {
        let local = MapView::Local(8);
        let (ego, agent) = ([0, 1, 2, 3].map(|s| arch(s, false, MapView::Scene)), [0, 1, 2, 3].map(|s| arch(s, true, local)));
        let shared = Architecture { denoiser_context: DenoiserContext::Shared, ..arch(3, false, MapView::Scene) };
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
        let motion = Architecture { pedestrian_axis: PedestrianAxis::Motion, ..arch(3, true, MapView::Scene) };
        assert_eq!(ablation_name(&motion), "+ kinematics (full), agent frame, pedestrians along their motion");
        assert_eq!(
            ablation_name(&arch(1, true, MapView::Local(8))),
            "+ map encoder, agent frame, each agent's 8 nearest polylines"
        );
        let shared = Architecture { denoiser_context: DenoiserContext::Shared, ..arch(3, false, MapView::Scene) };
        assert_eq!(ablation_name(&shared), "+ kinematics (full), shared context");
        assert_eq!(setting_name(&shared), "ego frame, the scene's polylines, shared context");
    }
}
