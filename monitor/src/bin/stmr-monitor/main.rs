//! `stmr-monitor`: the live monitor ([`stmr_monitor::live::run`]; a terminal dashboard when
//! standard output is a terminal, plain lines or JSON otherwise; `--out` written tick by tick), or a
//! report from a recorded run (`report`), or several runs compared (`compare`).

use std::fs::File;
use std::io::{BufWriter, IsTerminal};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::{Arc, Mutex, PoisonError};

use anyhow::{Context, anyhow};
use clap::Parser;
use stmr_monitor::live::dashboard::LogBuffer;
use stmr_monitor::live::{self, Display, Options};
use stmr_net::{Mode, ZenohArgs, init_logging, init_logging_to, seconds, shutdown_signal};
use stmr_rundir::metrics_csv::MetricsWriter;

mod offline;

/// A line on standard output; a closed stdout (`| head`) is the reader's choice, not an error.
fn say(line: &str) {
    use std::io::Write as _;
    let _ = writeln!(std::io::stdout(), "{line}");
}

#[derive(Debug, Parser)]
#[command(
    name = "stmr-monitor",
    version,
    about = "STMR swarm monitor: live, or a report from a recorded run",
    after_help = stmr_net::docs::AFTER_HELP
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    live: Args,
}

#[derive(Debug, clap::Subcommand)]
enum Command {
    /// Recompute every metric of a recorded run from its `run.log` and write a report.
    Report(offline::ReportArgs),
    /// Overlay the time series of several recorded runs in one set of plots.
    Compare(offline::CompareArgs),
    /// Write a recorded run as an MCAP file for Foxglove: scene, metrics, events.
    Export(offline::ExportArgs),
    /// Replay a recorded run in the browser: the web view's page with a time slider.
    Web(offline::WebArgs),
}

/// The live monitor (no subcommand).
#[derive(Debug, clap::Args)]
struct Args {
    #[command(flatten)]
    zenoh: ZenohArgs,
    /// Write the metrics of every complete tick to this CSV file, as each completes. A file
    /// there is not replaced without --force.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Replace the file given with --out.
    #[arg(long, requires = "out")]
    force: bool,
    /// Exit when the world announces the end of the run.
    #[arg(long)]
    exit_when_done: bool,
    /// How long to wait for the world's scenario (s).
    #[arg(long, default_value_t = 60.0)]
    scenario_timeout: f64,
    /// Print one snapshot (after the first complete tick) and exit.
    #[arg(long)]
    once: bool,
    /// Print snapshots as JSON (one object per line), the same JSON the `monitor/report`
    /// queryable answers.
    #[arg(long)]
    json: bool,
    /// Plain lines once per second even when standard output is a terminal (no dashboard).
    #[arg(long)]
    plain: bool,
    /// Also serve the live swarm to Foxglove on this port (its WebSocket protocol: in Foxglove,
    /// Open connection → Foxglove WebSocket → ws://HOST:PORT): the scene of every tick and its
    /// metrics, as `stmr-monitor export` writes them.
    #[arg(long, value_name = "PORT")]
    foxglove: Option<u16>,
    /// The address the Foxglove server listens on (another machine's Foxglove: 0.0.0.0).
    #[arg(long, value_name = "HOST", default_value = "127.0.0.1", requires = "foxglove")]
    foxglove_host: String,
    /// Also serve the live view to a browser on this port: one self-contained page (it works
    /// offline) with the swarm, λ₂(G), λ₂(G∪), attentional work, polarisation, events and drops.
    /// Open http://HOST:PORT/.
    #[arg(long, value_name = "PORT")]
    web: Option<u16>,
    /// The address the web view listens on (another machine's browser: 0.0.0.0).
    #[arg(long, value_name = "HOST", default_value = "127.0.0.1", requires = "web")]
    web_host: String,
    /// Stop when standard input closes (set by `stmr up`).
    #[arg(long, hide = true)]
    parent_watch: bool,
}

impl Args {
    /// Whether the live view is the terminal dashboard.
    fn dashboard(&self) -> bool {
        !(self.plain || self.json || self.once) && std::io::stdout().is_terminal()
    }
}

