//! The subcommands on recorded runs: their arguments, one library call each, and what they say.

use std::path::PathBuf;
use std::process::ExitCode;

use stmr_monitor::foxglove::{EVENTS, METRICS, SCENE};
use stmr_monitor::report::{ReportOptions, report};
use stmr_proto::{AgentId, EdgeWeight};

/// Exit code of a report made from a damaged log (everything before the damage is reported).
const DAMAGED: u8 = 3;

#[derive(Debug, clap::Args)]
pub struct ReportArgs {
    /// A run directory (it holds `run.log`).
    run_dir: PathBuf,
    /// Where to write the report [default: RUN_DIR/report/]. A report there is not replaced
    /// without --force.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Replace an earlier report in --out: only a report's own files are removed, and a
    /// directory holding anything else is refused.
    #[arg(long)]
    force: bool,
    /// Print the report's summary as JSON.
    #[arg(long)]
    json: bool,
    /// The agent whose switching signal is detailed.
    #[arg(long, default_value_t = 0)]
    agent: AgentId,
    /// Which weight of the attention edges the graphs (λ₂, G∪, attentional work) use:
    /// `coupling` (the laws' coupling coefficients) or `feedback` (the magnitude of the term
    /// each agent took from each neighbour) [default: the run's `[monitor] weights`].
    #[arg(long, value_name = "WEIGHTS")]
    weights: Option<EdgeWeight>,
}

#[derive(Debug, clap::Args)]
pub struct CompareArgs {
    /// Run directories (each holds `run.log`).
    #[arg(required = true, num_args = 1..)]
    runs: Vec<PathBuf>,
    /// Where to write `compare.md` and the plots. A comparison there is not replaced without
    /// --force.
    #[arg(long, default_value = "compare")]
    out: PathBuf,
    /// Replace an earlier comparison in --out: only a comparison's own files are removed, and a
    /// directory holding anything else is refused.
    #[arg(long)]
    force: bool,
}

#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    /// Run directory (holds `run.log`).
    run: PathBuf,
    /// The MCAP file to write (open it in Foxglove: File → Open local file).
    #[arg(long, value_name = "FILE")]
    mcap: PathBuf,
    /// Replace FILE if it exists.
    #[arg(long)]
    force: bool,
}

fn failed(e: &dyn std::fmt::Display) -> ExitCode {
    eprintln!("stmr-monitor: error: {e}");
    ExitCode::FAILURE
}

pub fn report_main(args: &ReportArgs) -> ExitCode {
    let opts = ReportOptions {
        run_dir: args.run_dir.clone(),
        out: args.out.clone(),
        agent: args.agent,
        weights: args.weights,
        force: args.force,
    };
    let r = match report(&opts) {
        Ok(r) => r,
        Err(e) => return failed(&e),
    };
    // A closed stdout (`| head`) is not an error of the report.
    if args.json {
        super::say(&r.json);
    } else {
        super::say(&format!("wrote {}/{{report.md,metrics.csv}} ({} ticks)", r.out.display(), r.ticks));
    }
    match r.damage {
        None => ExitCode::SUCCESS,
        Some(e) => {
            eprintln!(
                "stmr-monitor: {}: damaged at {e}; the report covers everything before that record",
                args.run_dir.join("run.log").display()
            );
            ExitCode::from(DAMAGED)
        }
    }
}

pub fn compare_main(args: &CompareArgs) -> ExitCode {
    match stmr_monitor::compare::compare(&args.runs, &args.out, args.force) {
        Ok(damaged) => {
            for (dir, e) in damaged {
                eprintln!(
                    "warning: {}: damaged at {e}; comparing the records before it",
                    dir.join("run.log").display()
                );
            }
            let runs = if args.runs.len() == 1 { "1 run".to_owned() } else { format!("{} runs", args.runs.len()) };
            super::say(&format!("wrote {}/{{compare.md,plots/}} for {runs}", args.out.display()));
            ExitCode::SUCCESS
        }
        Err(e) => failed(&e),
    }
}

pub fn export_main(args: &ExportArgs) -> ExitCode {
    match stmr_monitor::export::export(&args.run, &args.mcap, args.force) {
        Ok(x) => {
            if let Some(e) = x.damage {
                eprintln!(
                    "warning: {}: damaged at {e}; exported the records before it",
                    args.run.join("run.log").display()
                );
            }
            super::say(&format!(
                "wrote {}: {} ticks on {SCENE} and {METRICS}, {} events on {EVENTS} (simulated time; open it in Foxglove)",
                args.mcap.display(),
                x.ticks,
                x.events
            ));
            ExitCode::SUCCESS
        }
        Err(e) => failed(&e),
    }
}

#[derive(Debug, clap::Args)]
pub struct WebArgs {
    /// Run directory (holds `run.log`).
    run: PathBuf,
    /// The port the page is served on.
    #[arg(long, default_value_t = 8080)]
    port: u16,
    /// The address it listens on (another machine's browser: 0.0.0.0).
    #[arg(long, default_value = "127.0.0.1")]
    host: String,
}

/// `stmr-monitor web RUN`: the recorded run in the browser, until Ctrl-C.
pub fn web_main(args: &WebArgs) -> ExitCode {
    let state = match stmr_monitor::web::replay_dir(&args.run) {
        Ok(s) => s,
        Err(e) => return failed(&e),
    };
    let runtime = match tokio::runtime::Builder::new_current_thread().enable_all().build() {
        Ok(r) => r,
        Err(e) => return failed(&e),
    };
    runtime.block_on(async {
        let listener = match tokio::net::TcpListener::bind((args.host.as_str(), args.port)).await {
            Ok(l) => l,
            Err(e) => return failed(&format!("listening on {}:{}: {e}", args.host, args.port)),
        };
        let port = listener.local_addr().map_or(args.port, |a| a.port());
        super::say(&format!("replaying {} at http://{}:{port}/ (Ctrl-C stops)", args.run.display(), args.host));
        stmr_monitor::web::serve(listener, state, stmr_net::shutdown_signal(false)).await;
        ExitCode::SUCCESS
    })
}
