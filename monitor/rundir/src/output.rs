//! The one overwrite rule of every command that writes a directory: a directory that is
//! missing or empty is used; one that holds only what this kind of output writes (recognised by
//! its file names, and by one of its own marks) is replaced with `--force`, and only those files
//! are removed; anything else in it is refused, naming what is there, with or without `--force`.
//! `--force` never clears `/`, the home directory, the working directory or one of its parents.

use std::path::{Component, Path, PathBuf};

/// What a kind of output directory holds, as patterns of relative paths (`*` stands for any
/// part of one path component, `**` for any number of whole components).
#[derive(Debug, Clone)]
pub struct Layout {
    /// What it is, for messages: "a run directory".
    pub what: &'static str,
    files: Vec<String>,
    /// Files that are this output's but never removed (a site CA's key).
    kept: Vec<String>,
    marks: Vec<String>,
    /// Whether what holds no recorded run (a start that failed) is cleared without `--force`.
    retry_clears: bool,
}

/// Files of a run directory, written by `stmr sim`, the world process and `stmr up`.
const RUN_FILES: &[&str] = &[
    "scenario.toml",
    "run.log",
    "trajectories.csv",
    "metrics.csv",
    "summary.json",
    "live-metrics.csv",
    "fleet.toml",
    "logs/*.log",
    "logs/*.jsonl",
];
/// Files of a report directory (`stmr-monitor report`).
const REPORT_FILES: &[&str] = &["report.md", "metrics.csv", "plots/*.png", "plots/*.svg"];

impl Layout {
    fn new(what: &'static str, files: impl IntoIterator<Item = String>, marks: &[&str]) -> Self {
        let marks = marks.iter().map(|m| (*m).to_owned()).collect();
        Self { what, files: files.into_iter().collect(), kept: Vec::new(), marks, retry_clears: false }
    }

    fn owned(patterns: &[&str]) -> impl Iterator<Item = String> {
        patterns.iter().map(|p| (*p).to_owned())
    }

    fn under(prefix: &str, patterns: &[&str]) -> impl Iterator<Item = String> {
        patterns.iter().map(move |p| format!("{prefix}/{p}"))
    }

    /// A run directory, with the report `stmr sim` and `stmr up` write into it.
    pub fn run() -> Self {
        let files = Self::owned(RUN_FILES).chain(Self::under("report", REPORT_FILES));
        let mut l = Self::new("a run directory", files, &["run.log", "summary.json", "scenario.toml"]);
        l.retry_clears = true;
        l
    }

    /// A report directory of `stmr-monitor report`.
    pub fn report() -> Self {
        Self::new("a report directory", Self::owned(REPORT_FILES), &["report.md", "metrics.csv"])
    }

    /// A comparison of `stmr-monitor compare`.
    pub fn compare() -> Self {
        let files = Self::owned(&["compare.md", "compare.csv", "plots/*.png", "plots/*.svg"]);
        Self::new("a comparison directory", files, &["compare.md"])
    }

    /// A sweep's directory (`stmr sweep`), with the run directories of `--keep-runs`.
    pub fn sweep() -> Self {
        let own = [
            "sweep.json",
            "done.jsonl",
            "runs.csv",
            "runs.json",
            "points.csv",
            "summary.md",
            "plots/*.png",
            "plots/*.svg",
        ];
        let files = Self::owned(&own).chain(Self::run().files.into_iter().map(|p| format!("runs/*/{p}")));
        Self::new("a sweep directory", files, &["sweep.json"])
    }

    /// The output of `stmr paper`.
    pub fn paper() -> Self {
        let own = ["paper.md", "claims.md", "claims.json", "figures/*.png", "figures/*.svg"];
        let files = Self::owned(&own).chain(Self::run().files.into_iter().map(|p| format!("runs/*/*/{p}")));
        Self::new("a paper directory", files, &["paper.md", "claims.json"])
    }

