//! Shell completions and man pages, generated from each binary's own clap definition, so they
//! never disagree with `--help`. Every binary answers two hidden first arguments:
//!
//! - `--completions SHELL` (bash, zsh, fish, elvish, powershell): the completion script on
//!   standard output;
//! - `--man-page`: its man page (roff) on standard output, subcommands included; `--man-page DIR`
//!   writes one page per command and subcommand into DIR instead.
//!
//! `stmr docs --out DIR` collects them for all four binaries. A third, `--check-args ARGS…`,
//! only parses ARGS as this binary would (exit 0, or clap's error and 2), so the command lines
//! in the documentation are tested against the binaries as built.

use std::io::Write;
use std::process::ExitCode;

use clap::CommandFactory;

/// The end of every binary's `--help`: the two documentation arguments, which clap does not
/// list (they are answered before it parses).
pub const AFTER_HELP: &str = "Documentation: `--man-page [DIR]` writes this command's man page (to standard output, or one page per subcommand into DIR); `--completions SHELL` prints its completion script for bash, zsh, fish, elvish or powershell. The scenario file format: docs/running.md, \"Scenario files\".";

/// When the first argument asks for completions or a man page, write them for `C` and return
/// the exit status; otherwise `None` (parse the arguments as usual). Call first in `main`.
#[must_use]
pub fn generate<C: CommandFactory>() -> Option<ExitCode> {
    let mut args = std::env::args().skip(1);
    let first = args.next()?;
    let mut cmd = C::command();
    let name = cmd.get_name().to_owned();
    let mut out = std::io::stdout().lock();
    let result = match first.as_str() {
        "--completions" => {
            let Some(shell) = args.next().and_then(|s| s.parse::<clap_complete::Shell>().ok()) else {
                eprintln!("{name}: --completions takes one of bash, zsh, fish, elvish, powershell");
                return Some(ExitCode::FAILURE);
            };
            clap_complete::generate(shell, &mut cmd, name.clone(), &mut out);
            Ok(())
        }
        // With a directory: one page per command and (visible) subcommand, `stmr-sim.1` and so on.
        "--man-page" => match args.next() {
            Some(dir) => clap_mangen::generate_to(cmd, &dir),
            None => man_page(&cmd, &mut out),
        },
        "--check-args" => {
            let line = std::iter::once(name.clone()).chain(args);
            return Some(match cmd.try_get_matches_from(line) {
                Ok(_) => ExitCode::SUCCESS,
                Err(e)
                    if matches!(
                        e.kind(),
                        clap::error::ErrorKind::DisplayHelp | clap::error::ErrorKind::DisplayVersion
                    ) =>
                {
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    let _ = e.print();
                    ExitCode::from(2)
                }
            });
        }
        _ => return None,
    };
    match result.and_then(|()| out.flush()) {
        Ok(()) => Some(ExitCode::SUCCESS),
        // A closed pipe (`… --man-page | head`) is the reader's choice, not an error.
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Some(ExitCode::SUCCESS),
        Err(e) => {
            eprintln!("{name}: writing: {e}");
            Some(ExitCode::FAILURE)
        }
    }
}

/// The man page of `cmd`, then one section per subcommand (its name, about and options).
fn man_page(cmd: &clap::Command, out: &mut dyn Write) -> std::io::Result<()> {
    let cmd = cmd.clone().disable_help_subcommand(true);
    clap_mangen::Man::new(cmd.clone()).render(out)?;
    for sub in cmd.get_subcommands().filter(|s| !s.is_hide_set()) {
        let sub = sub.clone().name(format!("{} {}", cmd.get_name(), sub.get_name()));
        let man = clap_mangen::Man::new(sub);
        man.render_name_section(out)?;
        man.render_synopsis_section(out)?;
        man.render_description_section(out)?;
        man.render_options_section(out)?;
    }
    Ok(())
}

/// `stmr docs`: the man pages and completions of each of `names`, asked of the binaries
/// themselves (in `bin_dir`), written under `out` (`man/`, `completions/<shell>/`). Returns the
/// number of completion scripts written.
pub fn collect(bin_dir: &std::path::Path, out: &std::path::Path, names: &[&str]) -> std::io::Result<usize> {
    use std::io::{Error, ErrorKind};
    // Where each shell looks for them: bash-completion's name, zsh's `_name`, fish's `name.fish`.
    let shells = [("bash", "", ""), ("zsh", "_", ""), ("fish", "", ".fish")];
    let mut written = 0;
    for name in names {
        let bin = bin_dir.join(name);
        let run = |args: &[&std::ffi::OsStr]| -> std::io::Result<Vec<u8>> {
            let o = std::process::Command::new(&bin).args(args).output().map_err(|e| {
                Error::new(e.kind(), format!("running {} (build every binary first: cargo build): {e}", bin.display()))
            })?;
            if !o.status.success() {
                let err = String::from_utf8_lossy(&o.stderr);
                return Err(Error::other(format!("{}: {}", bin.display(), err.trim())));
            }
            Ok(o.stdout)
        };
        let man = out.join("man");
        std::fs::create_dir_all(&man)?;
        run(&["--man-page".as_ref(), man.as_os_str()])?;
        for (shell, prefix, suffix) in shells {
            let path = out.join("completions").join(shell).join(format!("{prefix}{name}{suffix}"));
            let bytes = run(&["--completions".as_ref(), shell.as_ref()])?;
            let parent = path.parent().ok_or_else(|| Error::new(ErrorKind::InvalidInput, "no parent"))?;
            std::fs::create_dir_all(parent)?;
            std::fs::write(&path, bytes)
                .map_err(|e| Error::new(e.kind(), format!("writing {}: {e}", path.display())))?;
            written += 1;
        }
    }
    Ok(written)
}
