fn main() {
    use rayon::prelude::*;
    let cfg = parkdiffusion::sim::SimConfig { recordings: 30, ..Default::default() };
    let t = std::time::Instant::now();
    let n: usize = std::env::args().nth(1).map(|s| s.parse().unwrap()).unwrap_or(6);
    let out: Vec<_> = (0..n).into_par_iter().map(|i| {
        let (rec, stats) = parkdiffusion::sim::simulate_recording(&cfg, i);
        let peds = rec.tracks.iter().filter(|t| t.agent_type == parkdiffusion::scene::AgentType::Pedestrian).count();
        let inst: usize = rec.tracks.iter().map(|t| t.states.len()).sum();
        format!("{i}: tracks {} (peds {peds}) inst/frame {:.1} {:?}", rec.tracks.len(), inst as f64 / rec.frame_count() as f64, stats)
    }).collect();
    for o in out { println!("{o}"); }
    eprintln!("{:?}", t.elapsed());
}
