//! The offline run of a launch file, which `convoy sim` writes out and
//! `convoy sweep` runs at each point of its grid.

use anyhow::{Context, Result};
use convoy_config::LaunchConfig;
use convoy_core::{MetricsAccumulator, MetricsFile, Simulation};

/// Runs `cfg` offline from t = 0 to its duration, calling `each` after every
/// step with the step's time; returns the run's metrics.json.
pub fn simulate(cfg: &LaunchConfig, mut each: impl FnMut(f64, &Simulation) -> Result<()>) -> Result<MetricsFile> {
    let spec = cfg.convoy_spec()?;
    let mut sim = Simulation::with_options(spec, cfg.rate_hz, cfg.sim_options())
        .with_context(|| format!("{}", cfg.file.display()))?;
    let mut metrics = MetricsAccumulator::new(sim.spec().metrics_config(cfg.transient_secs));
    let steps = (cfg.duration_secs * cfg.rate_hz).round() as u64;
    for k in 0..=steps {
        sim.advance()?;
        let t = k as f64 / cfg.rate_hz;
        metrics.push(t, sim.samples());
        each(t, &sim)?;
    }
    Ok(convoy_report::metrics_file(cfg, "convoy sim", cfg.duration_secs, steps + 1, metrics.finish(), Vec::new()))
}
