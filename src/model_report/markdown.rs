//! The report for people: the tables of a [`ModelReport`] as Markdown, in the paper's order.

use super::{Ladder, ModelReport, component_names};
use crate::eval::Group;
use crate::eval::feasibility::FeasibilitySummary;
use crate::eval::metrics::Summary;
use crate::eval::report::markdown;
use crate::train::TrainConfig;
use std::collections::BTreeMap;

fn summary_cells(groups: &BTreeMap<Group, Summary>) -> String {
    [Group::Vehicle, Group::Pedestrian, Group::All]
        .iter()
        .map(|g| match groups.get(g) {
            Some(s) => format!(" {:.3} | {:.3} | {:.1} |", s.min_ade, s.min_fde, s.miss_rate),
            None => " – | – | – |".into(),
        })
        .collect()
}

const ROW_HEADER: &str = "| vehicle minADE | vehicle minFDE | vehicle MR [%] | pedestrian minADE | pedestrian minFDE \
| pedestrian MR [%] | all minADE | all minFDE | all MR [%] |";

fn budget(t: &TrainConfig, train_samples: usize) -> String {
    let per_epoch = t.samples_per_epoch.map_or(train_samples, |n| n.min(train_samples));
    format!("{} + {} epochs of {per_epoch} samples", t.denoiser_epochs, t.initializer_epochs)
}

fn target(group: Group, name: &str, value: f64, limit: f64) -> String {
    let verdict = if value <= limit { "met" } else { "missed" };
    format!("| {} | {name} | {value:.3} | ≤ {limit} | {verdict} |\n", group.name())
}

fn feasible_cells(f: Option<&FeasibilitySummary>) -> String {
    f.map_or(" – | – |".into(), |f| format!(" {:.1} | {:.1} |", f.off_map, f.beyond_limits))
}

/// Table III's verdict: along each ladder the all-agent minFDE from step to step, at the mean
/// of its seeds (each seed's in brackets where there are several), and whether each step holds
/// or improves it; `how` says which figures the ladders hold.
fn verdicts(ladders: &[Ladder], how: &str) -> String {
    if ladders.is_empty() {
        return "\nNo setting holds all of the paper's steps, so no step is judged.\n".into();
    }
    let mut out = format!(
        "\nAll-agent minFDE along the paper's steps (vanilla → + map encoder → + type embedding → + kinematics), \
         {how}the mean over seeds:\n\n"
    );
    for ladder in ladders {
        let shown: Vec<String> = ladder
            .steps
            .iter()
            .zip(ladder.means())
            .map(|(seeds, mean)| match seeds.as_slice() {
                [_] => format!("{mean:.3}"),
                many => {
                    let each: Vec<String> = many.iter().map(|v| format!("{v:.3}")).collect();
                    format!("{mean:.3} ({})", each.join(" / "))
                }
            })
            .collect();
        let verdict = if ladder.holds { "holds or improves" } else { "does not always hold or improve" };
        out += &format!("- {}: {}; each step {verdict}.\n", ladder.setting, shown.join(" → "));
    }
    out
}

/// The rows without kinematic layers once more, their vehicles' and cyclists' modes held to μg
/// after the fact, and the ladders judged with them.
fn held_rows(r: &ModelReport) -> String {
    let held: Vec<_> = r.ablations.iter().filter_map(|a| Some((a, a.held.as_ref()?))).collect();
    if held.is_empty() {
        return String::new();
    }
    let mut out = format!(
        "\nThe rows without kinematic layers, their vehicles' and cyclists' modes held to ‖a‖ ≤ μg after the fact \
         (the bound the kinematic layers put on their own; it leaves curvature alone):\n\n\
         | model | seed {ROW_HEADER} off the map [%] | beyond the limits [%] |\n|---|---:|{}\n",
        "---:|".repeat(11)
    );
    for (a, h) in held {
        out += &format!(
            "| {} | {} |{}{}\n",
            a.row.name,
            a.model.seed,
            summary_cells(&h.groups),
            feasible_cells(h.feasibility.as_ref())
        );
    }
    out + &verdicts(&r.ladders_held, "the rows without kinematic layers held to μg, ")
}