    /// A fleet's rendered deployment (`stmr deploy render`) or its bundles (`stmr deploy
    /// bundle`): robots' and base station's files, archives, and the site CA, which is kept.
    pub fn deployment() -> Self {
        let files = Self::owned(&["INSTALL.md", "fleet.toml", "base/**", "robot-*/**", "*.tar.gz"]);
        let mut l = Self::new("a rendered deployment", files, &["INSTALL.md", "fleet.toml", "base.tar.gz"]);
        l.kept = Self::owned(&["ca/*"]).collect();
        l
    }

    /// Man pages and completions (`stmr docs`).
    pub fn docs() -> Self {
        Self::new("a docs directory", Self::owned(&["man/*.1", "man/*.5", "completions/*/*"]), &["man/stmr.1"])
    }

    /// `stmr bench`'s scratch directory: its reports and the run directories of its runs.
    pub fn bench() -> Self {
        let own = ["bench.json", "soak.json", "scale.json", "scale.csv", "scale.png", "scale.svg", "processes.json"];
        let runs = Self::run()
            .files
            .into_iter()
            .flat_map(|p| ["lockstep-*", "realtime-*", "soak-*", "scale-*", "processes-*"].map(|d| format!("{d}/{p}")));
        Self::new(
            "a bench directory",
            Self::owned(&own).chain(runs),
            &["bench.json", "soak.json", "scale.json", "processes.json", "lockstep-*/run.log"],
        )
    }

    /// Does `rel` (a relative path, `/`-separated) belong to this layout?
    pub fn holds(&self, rel: &str) -> bool {
        self.files.iter().chain(&self.kept).any(|p| matches(p, rel))
    }

    fn keeps(&self, rel: &str) -> bool {
        self.kept.iter().any(|p| matches(p, rel))
    }

    /// Could `rel` be a directory on the way to one of this layout's files?
    fn leads_to(&self, rel: &str) -> bool {
        let depth = rel.split('/').count();
        self.files.iter().chain(&self.kept).any(|p| {
            let parts: Vec<&str> = p.split('/').collect();
            if parts.contains(&"**") {
                // A `**` pattern reaches any directory below its fixed prefix.
                let fixed: Vec<&str> = parts.iter().take_while(|s| **s != "**").copied().collect();
                let rel_parts: Vec<&str> = rel.split('/').collect();
                return rel_parts.iter().zip(&fixed).all(|(r, f)| glob(f, r));
            }
            depth < parts.len() && matches(&parts[..depth].join("/"), rel)
        })
    }
}

/// Does `pattern` match the whole of `path` (both `/`-separated)?
fn matches(pattern: &str, path: &str) -> bool {
    fn go(p: &[&str], s: &[&str]) -> bool {
        match (p.first(), s.first()) {
            (None, None) => true,
            // A final `**` stands for at least one component (a file below the directory).
            (Some(&"**"), _) => (usize::from(p.len() == 1)..=s.len()).any(|k| go(&p[1..], &s[k..])),
            (Some(pp), Some(ss)) => glob(pp, ss) && go(&p[1..], &s[1..]),
            _ => false,
        }
    }
    let p: Vec<&str> = pattern.split('/').collect();
    let s: Vec<&str> = path.split('/').collect();
    go(&p, &s)
}

/// One component against a pattern where `*` matches any run of characters.
fn glob(pattern: &str, name: &str) -> bool {
    let Some((head, rest)) = pattern.split_once('*') else { return pattern == name };
    let Some(mut left) = name.strip_prefix(head) else { return false };
    let pieces: Vec<&str> = rest.split('*').collect();
    for (i, piece) in pieces.iter().enumerate() {
        if i == pieces.len() - 1 {
            return left.len() >= piece.len() && left.ends_with(piece);
        }
        match left.find(piece) {
            Some(at) => left = &left[at + piece.len()..],
            None => return false,
        }
    }
    true
}

