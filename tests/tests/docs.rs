//! The documentation cannot go stale: every relative link in README.md and docs/ (and the
//! deploy README) resolves, to a heading that exists where it names one, and every command line
//! of ours shown in them parses with the binaries as built.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::path::{Path, PathBuf};
use std::process::Command;

use stmr_tests::bin;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// README.md, deploy/README.md and every page under docs/.
fn pages() -> Vec<PathBuf> {
    let root = repo();
    let mut out = vec![root.join("README.md"), root.join("deploy/README.md")];
    let mut stack = vec![root.join("docs")];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "md") {
                out.push(p);
            }
        }
    }
    out.sort();
    out.retain(|p| p.is_file());
    out
}

/// The text of a page outside its fenced code blocks, and the code blocks' lines.
fn split(text: &str) -> (String, Vec<(usize, String)>) {
    let (mut prose, mut code) = (String::new(), Vec::new());
    let mut fence: Option<String> = None;
    for (i, line) in text.lines().enumerate() {
        let t = line.trim_start();
        if let Some(lang) = t.strip_prefix("```") {
            fence = match fence {
                Some(_) => None,
                None => Some(lang.trim().to_owned()),
            };
            prose.push('\n');
            continue;
        }
        match &fence {
            Some(lang) if ["sh", "bash", "shell", "console", ""].contains(&lang.as_str()) => {
                code.push((i + 1, line.to_owned()));
                prose.push('\n');
            }
            Some(_) => prose.push('\n'),
            None => {
                prose.push_str(line);
                prose.push('\n');
            }
        }
    }
    (prose, code)
}

/// GitHub's anchor of a heading.
fn slug(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

fn anchors(text: &str) -> Vec<String> {
    let (prose, _) = split(text);
    prose.lines().filter_map(|l| l.strip_prefix('#')).map(|h| slug(h.trim_start_matches('#'))).collect()
}

/// Every `](target)` of the prose.
fn links(prose: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    for (i, line) in prose.lines().enumerate() {
        let mut rest = line;
        while let Some(at) = rest.find("](") {
            let tail = &rest[at + 2..];
            let Some(end) = tail.find(')') else { break };
            out.push((i + 1, tail[..end].split_whitespace().next().unwrap_or("").to_owned()));
            rest = &tail[end..];
        }
    }
    out
}

#[test]
fn every_relative_link_resolves() {
    let mut broken = Vec::new();
    for page in pages() {
        let text = std::fs::read_to_string(&page).unwrap();
        let (prose, _) = split(&text);
        for (line, target) in links(&prose) {
            if target.is_empty() || target.contains("://") || target.starts_with("mailto:") {
                continue;
            }
            let (path, anchor) = target.split_once('#').map_or((target.as_str(), None), |(p, a)| (p, Some(a)));
            let file = if path.is_empty() { page.clone() } else { page.parent().unwrap().join(path) };
            let at = format!("{}:{line}: {target}", page.strip_prefix(repo()).unwrap().display());
            if !file.exists() {
                broken.push(format!("{at}: no such file"));
                continue;
            }
            if let Some(a) = anchor
                && file.extension().is_some_and(|x| x == "md")
                && !anchors(&std::fs::read_to_string(&file).unwrap()).iter().any(|h| h == a)
            {
                broken.push(format!("{at}: no heading #{a}"));
            }
        }
    }
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
}

/// The words of a shell command line (quotes and backslashes as sh reads them), cut at `&&`,
/// `;` and `|` into commands.
fn commands(line: &str) -> Vec<Vec<String>> {
    let (mut out, mut cmd, mut word, mut quote, mut in_word) = (Vec::new(), Vec::new(), String::new(), None, false);
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match (quote, c) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), c) => word.push(c),
            (None, '\'' | '"') => {
                quote = Some(c);
                in_word = true;
            }
            (None, '\\') => {
                if let Some(n) = chars.next() {
                    word.push(n);
                }
                in_word = true;
            }
            (None, '#') if !in_word => break,
            (None, ' ' | '\t') => {
                if in_word {
                    cmd.push(std::mem::take(&mut word));
                    in_word = false;
                }
            }
            (None, '&' | ';' | '|') => {
                if in_word {
                    cmd.push(std::mem::take(&mut word));
                    in_word = false;
                }
                if chars.peek() == Some(&c) {
                    chars.next();
                }
                out.push(std::mem::take(&mut cmd));
            }
            (None, c) => {
                word.push(c);
                in_word = true;
            }
        }
    }
    if in_word {
        cmd.push(word);
    }
    out.push(cmd);
    out.retain(|c| !c.is_empty());
    out
}

