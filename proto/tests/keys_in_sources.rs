//! Every key the workspace's code uses comes from the key table: no string literal outside
//! `proto/src/keys.rs` spells a protocol key (`"stmr/…"`, `"{p}/cmd/{k}"`, `"alive/agent/*"`,
//! `"drops/**"`, …). The code builds keys with `Swarm::key`, `Swarm::wildcard`,
//! `Swarm::reader_key`, `Swarm::writer_key`, … instead, so that every key it uses has a row in
//! `stmr_proto::keys::TABLE` (the exhaustive `Key::spec` checks that at compile time).
//!
//! Test code is not scanned: tests spell keys on purpose, as independent truth (an ACL test
//! checks `stmr/s/cmd/2`) or as hostile input. Test code is every file under a `tests/`
//! directory and, in other files, everything from a line `#[cfg(test)]` on (the workspace keeps
//! its test modules at the end of a file). Comments are not scanned either: they document keys.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::path::{Path, PathBuf};

use stmr_proto::keys::{ROOT, TABLE};

/// The string literals of Rust source `src`, with the line each starts on; comments, char
/// literals and lifetimes skipped.
fn string_literals(src: &str) -> Vec<(usize, String)> {
    let c: Vec<char> = src.chars().collect();
    let (mut out, mut i, mut line) = (Vec::new(), 0, 1);
    let at = |i: usize| c.get(i).copied().unwrap_or('\0');
    while i < c.len() {
        match (c[i], at(i + 1)) {
            ('\n', _) => {
                line += 1;
                i += 1;
            }
            ('/', '/') => {
                while i < c.len() && c[i] != '\n' {
                    i += 1;
                }
            }
            ('/', '*') => {
                let mut depth = 0;
                while i < c.len() {
                    match (c[i], at(i + 1)) {
                        ('/', '*') => (depth, i) = (depth + 1, i + 2),
                        ('*', '/') => (depth, i) = (depth - 1, i + 2),
                        ('\n', _) => (line, i) = (line + 1, i + 1),
                        _ => i += 1,
                    }
                    if depth == 0 {
                        break;
                    }
                }
            }
            ('\'', _) => {
                // A char literal ('a', '\n', '"') or a lifetime ('a).
                if at(i + 1) == '\\' {
                    i += 2;
                    while i < c.len() && c[i] != '\'' {
                        i += 1;
                    }
                    i += 1;
                } else if at(i + 2) == '\'' {
                    i += 3;
                } else {
                    i += 1;
                }
            }
            ('r', '"' | '#') if i == 0 || !(c[i - 1].is_alphanumeric() || c[i - 1] == '_') => {
                // A raw string r"…", r#"…"#, …
                let mut j = i + 1;
                let mut hashes = 0;
                while at(j) == '#' {
                    hashes += 1;
                    j += 1;
                }
                if at(j) != '"' {
                    i += 1;
                    continue;
                }
                let start_line = line;
                let mut text = String::new();
                j += 1;
                loop {
                    if j >= c.len() {
                        break;
                    }
                    if c[j] == '"' && (1..=hashes).all(|h| at(j + h) == '#') {
                        j += 1 + hashes;
                        break;
                    }
                    if c[j] == '\n' {
                        line += 1;
                    }
                    text.push(c[j]);
                    j += 1;
                }
                out.push((start_line, text));
                i = j;
            }
            ('"', _) => {
                let start_line = line;
                let mut text = String::new();
                i += 1;
                while i < c.len() && c[i] != '"' {
                    if c[i] == '\\' {
                        text.push(c[i]);
                        i += 1;
                    }
                    if at(i) == '\n' {
                        line += 1;
                    }
                    text.push(at(i));
                    i += 1;
                }
                i += 1;
                out.push((start_line, text));
            }
            _ => i += 1,
        }
    }
    out
}

/// An agent id where a key has one: digits, a wildcard, or a `format!` placeholder.
fn id_len(s: &str) -> Option<usize> {
    let digits = s.bytes().take_while(u8::is_ascii_digit).count();
    if digits > 0 {
        return Some(digits);
    }
    if s.starts_with("**") {
        return Some(2);
    }
    if s.starts_with('*') {
        return Some(1);
    }
    if s.starts_with('{') {
        return s.find('}').map(|n| n + 1);
    }
    None
}

fn is_path_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | '/')
}