#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{}: not a directory", .0.display())]
    NotADirectory(PathBuf),
    #[error(
        "{} holds files that are not {what}'s, so nothing there was removed: {}{}; choose another directory",
        .dir.display(), .foreign.join(", "), and_more(*.more)
    )]
    Foreign { dir: PathBuf, what: &'static str, foreign: Vec<String>, more: usize },
    #[error("{} holds {} already; choose another directory, or add --force to replace it", .0.display(), .1)]
    Taken(PathBuf, &'static str),
    #[error("--force will not clear {} ({why}); give a directory of its own", .dir.display())]
    Refused { dir: PathBuf, why: &'static str },
    #[error("{what} {}: {source}", .path.display())]
    Io { what: &'static str, path: PathBuf, source: std::io::Error },
}

fn and_more(n: usize) -> String {
    if n == 0 { String::new() } else { format!(" and {n} more") }
}

fn io<'a>(what: &'static str, path: &'a Path) -> impl FnOnce(std::io::Error) -> OutputError + 'a {
    move |source| OutputError::Io { what, path: path.to_owned(), source }
}

/// A directory an output may write, claimed under the rule above.
#[derive(Debug)]
pub struct Claimed {
    pub dir: PathBuf,
    created: bool,
    layout: Layout,
}

/// What a directory holds, sorted: the layout's files and directories, and what is foreign.
#[derive(Debug, Default)]
struct Contents {
    ours: Vec<PathBuf>,
    dirs: Vec<PathBuf>,
    foreign: Vec<String>,
    marked: bool,
}

fn survey(dir: &Path, layout: &Layout) -> Result<Contents, OutputError> {
    let mut c = Contents::default();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let mut entries: Vec<_> = std::fs::read_dir(&d)
            .map_err(io("reading", &d))?
            .collect::<Result<Vec<_>, _>>()
            .map_err(io("reading", &d))?;
        entries.sort_by_key(std::fs::DirEntry::file_name);
        for e in entries {
            let path = e.path();
            let rel = relative(dir, &path);
            // Symbolic links are never followed: a link is a file here.
            let is_dir = e.file_type().map_err(io("reading", &path))?.is_dir();
            if is_dir && layout.leads_to(&rel) {
                c.dirs.push(path.clone());
                stack.push(path);
            } else if !is_dir && layout.holds(&rel) {
                c.marked |= layout.marks.iter().any(|m| matches(m, &rel));
                if !layout.keeps(&rel) {
                    c.ours.push(path);
                }
            } else {
                c.foreign.push(if is_dir { format!("{rel}/") } else { rel });
            }
        }
    }
    c.foreign.sort();
    Ok(c)
}

fn relative(base: &Path, path: &Path) -> String {
    let rel = path.strip_prefix(base).unwrap_or(path);
    let parts: Vec<String> = rel
        .components()
        .filter_map(|c| match c {
            Component::Normal(s) => Some(s.to_string_lossy().into_owned()),
            _ => None,
        })
        .collect();
    parts.join("/")
}

/// Why `--force` may not clear `dir`, if it may not.
fn forbidden(dir: &Path) -> Option<&'static str> {
    let canon = dir.canonicalize().ok()?;
    if canon.parent().is_none() {
        return Some("the root directory");
    }
    if std::env::var_os("HOME").and_then(|h| PathBuf::from(h).canonicalize().ok()).is_some_and(|h| h == canon) {
        return Some("the home directory");
    }
    match std::env::current_dir().ok().and_then(|c| c.canonicalize().ok()) {
        Some(cwd) if cwd == canon => Some("the working directory"),
        Some(cwd) if cwd.starts_with(&canon) => Some("a parent of the working directory"),
        _ => None,
    }
}

/// Does `dir` hold a recorded run: a summary, or at least one tick in its run log?
#[must_use]
pub fn recorded(dir: &Path) -> bool {
    use crate::runlog::{Record, parse_log};
    dir.join(crate::SUMMARY_FILE).is_file()
        || std::fs::read(dir.join("run.log"))
            .is_ok_and(|b| parse_log(&b).records.iter().any(|r| matches!(r, Record::Tick { .. })))
}

/// Claim `dir` for an output of `layout`: create it when missing; with `force`, remove the
/// layout's files from it (only those). A directory that holds only what an earlier start of
/// the same kind left before writing any of its marks is reused without `--force`.
pub fn claim(dir: &Path, layout: Layout, force: bool) -> Result<Claimed, OutputError> {
    if !dir.exists() {
        std::fs::create_dir_all(dir).map_err(io("creating", dir))?;
        return Ok(Claimed { dir: dir.to_owned(), created: true, layout });
    }
    if !dir.is_dir() {
        return Err(OutputError::NotADirectory(dir.to_owned()));
    }
    let c = survey(dir, &layout)?;
    if !c.foreign.is_empty() || (!c.ours.is_empty() && !c.marked) {
        let mut foreign = c.foreign;
        if foreign.is_empty() {
            // Only names that could be ours, but none of the files that say a directory is ours.
            foreign = c.ours.iter().map(|p| relative(dir, p)).collect();
        }
        let shown = foreign.len().min(5);
        let more = foreign.len() - shown;
        foreign.truncate(shown);
        return Err(OutputError::Foreign { dir: dir.to_owned(), what: layout.what, foreign, more });
    }
    if c.ours.is_empty() {
        return Ok(Claimed { dir: dir.to_owned(), created: false, layout });
    }
    // A start that failed before its first tick left only its own files: a retry may use them.
    let unrecorded = layout.retry_clears && !recorded(dir);
    if !force && !unrecorded {
        return Err(OutputError::Taken(dir.to_owned(), layout.what));
    }
    if let Some(why) = forbidden(dir).filter(|_| !unrecorded) {
        return Err(OutputError::Refused { dir: dir.to_owned(), why });
    }
    remove(dir, c)?;
    Ok(Claimed { dir: dir.to_owned(), created: false, layout })
}

/// `base`, or when that is taken, the first free `base-run<k>` (k = 2, 3, …): a second run of the
/// same scenario and seed never reads as another seed.
pub fn numbered(base: &Path) -> impl Iterator<Item = PathBuf> + '_ {
    let name = base.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    std::iter::once(base.to_path_buf()).chain((2..10_000).map(move |k| base.with_file_name(format!("{name}-run{k}"))))
}

