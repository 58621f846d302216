//! `parkdiffusion calibrate`: chooses a trained model's inference steps and its mode
//! probabilities' temperatures on the validation split and writes them into its `config.json`.

use super::Output;
use super::data::samples_of;
use parkdiffusion::Result;
use parkdiffusion::calibrate::calibrate;
use parkdiffusion::data::Source;
use parkdiffusion::sample::SplitName;
use parkdiffusion::train::checkpoint::{commit, load_model};
use std::path::{Path, PathBuf};

pub fn run(model: &Path, source: &Source, samples: Option<PathBuf>, out: Output) -> Result<()> {
    let (mut trained, mut checkpoint) = load_model(model)?;
    // As in training, the test split stays out of memory.
    let (set, _) = samples_of(source, samples, SplitName::All)?;
    let set = set.without(SplitName::Test);
    let chosen = calibrate(&set, &mut trained)?;
    checkpoint.model.architecture.inference_steps = chosen.inference_steps;
    checkpoint.model.architecture.temperatures = chosen.by_class();
    commit(model, &checkpoint)?;
    out.json(&chosen)?;
    if out.table() {
        println!("validation split, all agents (trained with {} steps):\n", checkpoint.model.architecture.leapfrog_steps);
        println!("| steps | minFDE [m] |\n|---:|---:|");
        for row in &chosen.steps {
            println!("| {} | {:.3} |", row.steps, row.min_fde);
        }
        println!("\n| class | T | ECE as trained | ECE tempered | brier-minFDE as trained | brier-minFDE tempered |");
        println!("|---|---:|---:|---:|---:|---:|");
        for t in &chosen.temperatures {
            let (b, a) = (&t.before, &t.after);
            println!(
                "| {} | {:.2} | {:.3} | {:.3} | {:.3} | {:.3} |",
                t.class.name(),
                t.temperature,
                b.ece,
                a.ece,
                b.brier_min_fde,
                a.brier_min_fde
            );
        }
        println!(
            "\nwrote {}: inference_steps {}, temperatures {:?}",
            model.join(parkdiffusion::train::checkpoint::CONFIG).display(),
            chosen.inference_steps,
            chosen.temperatures.iter().map(|t| format!("{} {:.3}", t.class.name(), t.temperature)).collect::<Vec<_>>()
        );
    }
    Ok(())
}