/// What in literal `lit` looks like a protocol key, if anything.
fn key_in(lit: &str) -> Option<String> {
    // The root: `stmr/…` at the start of the literal or after something that is not a path (so
    // that `/etc/stmr/tls/` is no key).
    for (at, _) in lit.match_indices(&format!("{ROOT}/")) {
        if lit[..at].chars().next_back().is_none_or(|c| !is_path_char(c)) {
            return Some(format!("`{ROOT}/` at byte {at}"));
        }
    }
    // A family of the table, as its pattern (an id in place of `<id>`) or what readers use.
    // A one-chunk family (`frame`, `clock`) only after a `/`: alone it is a word or a drop
    // counter's label. A family followed by more of a path (`cmd/decode`) is not a key.
    for spec in &TABLE {
        let (before, after) = spec.pattern.split_once("<id>").unwrap_or((spec.pattern, ""));
        let one_chunk = !spec.pattern.contains('/');
        for (at, _) in lit.match_indices(before) {
            let left = lit[..at].chars().next_back();
            let bounded = match left {
                None => !one_chunk,
                Some(c) => c == '/' || (c == '}' && !one_chunk) || (!one_chunk && !is_path_char(c)),
            };
            if !bounded {
                continue;
            }
            let mut end = at + before.len();
            if spec.has_id() {
                let Some(n) = id_len(&lit[end..]) else { continue };
                end += n;
                if !lit[end..].starts_with(after) {
                    continue;
                }
                end += after.len();
            }
            if lit[end..].chars().next().is_none_or(|c| !is_path_char(c)) {
                return Some(format!("`{}`", spec.pattern));
            }
        }
        if spec.read_as.contains('*') && lit.contains(spec.read_as) {
            return Some(format!("`{}`", spec.read_as));
        }
    }
    None
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        if path.is_dir() {
            if !(name.starts_with('.') || name == "target" || name == "tests") {
                rust_files(&path, out);
            }
        } else if name.ends_with(".rs") {
            out.push(path);
        }
    }
}

#[test]
fn the_scanner_finds_keys_and_nothing_else() {
    let keys = [
        "stmr/default/cmd/7",
        "{p}/cmd/{k}",
        "{p}/frame",
        "{}/clock",
        "alive/agent/*",
        "drops/**",
        "world/scenario",
        "stmr/{SWARM}/cmd/*",
        "subscribe to drops/agent/3 now",
        "{ROOT}/{swarm}/monitor/report",
    ];
    for k in keys {
        assert!(key_in(k).is_some(), "{k} is a key");
    }
    let not_keys = [
        "frame",
        "clock",
        "frame/decode",
        "cmd/decode",
        "alive/unknown-agent",
        "agent/3",
        "tb3/cmd_vel",
        "/etc/stmr/tls/",
        "--out /var/lib/stmr/runs",
        "stmr-world",
        "a cmd/ prefix",
        "runs/paper-sim-20-1/frame.csv",
    ];
    for k in not_keys {
        assert_eq!(key_in(k), None, "{k} is no key");
    }
    let src = "let a = \"x\"; // \"stmr/a/cmd/1\"\n/* \"cmd/1\" */ let b = '\"'; let c: &'static str = r#\"{p}/frame\"#;\nlet d = \"a\\\"cmd/2\";";
    let lits = string_literals(src);
    assert_eq!(lits, [(1, "x".to_owned()), (2, "{p}/frame".to_owned()), (3, "a\\\"cmd/2".to_owned())]);
}

#[test]
fn no_code_outside_the_key_table_spells_a_key() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let mut files = Vec::new();
    rust_files(root, &mut files);
    files.sort();
    let table = Path::new(env!("CARGO_MANIFEST_DIR")).join("src/keys.rs");
    assert!(files.contains(&table), "the scan does not see {}", table.display());
    let mut found = Vec::new();
    for file in files.iter().filter(|f| **f != table) {
        let src = std::fs::read_to_string(file).unwrap();
        // Code only: a file's test module, and everything after it, is test code.
        let code = src.split("\n#[cfg(test)]").next().unwrap_or(&src);
        for (line, lit) in string_literals(code) {
            if let Some(what) = key_in(&lit) {
                found.push(format!("{}:{line}: {what} in {lit:?}", file.strip_prefix(root).unwrap().display()));
            }
        }
    }
    assert!(
        found.is_empty(),
        "string literals that spell protocol keys; build them from stmr_proto::keys (Swarm::key, \
         Swarm::wildcard, Swarm::reader_key, Swarm::writer_key, …) so that each has a row of the key table:\n{}",
        found.join("\n")
    );
}
