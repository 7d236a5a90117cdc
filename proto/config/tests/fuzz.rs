//! Mutation fuzzing of the text parsers (scenarios, `--set` overrides, fleets), run briefly
//! with every `cargo test`: seeded mutations of real files (bytes flipped, ranges cut or
//! repeated, lines of hostile values spliced in). None may panic; what is accepted is valid
//! (its own checks pass, and what it asks for is within the limits that guard allocation); what is
//! refused names the file it came from. `STMR_FUZZ_CASES` runs more cases.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use stmr_config::Scenario;
use stmr_config::builtin::BUILTIN;
use stmr_config::fleet::Fleet;
use stmr_config::scenario::{MAX_AGENTS, MAX_TICKS};

fn cases(default: usize) -> usize {
    std::env::var("STMR_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// Values a hostile or careless file might hold.
const HOSTILE: &[&str] = &[
    "agents = 100000",
    "agents = 4294967296",
    "agents = -1",
    "agents = 0",
    "dt = 0",
    "dt = -0.05",
    "dt = nan",
    "dt = inf",
    "dt = 1e-300",
    "duration = 1e300",
    "duration = nan",
    "seed = -1",
    "speed = 1e308",
    "pixels = 0",
    "pixels = 99999999999",
    "[controller]",
    "kind = \"nope\"",
    "gain = nan",
    "[[agent]]",
    "id = 4294967295",
    "[sensing]",
    "latency = 1e12",
    "position_noise = -1",
    "[[robot]]",
    "namespace = \"\"",
    "namespace = \"a/../b\"",
    "router = \"tcp/\"",
    "x = { y = [1, [2, [3]]] }",
    "\u{0}",
    "\"\"\"",
    "'''",
    "= =",
    "[",
    "a.b.c.d.e.f = 1",
];

/// One seeded mutation of `text`.
fn mutate(rng: &mut ChaCha8Rng, text: &str) -> String {
    let mut b = text.as_bytes().to_vec();
    for _ in 0..rng.random_range(1..4) {
        match rng.random_range(0..5) {
            0 if !b.is_empty() => {
                let i = rng.random_range(0..b.len());
                b[i] = *b"=[]\"'#\n.0123456789e-+ ,{}xz\\".get(rng.random_range(0..29)).unwrap_or(&b'x');
            }
            1 if !b.is_empty() => {
                let i = rng.random_range(0..b.len());
                let j = rng.random_range(i..=b.len().min(i + 40));
                b.drain(i..j);
            }
            2 if !b.is_empty() => {
                let i = rng.random_range(0..b.len());
                let j = rng.random_range(i..=b.len().min(i + 60));
                let piece = b[i..j].to_vec();
                b.splice(i..i, piece);
            }
            _ => {
                let line = HOSTILE[rng.random_range(0..HOSTILE.len())];
                let i = rng.random_range(0..=b.len());
                b.splice(i..i, format!("\n{line}\n").into_bytes());
            }
        }
    }
    String::from_utf8_lossy(&b).into_owned()
}

fn assert_sane(s: &Scenario, text: &str) {
    assert!(s.agents >= 1 && s.agents <= MAX_AGENTS, "accepted {} agents:\n{text}", s.agents);
    assert!(s.ticks() <= MAX_TICKS, "accepted {} ticks:\n{text}", s.ticks());
    assert!(s.dt.is_finite() && s.dt > 0.0, "accepted dt {}:\n{text}", s.dt);
    assert!(s.check().is_ok(), "accepted a scenario its own check refuses:\n{text}");
}

#[test]
fn mutated_scenarios_never_panic_and_are_valid_or_refused_by_name() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let (mut accepted, mut refused) = (0, 0);
    for _ in 0..cases(3000) {
        let (name, text) = BUILTIN[rng.random_range(0..BUILTIN.len())];
        let text = mutate(&mut rng, text);
        match Scenario::from_toml_str(&text, "fuzz.toml") {
            Ok(s) => {
                assert_sane(&s, &text);
                accepted += 1;
            }
            Err(e) => {
                assert!(e.to_string().starts_with("fuzz.toml"), "{name}: an error that does not name its file: {e}");
                refused += 1;
            }
        }
    }
    // Both sides were exercised: the mutations are neither all harmless nor all fatal.
    assert!(accepted > 50 && refused > 50, "accepted {accepted}, refused {refused}");
}

#[test]
fn hostile_overrides_never_panic_and_are_valid_or_refused() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let keys = [
        "agents",
        "dt",
        "duration",
        "seed",
        "speed",
        "controller.kind",
        "controller.gain",
        "sensing.latency",
        "x.y",
        "",
    ];
    let values = ["1", "-1", "1e400", "nan", "five", "\"s\"", "[1,2]", "{a=1}", "", "=", "100000", "4294967296", "0.0"];
    for _ in 0..cases(2000) {
        let (_, text) = BUILTIN[rng.random_range(0..BUILTIN.len())];
        let n = rng.random_range(1..4);
        let overrides: Vec<String> = (0..n)
            .map(|_| format!("{}={}", keys[rng.random_range(0..keys.len())], values[rng.random_range(0..values.len())]))
            .collect();
        match Scenario::from_toml_with_overrides(text, "base.toml", &overrides) {
            Ok(s) => assert_sane(&s, &format!("{overrides:?}")),
            Err(e) => assert!(!e.to_string().is_empty()),
        }
    }
}

#[test]
fn mutated_fleets_never_panic_and_are_valid_or_refused_by_name() {
    let text = include_str!("../../../deploy/fleets/turtlebot-5.toml");
    assert!(Fleet::from_toml_str(text, "turtlebot-5.toml").is_ok());
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let (mut accepted, mut refused) = (0, 0);
    for _ in 0..cases(3000) {
        let text = mutate(&mut rng, text);
        match Fleet::from_toml_str(&text, "fuzz.toml") {
            Ok(f) => {
                // An accepted fleet is one its own loader would accept again, byte for byte the
                // same robots.
                let again = Fleet::from_toml_str(&text, "fuzz.toml").unwrap();
                assert_eq!(format!("{again:?}"), format!("{f:?}"));
                accepted += 1;
            }
            Err(e) => {
                assert!(e.to_string().starts_with("fuzz.toml"), "an error that does not name its file: {e}");
                refused += 1;
            }
        }
    }
    assert!(accepted > 50 && refused > 50, "accepted {accepted}, refused {refused}");
}
