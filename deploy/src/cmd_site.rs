//! `stmr deploy render|bundle`, `stmr docs` and `stmr router`'s arguments, and what they say.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Subcommand;
use stmr_rundir::output;
use stmr_site::write::{Security, Written};

use crate::out;

#[derive(Debug, clap::Args)]
pub struct DocsArgs {
    /// Output directory: `man/NAME.1` (and `man/NAME-SUBCOMMAND.1`) and
    /// `completions/{bash,zsh,fish}/…` are written there. Earlier ones are not replaced without
    /// --force.
    #[arg(long, default_value = "docs-out")]
    out: PathBuf,
    /// Replace what an earlier `stmr docs` left in --out: only its own files are removed, and
    /// a directory holding anything else is refused.
    #[arg(long)]
    force: bool,
}

#[derive(Debug, Subcommand)]
pub enum DeployCommand {
    /// Write, from a fleet file, every robot's agent config, systemd unit, Zenoh client config and
    /// zenoh-bridge-ros2dds config, and the base station's router and relay configs and units.
    Render(RenderArgs),
    /// One installable archive per robot (agent binary, configs, TLS material, units and an
    /// install.sh that checks its manifest) and one for the base station.
    Bundle(BundleArgs),
}

#[derive(Debug, clap::Args)]
pub struct BundleArgs {
    /// Fleet file (TOML).
    fleet: PathBuf,
    /// Output directory: robot-<id>.tar.gz, base.tar.gz (and their unpacked trees); the site CA
    /// in OUT/ca/ (made, or reused from there; its key never goes into a bundle).
    #[arg(long)]
    out: PathBuf,
    /// Replace what an earlier bundle left in --out: only its own files are removed (never the site CA), and
    /// a directory holding anything else is refused.
    #[arg(long)]
    force: bool,
    /// The robots' target, e.g. aarch64-unknown-linux-gnu (a Raspberry Pi's Ubuntu arm64): the
    /// agent is taken from target/<TARGET>/release/stmr-agent unless --agent names it.
    #[arg(long, value_name = "TRIPLE")]
    target: Option<String>,
    /// The agent binary to bundle [default: from --target, else the stmr-agent next to this binary].
    #[arg(long, value_name = "FILE")]
    agent: Option<PathBuf>,
    /// Where the base station's stmr, stmr-world and stmr-monitor are [default: next to this binary].
    #[arg(long, value_name = "DIR")]
    base_bin_dir: Option<PathBuf>,
    #[command(flatten)]
    site: SiteArgs,
}

#[derive(Debug, clap::Args)]
pub struct RenderArgs {
    /// Fleet file (TOML), e.g. deploy/fleets/turtlebot-5.toml.
    fleet: PathBuf,
    /// Output directory (created). An earlier render there is not replaced without --force;
    /// its site CA (OUT/ca/) is always kept and reused.
    #[arg(long)]
    out: PathBuf,
    /// Replace what an earlier render left in --out: only its own files are removed (never the site CA), and
    /// a directory holding anything else is refused.
    #[arg(long)]
    force: bool,
    /// A secured deployment, the default: TLS with a certificate per process, signed by a site
    /// CA (made in OUT/ca/, or reused from there), and deny-by-default access control on the
    /// router. Kept for scripts that name it.
    #[arg(long, hide = true, conflicts_with = "insecure")]
    tls: bool,
    #[command(flatten)]
    site: SiteArgs,
}

/// How a deployment (`render`, `bundle`) is secured.
#[derive(Debug, clap::Args)]
pub struct SiteArgs {
    /// An open deployment: plain TCP and no access control. Anyone who can reach the router can
    /// then drive every robot (publish its commands or its `cmd_vel`), forge the world's frames
    /// and read everything. For an isolated bench network only.
    #[arg(long)]
    insecure: bool,
    /// Another name or address of the router in its certificate (besides the fleet's router host),
    /// e.g. `--tls-san localhost --tls-san 127.0.0.1`.
    #[arg(long, value_name = "NAME", conflicts_with = "insecure")]
    tls_san: Vec<String>,
    /// Validity of the process certificates, in days (a new CA gets ten times this).
    #[arg(long, value_name = "DAYS", default_value_t = 365, conflicts_with = "insecure", value_parser = clap::value_parser!(u32).range(1..=36500))]
    tls_days: u32,
}

impl SiteArgs {
    /// How the site is secured, or `None` for an open deployment, after saying what that allows.
    fn security(&self, fleet: &stmr_config::fleet::Fleet) -> Option<Security> {
        if self.insecure {
            eprintln!(
                "warning: an open deployment (--insecure): plain TCP, no access control. Anyone who can reach {} can \
                 drive every robot, forge the world's frames and read everything.",
                fleet.router
            );
            return None;
        }
        Some(Security { sans: self.tls_san.clone(), days: self.tls_days })
    }
}

#[derive(Debug, clap::Args)]
pub struct RouterArgs {
    /// Endpoint(s) to listen on [default: the config file's, or tcp/0.0.0.0:7447].
    #[arg(long)]
    listen: Vec<String>,
    /// The router(s) of other hosts to link to, e.g. `tcp/10.0.0.1:7447`: one router per host,
    /// each host's processes its clients, and Zenoh forwards each key only to the hosts that
    /// subscribed to it (docs/hosts.md). Retried until they answer.
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// A Zenoh JSON5 configuration file, applied first (TLS, access control; e.g. the
    /// `base/zenoh-router.json5` of `stmr deploy render`).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// The most messages a second one client's link may put on `frame` and on `cmd/*` (0:
    /// none); a configuration file's own `downsampling` wins.
    #[arg(long, value_name = "HZ", default_value_t = stmr_net::LINK_LIMIT_HZ)]
    link_limit: f64,
}