/// The report for people.
pub fn report_markdown(r: &ModelReport) -> String {
    let m = &r.model;
    let d = &r.data;
    let mut out = format!(
        "# ParkDiffusion trained on the simulated Dragon Lake set\n\n\
         Model `{}`: {} parameters ({:.2} MB of weights), components: {}; seed {}, commit {}.\n\
         Trained in {:.1} min ({}) on {} training samples from {} recordings; scored on {} test samples \
         from {} recordings (no training decision read them); data hash {}.\n\n",
        m.dir.display(),
        m.parameters,
        m.weights_bytes as f64 / 1e6,
        component_names(m.components),
        m.seed,
        m.git_commit,
        m.training_seconds / 60.0,
        budget(&m.training, d.train_samples),
        d.train_samples,
        d.train_recordings,
        d.test_samples,
        d.test_recordings,
        d.content_hash
    );
    out += "## Table I and Table V: against the baselines\n\n";
    out += &markdown(&r.table_1);
    out +=
        "\n## Targets (ratio to the EKF on the test split)\n\n| agents | figure | ratio | target | |\n|---|---|---:|---:|---|\n";
    for (g, ratios) in &r.ratios_to_ekf {
        out += &target(*g, "minADE", ratios.min_ade, 0.25);
        out += &target(*g, "minFDE", ratios.min_fde, 0.25);
        out += &target(*g, "MR", ratios.miss_rate, 0.1);
    }
    if !r.ablations.is_empty() {
        out += &format!(
            "\n## Table III: ablations\n\nThe last two columns: vehicle modes whose box meets a hard polyline, and beyond μg \
             or the curvature limit, percent (the ground truth's {}).\n\n\
             | model | seed | budget | minutes {ROW_HEADER} off the map [%] | beyond the limits [%] |\n|---|---:|---|---:|{}\n",
            r.table_1
                .predictors
                .first()
                .and_then(|p| p.feasibility.as_ref())
                .map_or("–".into(), |f| format!("{:.1} and {:.1}", f.truth_off_map, f.truth_beyond_limits)),
            "---:|".repeat(11)
        );
        for a in &r.ablations {
            out += &format!(
                "| {} | {} | {} | {:.1} |{}{}\n",
                a.row.name,
                a.model.seed,
                budget(&a.model.training, d.train_samples),
                a.model.training_seconds / 60.0,
                summary_cells(&a.row.groups),
                feasible_cells(a.feasibility.as_ref())
            );
        }
        out += &verdicts(&r.ladders, "");
        out += &held_rows(r);
    }
    out += &format!("\n## Table IV: context masking\n\n| polylines hidden [%] {ROW_HEADER}\n|---:|{}\n", "---:|".repeat(9));
    for row in &r.masking {
        out += &format!("| {} |{}\n", row.name, summary_cells(&row.groups));
    }
    out += "\nPolylines are hidden per sample by a hash of the sample and the polyline, the same on every run.\n";
    out += &format!(
        "\n## Denoising steps (validation split)\n\nThe table that chose the {} inference steps of every figure above \
         (trained with {}); it reads the validation split, never test.\n\n| steps {ROW_HEADER}\n|---:|{}\n",
        r.model.inference_steps,
        r.model.training.model.leapfrog_steps,
        "---:|".repeat(9)
    );
    for row in &r.steps_on_val {
        out += &format!("| {} |{}\n", row.name, summary_cells(&row.groups));
    }
    if !r.temperature.is_empty() {
        let own: Vec<String> = m.temperatures.iter().map(|(c, t)| format!("{} {t:.2}", c.name())).collect();
        let own = if own.is_empty() { "none".to_string() } else { own.join(", ") };
        out += &format!(
            "\n## Mode probabilities tempered on the validation split\n\n\
             The model's own temperatures per class (p_k ∝ p_k^(1/T), fitted by `calibrate` on the validation split; \
             the probabilities \"as given\" are theirs): {own}. On top of them, one more temperature per group, chosen \
             on a grid from 1/4 to 4 by the likelihood of the best mode on the validation split, scored on the test \
             split.\n\n\
             | agents | T | ECE as given | ECE tempered | brier-minFDE as given | brier-minFDE tempered |\n\
             |---|---:|---:|---:|---:|---:|\n"
        );
        for t in &r.temperature {
            out += &format!(
                "| {} | {:.2} | {:.3} | {:.3} | {:.3} | {:.3} |\n",
                t.group.name(),
                t.temperature,
                t.before.ece,
                t.after.ece,
                t.before.brier_min_fde,
                t.after.brier_min_fde
            );
        }
    }
    out += "\n## Reproduce\n\n```sh\n";
    for command in &r.reproduce {
        out += &format!("{command}\n");
    }
    out += "```\n";
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_ladder_is_one_line_with_its_seeds_in_brackets() {
        let two = Ladder { setting: "ego frame".into(), steps: vec![vec![0.70, 0.72], vec![0.62, 0.64]], holds: true };
        let one = Ladder { setting: "agent frame".into(), steps: vec![vec![0.60], vec![0.65]], holds: false };
        let text = verdicts(&[two, one], "");
        assert!(
            text.contains("- ego frame: 0.710 (0.700 / 0.720) → 0.630 (0.620 / 0.640); each step holds or improves.\n"),
            "{text}"
        );
        assert!(text.contains("- agent frame: 0.600 → 0.650; each step does not always hold or improve.\n"), "{text}");
        assert!(verdicts(&[], "").contains("no step is judged"));
    }
}