/// The first of [`numbered`] that a recording process may use.
pub fn free_run_dir(base: &Path) -> Result<PathBuf, OutputError> {
    numbered(base)
        .find(|p| claim_for_recording(p, false).is_ok())
        .ok_or_else(|| OutputError::Taken(base.to_path_buf(), "a run directory, as do the next 9,998"))
}

/// The directory a recording process writes: `out` under [`claim_for_recording`], else the
/// first free of [`numbered`] `base`.
pub fn recording_dir(out: Option<&Path>, base: &Path, force: bool) -> Result<PathBuf, OutputError> {
    match out {
        Some(out) => claim_for_recording(out, force).map(|()| out.to_path_buf()),
        None => free_run_dir(base),
    }
}

/// Claim a run directory for a process that records into it, perhaps one its launcher has
/// started (a scenario file and logs, no recorded run): as [`claim`], except that what holds no
/// recorded run is left as it is. Only a recorded run needs `--force`.
pub fn claim_for_recording(dir: &Path, force: bool) -> Result<(), OutputError> {
    if dir.is_dir() && !recorded(dir) {
        let c = survey(dir, &Layout::run())?;
        if c.foreign.is_empty() {
            return Ok(());
        }
    }
    claim(dir, Layout::run(), force).map(|_| ())
}

/// Remove the files of a survey, then its directories that are left empty (deepest first).
fn remove(dir: &Path, c: Contents) -> Result<(), OutputError> {
    for f in &c.ours {
        std::fs::remove_file(f).map_err(io("removing", f))?;
    }
    let mut dirs = c.dirs;
    dirs.sort_by_key(|d| std::cmp::Reverse(d.components().count()));
    for d in dirs.iter().filter(|d| d.as_path() != dir) {
        // A directory that still holds something (written meanwhile) stays.
        let _ = std::fs::remove_dir(d);
    }
    Ok(())
}

impl Claimed {
    /// Has a run recorded anything worth keeping here?
    #[must_use]
    pub fn recorded(&self) -> bool {
        recorded(&self.dir)
    }

    /// Do the logs of this directory say anything (a failed start's reasons)?
    #[must_use]
    pub fn has_logs(&self) -> bool {
        std::fs::read_dir(self.dir.join("logs"))
            .is_ok_and(|d| d.flatten().any(|e| e.metadata().is_ok_and(|m| m.len() > 0)))
    }