/// The four binaries' man pages and completions, each asked of the binary itself (installed
/// next to this one).
pub fn docs(args: &DocsArgs) -> anyhow::Result<()> {
    let me = std::env::current_exe().context("finding this executable")?;
    let dir = me.parent().context("the directory of this executable")?;
    output::claim(&args.out, output::Layout::docs(), args.force)?;
    let written = stmr_net::docs::collect(dir, &args.out, &["stmr", "stmr-agent", "stmr-world", "stmr-monitor"])?;
    let page = args.out.join("man/stmr-scenario.5");
    std::fs::write(&page, scenario_man_page()).with_context(|| format!("writing {}", page.display()))?;
    out!(
        "wrote {written} completion scripts to {0}/completions/<shell>/ and the man pages to {0}/man/ (`man -l {0}/man/stmr.1`; the scenario file format: `man -l {0}/man/stmr-scenario.5`)",
        args.out.display()
    );
    Ok(())
}

/// docs/running.md, whose "Scenario files" section is the format's one description.
const RUNNING_MD: &str = include_str!("../../docs/running.md");

/// The annotated scenario of docs/running.md ("Scenario files"): every key with its default.
#[must_use]
pub fn scenario_format() -> String {
    let section = RUNNING_MD.split_once("## Scenario files").map_or("", |(_, rest)| rest);
    let block = section.split_once("```toml\n").map_or("", |(_, rest)| rest);
    block.split_once("```").map_or("", |(toml, _)| toml).to_owned()
}

/// `stmr-scenario(5)`: the scenario file format as a man page.
fn scenario_man_page() -> String {
    // roff: a leading dot or quote starts a request, a backslash an escape.
    let escape = |line: &str| {
        let line = line.replace('\\', "\\e");
        if line.starts_with(['.', '\'']) { format!("\\&{line}") } else { line }
    };
    let body: Vec<String> = scenario_format().lines().map(escape).collect();
    format!(
        ".TH STMR-SCENARIO 5 \"\" \"stmr {}\" \"File formats\"\n.SH NAME\nstmr-scenario \\- the scenario files of stmr sim, stmr up and stmr sweep\n\
         .SH DESCRIPTION\nA scenario is a TOML file. Unknown keys are errors, naming the file, line and field. Every section \
         and key but \\fBagents\\fR is optional; the defaults are those shown. \\fBname\\fR defaults to the file's name. \
         Built-in scenarios: \\fBstmr scenarios\\fR.\n.SH FORMAT\n.nf\n{}\n.fi\n.SH SEE ALSO\n\\fBstmr\\fR(1), \
         docs/running.md and docs/perception.md in the source.\n",
        env!("CARGO_PKG_VERSION"),
        body.join("\n")
    )
}

fn fleet(path: &Path, what: &str) -> anyhow::Result<(stmr_config::fleet::Fleet, String)> {
    let (fleet, text) = stmr_config::cli::load_fleet(path)?;
    for w in stmr_site::render::warnings(&fleet) {
        eprintln!("stmr deploy {what}: warning: {}: {w}", path.display());
    }
    Ok((fleet, text))
}

fn said_ca(w: &Written, out: &Path) {
    if w.ca_reused {
        out!("signed with the existing site CA {}", out.join("ca/ca.pem").display());
    }
}

pub fn render(args: &RenderArgs) -> anyhow::Result<()> {
    let (fleet, text) = fleet(&args.fleet, "render")?;
    let security = args.site.security(&fleet);
    let w = stmr_site::write::render_to(&args.out, &fleet, &text, security.as_ref(), args.force)?;
    said_ca(&w, &args.out);
    out!(
        "wrote {} files for {} robots into {} (see {}/INSTALL.md)",
        w.files,
        fleet.robots.len(),
        args.out.display(),
        args.out.display()
    );
    Ok(())
}

pub fn bundle(args: &BundleArgs) -> anyhow::Result<()> {
    let (fleet, text) = fleet(&args.fleet, "bundle")?;
    let security = args.site.security(&fleet);
    let here = std::env::current_exe().context("finding this executable")?;
    let here = here.parent().context("the directory of this executable")?.to_path_buf();
    let agent = match (&args.agent, &args.target) {
        (Some(a), _) => a.clone(),
        (None, Some(t)) => PathBuf::from("target").join(t).join("release/stmr-agent"),
        (None, None) => here.join("stmr-agent"),
    };
    let base_bin = args.base_bin_dir.clone().unwrap_or(here);
    let w = stmr_site::write::bundle_to(&args.out, &fleet, &text, security.as_ref(), args.force, &agent, &base_bin)?;
    said_ca(&w, &args.out);
    for (a, size) in &w.archives {
        out!("{} ({:.1} MiB)", a.display(), *size as f64 / 1_048_576.0);
    }
    out!(
        "on each robot: tar xzf robot-<id>.tar.gz && sudo robot-<id>/install.sh (--dry-run first to see what it does); on the base station the same with base.tar.gz"
    );
    Ok(())
}

pub async fn router(args: RouterArgs) -> anyhow::Result<()> {
    let shutdown = stmr_net::shutdown_signal(false);
    Ok(stmr_run::up::router(&args.listen, &args.connect, args.config.as_deref(), args.link_limit, shutdown).await?)
}