/// The binary a command runs, if it is one of ours, and its arguments.
fn ours(words: &[String]) -> Option<(&'static str, Vec<String>)> {
    // Skip `sudo`, `VAR=value` prefixes and a `$ ` prompt.
    let mut w = words.iter().skip_while(|w| *w == "$" || *w == "sudo" || (w.contains('=') && !w.starts_with('-')));
    let first = w.next()?;
    let name = first.rsplit('/').next()?;
    let name = ["stmr", "stmr-agent", "stmr-world", "stmr-monitor"].into_iter().find(|n| *n == name)?;
    Some((name, w.cloned().collect()))
}

#[test]
fn every_command_line_shown_parses() {
    let mut bad = Vec::new();
    let mut checked = 0;
    for page in pages() {
        let text = std::fs::read_to_string(&page).unwrap();
        let (_, code) = split(&text);
        // Lines continued with a trailing backslash are one command.
        let mut joined: Vec<(usize, String)> = Vec::new();
        let mut open = false;
        for (n, line) in code {
            if open && let Some(last) = joined.last_mut() {
                last.1.push(' ');
                last.1.push_str(line.trim());
            } else {
                joined.push((n, line.trim().to_owned()));
            }
            open = line.trim_end().ends_with('\\');
            if open && let Some(last) = joined.last_mut() {
                last.1.pop();
            }
        }
        for (n, line) in joined {
            // Placeholders the reader fills in are not command lines to parse.
            if line.contains('…') || line.contains("...") || line.contains('<') {
                continue;
            }
            for words in commands(&line) {
                let Some((name, args)) = ours(&words) else { continue };
                checked += 1;
                let o = Command::new(bin(name)).arg("--check-args").args(&args).output().unwrap();
                if !o.status.success() {
                    bad.push(format!(
                        "{}:{n}: {line}\n  {}",
                        page.strip_prefix(repo()).unwrap().display(),
                        String::from_utf8_lossy(&o.stderr).lines().next().unwrap_or("")
                    ));
                }
            }
        }
    }
    assert!(checked > 20, "only {checked} command lines found: is the parser reading the pages?");
    assert!(bad.is_empty(), "command lines that do not parse:\n{}", bad.join("\n"));
}

#[test]
fn the_command_line_reader_reads_as_sh_does() {
    assert_eq!(
        commands("cargo build --release && ./target/release/stmr up paper-sim-20 --seed 1 # the swarm"),
        vec![vec!["cargo", "build", "--release"], vec!["./target/release/stmr", "up", "paper-sim-20", "--seed", "1"],]
    );
    assert_eq!(
        commands("stmr sim --set 'name=a b' | head"),
        vec![vec!["stmr", "sim", "--set", "name=a b"], vec!["head"]]
    );
    let words: Vec<String> = ["RUST_LOG=info", "stmr-world", "--help"].map(String::from).to_vec();
    assert_eq!(ours(&words), Some(("stmr-world", vec!["--help".to_owned()])));
    // A command line that does not parse is caught.
    let o = Command::new(bin("stmr")).args(["--check-args", "sim", "--no-such-flag"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let o = Command::new(bin("stmr")).args(["--check-args", "sim", "default", "--seed", "3"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