    /// Undo a start that wrote nothing worth keeping: remove what of the layout is in the
    /// directory, and the directory itself if this claim created it.
    pub fn abandon(self) -> Result<(), OutputError> {
        if !self.dir.is_dir() {
            return Ok(());
        }
        let c = survey(&self.dir, &self.layout)?;
        remove(&self.dir, Contents { foreign: Vec::new(), ..c })?;
        if self.created {
            let _ = std::fs::remove_dir(&self.dir);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn put(dir: &Path, rel: &str) {
        let p = dir.join(rel);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, rel).unwrap();
    }

    fn files(dir: &Path) -> Vec<String> {
        let mut out = Vec::new();
        let mut stack = vec![dir.to_path_buf()];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).unwrap() {
                let e = e.unwrap();
                if e.file_type().unwrap().is_dir() {
                    stack.push(e.path());
                } else {
                    out.push(relative(dir, &e.path()));
                }
            }
        }
        out.sort();
        out
    }

    #[test]
    fn patterns() {
        assert!(matches("logs/*.log", "logs/world.log"));
        assert!(!matches("logs/*.log", "logs/world.txt"));
        assert!(!matches("logs/*.log", "logs/sub/world.log"));
        assert!(matches("robot-*/**", "robot-3/etc/stmr/agent.toml"));
        assert!(!matches("robot-*/**", "robot-3"));
        assert!(matches("runs/*/*/report/plots/*.png", "runs/sim1/ic1/report/plots/lambda2.png"));
        assert!(glob("a*b*c", "aXXbYc") && !glob("a*b*c", "aXXc") && glob("*", "") && glob("x*", "x"));
    }

    #[test]
    fn a_missing_or_empty_directory_is_used() {
        let tmp = tempfile::tempdir().unwrap();
        let fresh = tmp.path().join("a/b");
        let c = claim(&fresh, Layout::run(), false).unwrap();
        assert!(fresh.is_dir());
        c.abandon().unwrap();
        assert!(!fresh.exists(), "a directory the claim made goes with an abandoned start");
        let empty = tmp.path().join("e");
        std::fs::create_dir(&empty).unwrap();
        claim(&empty, Layout::run(), false).unwrap().abandon().unwrap();
        assert!(empty.is_dir(), "a directory the user made stays");
    }

    #[test]
    fn force_removes_only_a_run_directorys_files() {
        let tmp = tempfile::tempdir().unwrap();
        let run = tmp.path();
        for f in ["scenario.toml", "summary.json", "logs/world.log", "report/plots/l.png", "report/report.md"] {
            put(run, f);
        }
        let e = claim(run, Layout::run(), false).unwrap_err();
        assert!(matches!(e, OutputError::Taken(..)), "{e}");
        assert!(e.to_string().contains("--force"));
        claim(run, Layout::run(), true).unwrap();
        assert_eq!(files(run), Vec::<String>::new());
        assert!(run.is_dir());
    }

    #[test]
    fn foreign_files_are_refused_and_kept_even_with_force() {
        let tmp = tempfile::tempdir().unwrap();
        let run = tmp.path();
        for f in ["run.log", "summary.json", "notes.txt", "sub/thesis.tex", "logs/mine.csv", "report/plots/a.png"] {
            put(run, f);
        }
        std::fs::create_dir(run.join("emptydir")).unwrap();
        let before = files(run);
        for force in [false, true] {
            let e = claim(run, Layout::run(), force).unwrap_err().to_string();
            for name in ["notes.txt", "sub/", "logs/mine.csv", "emptydir/"] {
                assert!(e.contains(name), "{e}");
            }
            assert!(e.contains("nothing there was removed"), "{e}");
            assert_eq!(files(run), before);
        }
    }

    #[test]
    fn a_failed_start_is_cleared_by_the_retry_and_a_recorded_run_is_not() {
        let tmp = tempfile::tempdir().unwrap();
        put(tmp.path(), "scenario.toml");
        put(tmp.path(), "logs/world.log");
        claim(tmp.path(), Layout::run(), false).unwrap();
        assert_eq!(files(tmp.path()), Vec::<String>::new());
        // A run log with a header only: nothing ran.
        let scenario = stmr_config::Scenario::from_toml_str("agents = 2\n", "s.toml").unwrap();
        let rec = crate::Recorder::create(tmp.path(), &scenario, None, "test").unwrap();
        drop(rec);
        claim(tmp.path(), Layout::run(), false).unwrap();
        // A run log with a tick is a run.
        let log = std::fs::File::create(tmp.path().join("run.log")).unwrap();
        let mut w = crate::runlog::LogWriter::new(log).unwrap();
        w.write(&crate::runlog::Record::Header { scenario: Box::new(scenario), mode: None, writer: "t".into() })
            .unwrap();
        let frame = stmr_proto::PoseFrame { tick: 0, stamp: 0.0, poses: vec![] };
        w.write(&crate::runlog::Record::Tick { t: 0.0, frame, commands: vec![], reports: vec![] }).unwrap();
        drop(w);
        assert!(matches!(claim(tmp.path(), Layout::run(), false), Err(OutputError::Taken(..))));
        assert!(tmp.path().join("run.log").is_file());
    }

    #[test]
    fn a_recording_process_keeps_what_its_launcher_wrote_and_refuses_a_recorded_run() {
        let tmp = tempfile::tempdir().unwrap();
        put(tmp.path(), "scenario.toml");
        put(tmp.path(), "logs/world.log");
        claim_for_recording(tmp.path(), false).unwrap();
        assert_eq!(files(tmp.path()), vec!["logs/world.log".to_owned(), "scenario.toml".to_owned()]);
        put(tmp.path(), "summary.json");
        assert!(matches!(claim_for_recording(tmp.path(), false), Err(OutputError::Taken(..))));
        put(tmp.path(), "mine.txt");
        assert!(matches!(claim_for_recording(tmp.path(), true), Err(OutputError::Foreign { .. })));
        std::fs::remove_file(tmp.path().join("mine.txt")).unwrap();
        claim_for_recording(tmp.path(), true).unwrap();
        assert_eq!(files(tmp.path()), Vec::<String>::new());
    }

    #[test]
    fn files_with_our_names_but_no_mark_are_not_ours() {
        let tmp = tempfile::tempdir().unwrap();
        put(tmp.path(), "metrics.csv");
        let e = claim(tmp.path(), Layout::run(), true).unwrap_err();
        assert!(matches!(e, OutputError::Foreign { .. }), "{e}");
        assert!(tmp.path().join("metrics.csv").is_file());
    }

    #[test]
    fn force_never_clears_the_working_directory_or_its_parents() {
        let tmp = tempfile::tempdir().unwrap();
        put(tmp.path(), "run.log");
        // A parent of the working directory, whatever runs this test.
        let cwd = std::env::current_dir().unwrap();
        let root = cwd.ancestors().last().unwrap().to_path_buf();
        assert_eq!(forbidden(&root), Some("the root directory"));
        assert!(forbidden(cwd.parent().unwrap()).is_some());
        assert_eq!(forbidden(&cwd), Some("the working directory"));
        assert_eq!(forbidden(tmp.path()), None);
    }

    #[test]
    fn a_paper_directory_holds_run_directories() {
        let tmp = tempfile::tempdir().unwrap();
        for f in ["paper.md", "claims.json", "figures/sim1a.png", "runs/sim1/ic1/run.log", "runs/sim1/ic1/logs/w.log"] {
            put(tmp.path(), f);
        }
        claim(tmp.path(), Layout::paper(), true).unwrap();
        assert_eq!(files(tmp.path()), Vec::<String>::new());
        put(tmp.path(), "paper.md");
        put(tmp.path(), "runs/sim1/ic1/mine.txt");
        assert!(claim(tmp.path(), Layout::paper(), true).is_err());
        assert_eq!(files(tmp.path()), vec!["paper.md".to_owned(), "runs/sim1/ic1/mine.txt".to_owned()]);
    }
}
