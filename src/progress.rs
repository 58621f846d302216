//! Progress of long work: a bar with counts, rate and ETA on standard error (indicatif draws it
//! only on a terminal), and the same counts for the server to report while it loads (the first
//! start simulates its data and builds samples before it is ready).

use std::sync::Mutex;

/// The bars made so far, weakly: finished or dropped ones are forgotten when read.
static ACTIVE: Mutex<Vec<indicatif::WeakProgressBar>> = Mutex::new(Vec::new());

/// A progress bar of `len` steps named `what`.
pub fn bar(len: u64, what: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(len);
    let style = indicatif::ProgressStyle::with_template("{msg:>12} [{bar:30}] {pos}/{len} {per_sec} ETA {eta}")
        .expect("valid progress template")
        .progress_chars("=> ");
    bar.set_style(style);
    bar.set_message(what.to_string());
    ACTIVE.lock().unwrap_or_else(|p| p.into_inner()).push(bar.downgrade());
    bar
}

/// One piece of work under way.
#[derive(Clone, Debug, serde::Serialize, utoipa::ToSchema)]
pub struct Stage {
    /// What is being done: simulating, reading, samples, …
    pub stage: String,
    pub done: u64,
    pub total: u64,
    /// Seconds left at the rate so far, once there is a rate.
    pub eta_s: Option<f64>,
}

/// The work under way now, oldest first.
pub fn active() -> Vec<Stage> {
    let mut weak = ACTIVE.lock().unwrap_or_else(|p| p.into_inner());
    weak.retain(|w| w.upgrade().is_some_and(|b| !b.is_finished()));
    weak.iter()
        .filter_map(indicatif::WeakProgressBar::upgrade)
        .map(|b| Stage {
            stage: b.message(),
            done: b.position(),
            total: b.length().unwrap_or(0),
            eta_s: (b.position() > 0).then(|| b.eta().as_secs_f64()),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn work_under_way_is_listed_until_it_finishes() {
        let label = "progress-test-stage";
        let mine = || active().into_iter().filter(|s| s.stage == label).collect::<Vec<_>>();
        let b = bar(4, label);
        b.inc(3);
        let seen = mine();
        assert_eq!(seen.len(), 1);
        assert_eq!((seen[0].done, seen[0].total), (3, 4));
        b.finish_and_clear();
        assert!(mine().is_empty());
        // A bar dropped unfinished (work that failed) is forgotten too.
        drop(bar(2, label));
        assert!(mine().is_empty());
    }
}