fn main() -> ExitCode {
    if let Some(code) = stmr_net::docs::generate::<Cli>() {
        return code;
    }
    let cli = Cli::parse();
    // The dashboard owns the terminal: log lines go into it (and to stderr once it closes).
    let logs = (cli.command.is_none() && cli.live.dashboard()).then(LogBuffer::default);
    match &logs {
        Some(buffer) => {
            let buffer = buffer.clone();
            init_logging_to(move || buffer.writer());
        }
        None => init_logging(),
    }
    match cli.command {
        Some(Command::Report(args)) => return offline::report_main(&args),
        Some(Command::Compare(args)) => return offline::compare_main(&args),
        Some(Command::Export(args)) => return offline::export_main(&args),
        Some(Command::Web(args)) => return offline::web_main(&args),
        None => {}
    }
    // The live monitor takes one frame and N reports per tick: Zenoh's runtimes on one thread.
    stmr_net::with_zenoh_runtime(stmr_net::SINGLE_THREAD_RUNTIME);
    let runtime = match tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("stmr-monitor: error: tokio runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    let result = runtime.block_on(run(cli.live, logs.clone()));
    if let Some(buffer) = logs {
        for line in buffer.last(usize::MAX) {
            eprintln!("{line}");
        }
    }
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("stmr-monitor: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// The JSON snapshot of a monitor already running in `swarm`, if one answers within a second.
async fn running_monitor(session: &zenoh::Session, swarm: &stmr_proto::keys::Swarm) -> Option<String> {
    let replies = session
        .get(swarm.read_expr(stmr_proto::keys::Key::Report))
        .timeout(std::time::Duration::from_secs(1))
        .await
        .ok()?;
    while let Ok(reply) = replies.recv_async().await {
        let Ok(sample) = reply.result() else { continue };
        let text = String::from_utf8(sample.payload().to_bytes().into_owned()).ok()?;
        // Only a snapshot with a complete tick is worth more than watching.
        if serde_json::from_str::<serde_json::Value>(&text).is_ok_and(|v| v["tick"].is_u64()) {
            return Some(text);
        }
    }
    None
}

async fn run(args: Args, logs: Option<LogBuffer>) -> anyhow::Result<()> {
    let display = match logs {
        Some(logs) => Display::Dashboard(logs),
        None if args.json => Display::Json,
        None => Display::Plain,
    };
    // `--out`: created now (a path that cannot be written fails before anything runs), each
    // complete tick's row written as it completes, so the monitor's memory stays flat.
    let csv = match &args.out {
        Some(path) => {
            if path.exists() && !args.force {
                anyhow::bail!("--out {} exists: give --force to replace it", path.display());
            }
            let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
            let w = MetricsWriter::new(BufWriter::new(file)).with_context(|| path.display().to_string())?;
            Some(Arc::new(Mutex::new(Some(w))))
        }
        None => None,
    };
    let rows = match (&csv, &args.out) {
        (Some(csv), Some(path)) => {
            let (csv, path) = (Arc::clone(csv), path.clone());
            live::Rows::Stream(Box::new(move |row| {
                let mut guard = csv.lock().unwrap_or_else(PoisonError::into_inner);
                if let Some(w) = guard.as_mut()
                    && let Err(e) = w.write_row(row)
                {
                    // Said once; the live view goes on without the file.
                    tracing::error!(file = %path.display(), error = %e, "cannot write the metrics; no more rows go to it");
                    *guard = None;
                }
            }))
        }
        _ => live::Rows::Stream(Box::new(|_| {})),
    };
    // `--foxglove`: a WebSocket server of its own context, fed every complete tick.
    let (foxglove, on_tick) = match args.foxglove {
        Some(port) => {
            let ctx = foxglove::Context::new();
            let server = foxglove::WebSocketServer::new()
                .name("stmr-monitor")
                .context(&ctx)
                .bind(args.foxglove_host.clone(), port)
                .start()
                .await
                .with_context(|| format!("starting the Foxglove server on {}:{port}", args.foxglove_host))?;
            tracing::info!(
                "Foxglove: open a Foxglove WebSocket connection to ws://{}:{}",
                args.foxglove_host,
                server.port()
            );
            let channels = stmr_monitor::foxglove::Channels::new(&ctx);
            let hook: live::OnTick =
                Box::new(move |frame, reports, row, switches, _| channels.tick(frame, reports, row, switches));
            // The context must outlive the run: the server and the channels only refer to it.
            (Some((server, ctx)), Some(hook))
        }
        None => (None, None),
    };
    // `--web`: the page and its state, fed every complete tick once the scenario is known.
    let web = match args.web {
        Some(port) => {
            let listener = tokio::net::TcpListener::bind((args.web_host.as_str(), port))
                .await
                .with_context(|| format!("--web: listening on {}:{port}", args.web_host))?;
            let bound = listener.local_addr().map_or(port, |a| a.port());
            tracing::info!("web view: open http://{}:{bound}/", args.web_host);
            Some(listener)
        }
        None => None,
    };
    let on_tick = match web {
        None => on_tick,
        Some(listener) => {
            let state = stmr_monitor::web::WebState::live(args.zenoh.swarm()?.as_str());
            // Served until the process exits, so the page answers before the first tick.
            tokio::spawn(stmr_monitor::web::serve(listener, Arc::clone(&state), std::future::pending()));
            let mut fox = on_tick;
            let hook: live::OnTick = Box::new(move |frame, reports, row, switches, view| {
                if let Some(f) = fox.as_mut() {
                    f(frame, reports, row, switches, view);
                }
                state.tick(frame, reports, row, view);
            });
            Some(hook)
        }
    };
    let options = Options {
        swarm: args.zenoh.swarm()?,
        scenario_timeout: seconds("--scenario-timeout", args.scenario_timeout)?,
        once: args.once,
        exit_when_done: args.exit_when_done,
        display,
        rows,
        on_tick,
    };
    let session = args.zenoh.open(Mode::Client).await?;
    // A monitor already watching this swarm has seen more of the run than one starting now
    // (its union graph and attentional work start earlier): `--once` asks it first.
    if args.once
        && let Some(report) = running_monitor(&session, &options.swarm).await
    {
        session.close().await.map_err(|e| anyhow!("closing session: {e}"))?;
        println!("{report}");
        return Ok(());
    }
    let result = live::run(&session, options, shutdown_signal(args.parent_watch)).await;
    session.close().await.map_err(|e| anyhow!("closing session: {e}"))?;
    if let Some((server, _ctx)) = foxglove {
        server.stop().wait().await;
    }
    let Some(outcome) = result? else { return Ok(()) };
    let view = &outcome.view;
    if args.once || args.json {
        println!("{}", view.json());
    } else {
        if let Some(line) = view.line() {
            // Closed mid-run (`q`, Ctrl-C): the run goes on without this monitor.
            if view.finished {
                println!("final {line}");
            } else {
                println!("stopped watching; the run goes on. Last seen: {line}");
            }
        }
        for line in view.drop_lines() {
            println!("{line}");
        }
    }
    if let (Some(csv), Some(path)) = (csv, &args.out)
        && let Some(w) = csv.lock().unwrap_or_else(PoisonError::into_inner).take()
    {
        w.finish().with_context(|| path.display().to_string())?;
    }
    Ok(())
}
