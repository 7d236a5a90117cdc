//! `stmr`: run an STMR swarm in one process (`stmr sim`).

use std::io::IsTerminal;
use std::path::PathBuf;

use anyhow::Context;
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use stmr_deploy::run::{Summary, default_dir, simulate_to_dir};
use stmr_deploy::scenarios;

#[derive(Debug, Parser)]
#[command(name = "stmr", version, about = "Small-target motion reactive (STMR) robot swarm")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the whole swarm in this process and write a run directory.
    Sim(SimArgs),
    /// List the built-in scenarios.
    Scenarios,
}

#[derive(Debug, clap::Args)]
struct SimArgs {
    /// Scenario file, or the name of a built-in scenario (`stmr scenarios`); default: `default`.
    scenario: Option<String>,
    /// Seed of the initial conditions (overrides the file's).
    #[arg(long)]
    seed: Option<u64>,
    /// Run directory [default: runs/<scenario>-<seed>/].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Override a scenario value, e.g. `--set agents=50 --set render.model=point`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Print the summary as JSON instead of a table.
    #[arg(long)]
    json: bool,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Sim(args) => sim(&args),
        Command::Scenarios => {
            for (name, text) in scenarios::BUILTIN {
                let description =
                    stmr_proto::Scenario::from_toml_str(text, name).map(|s| s.description).unwrap_or_default();
                println!("{name:<22} {description}");
            }
            Ok(())
        }
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn sim(args: &SimArgs) -> anyhow::Result<()> {
    let scenario = scenarios::load(args.scenario.as_deref(), &args.set, args.seed)?;
    let dir = args.out.clone().unwrap_or_else(|| default_dir(&scenario));
    let bar = if std::io::stderr().is_terminal() {
        let bar = ProgressBar::new(scenario.ticks() + 1);
        bar.set_style(
            ProgressStyle::with_template("{spinner} {msg} [{bar:40}] {pos}/{len} ticks ({per_sec}, eta {eta})")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        bar.set_message(format!("{} seed {}", scenario.name, scenario.seed));
        bar
    } else {
        ProgressBar::hidden()
    };
    let summary = simulate_to_dir(&scenario, &dir, |tick| {
        if tick % 20 == 0 {
            bar.set_position(tick + 1);
        }
    })
    .with_context(|| format!("running {}", scenario.name))?;
    bar.finish_and_clear();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_table(&summary, &dir);
    }
    Ok(())
}

fn print_table(s: &Summary, dir: &std::path::Path) {
    let m = &s.final_metrics;
    let sim_seconds = s.ticks as f64 * s.dt;
    let dwell: Vec<f64> = s.agents.iter().filter_map(|a| a.average_dwell_time).collect();
    let min_dwell = dwell.iter().copied().fold(f64::INFINITY, f64::min);
    let max_switches = s.agents.iter().map(|a| a.switches).max().unwrap_or(0);
    println!("run        {} (seed {}), {} agents, {} ticks of {} s", s.scenario.name, s.seed, s.n, s.ticks, s.dt);
    println!(
        "controller {} (gain {}), render {:?}",
        s.scenario.controller.kind.name(),
        s.scenario.controller.gain(),
        s.scenario.render.model
    );
    println!(
        "wall       {:.3} s for {sim_seconds} s simulated ({:.0}x real time)",
        s.wall_seconds,
        sim_seconds / s.wall_seconds.max(1e-9)
    );
    println!();
    println!("{:<28} {:>12}", "final metric", "value");
    println!("{:<28} {:>12.6}", "lambda2(G)", m.lambda2);
    println!("{:<28} {:>12.6}", "lambda2(G union)", m.lambda2_union);
    println!("{:<28} {:>12.6}", "attentional work", m.attentional_work);
    println!("{:<28} {:>12.6}", "polarisation", m.polarisation);
    println!("{:<28} {:>12.6}", "mean heading (rad)", m.mean_heading);
    println!("{:<28} {:>12.6}", "heading variance (rad^2)", m.heading_variance);
    println!("{:<28} {:>12.6}", "circular variance", m.circular_variance);
    println!("{:<28} {:>12}", "switches (total / max)", format!("{} / {max_switches}", s.total_switches));
    if s.scenario.dwell.enabled {
        println!("{:<28} {:>12.3}", "dwell bound Na (s)", s.average_dwell_time_bound);
    } else {
        println!("{:<28} {:>12}", "dwell bound Na (s)", "off");
    }
    if min_dwell.is_finite() {
        println!("{:<28} {:>12.3}", "min average dwell (s)", min_dwell);
    }
    println!();
    println!("wrote {}/{{trajectories.csv,metrics.csv,summary.json}}", dir.display());
}
