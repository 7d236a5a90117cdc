//! The web view in a real browser: Debian's Chromium, headless, loads the page the monitor
//! serves (live during `stmr up --web`, and a recorded run with `stmr-monitor web`), runs its
//! script, and the DOM it leaves is checked against the run: the agents drawn, the tick
//! advancing, and the numbers on the page equal to the run's own metrics.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use stmr_tests::{Reaped, chromium, csv_rows, free_port, serial, target_dir, wait_until};

/// `GET path` on 127.0.0.1:`port`: the body of a 200, or `None`.
fn http_get(port: u16, path: &str) -> Option<String> {
    let mut s = TcpStream::connect(("127.0.0.1", port)).ok()?;
    s.set_read_timeout(Some(Duration::from_secs(5))).ok()?;
    write!(s, "GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n").ok()?;
    let mut text = String::new();
    s.read_to_string(&mut text).ok()?;
    let (head, body) = text.split_once("\r\n\r\n")?;
    head.starts_with("HTTP/1.1 200").then(|| body.to_owned())
}

/// The DOM the page leaves after its script ran for `budget_ms` of virtual time.
fn dom(browser: &Path, url: &str, budget_ms: u32, profile: &Path) -> String {
    let o = Command::new(browser)
        .args(["--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--no-first-run"])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg(format!("--virtual-time-budget={budget_ms}"))
        .arg("--dump-dom")
        .arg(url)
        .output()
        .unwrap();
    assert!(o.status.success(), "chromium: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// A screenshot of `url` by the browser, after `budget_ms` of its script.
fn screenshot(browser: &Path, url: &str, png: &Path, profile: &Path) {
    let o = Command::new(browser)
        .args(["--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--hide-scrollbars"])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(["--window-size=1400,860", "--virtual-time-budget=3000"])
        .arg(format!("--screenshot={}", png.display()))
        .arg(url)
        .output()
        .unwrap();
    assert!(o.status.success(), "chromium: {}", String::from_utf8_lossy(&o.stderr));
    let bytes = std::fs::read(png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", png.display());
}

/// The value of attribute `name` of the element with id `id` in `dom`.
fn attr(dom: &str, id: &str, name: &str) -> Option<String> {
    let at = dom.find(&format!("id=\"{id}\""))?;
    let start = dom[..at].rfind('<')?;
    let tag = &dom[start..start + dom[start..].find('>')?];
    let from = tag.find(&format!("{name}=\""))? + name.len() + 2;
    Some(tag[from..from + tag[from..].find('"')?].to_owned())
}

fn number(dom: &str, id: &str) -> f64 {
    attr(dom, id, "data-value").and_then(|v| v.parse().ok()).unwrap_or_else(|| panic!("no number #{id} in {dom}"))
}

/// The row of `tick` in a metrics CSV.
fn row(csv: &Path, tick: f64) -> Vec<f64> {
    csv_rows(csv).into_iter().find(|r| r[0] == tick).unwrap_or_else(|| panic!("no tick {tick} in {}", csv.display()))
}

/// Where the screenshots are kept for the docs.
fn shots() -> PathBuf {
    let d = target_dir().join("web-screenshots");
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn the_live_page_draws_every_agent_and_shows_the_monitors_own_numbers() {
    let _serial = serial();
    let browser = chromium();
    let tmp = tempfile::tempdir().unwrap();
    let (port, web) = (free_port(), free_port());
    let (out, log) = (tmp.path().join("run"), tmp.path().join("up.log"));
    let mut up = Reaped::spawn(
        "stmr",
        &[
            "up",
            "default",
            "--agents",
            "6",
            "--realtime",
            "--seconds",
            "20",
            "--port",
            &port.to_string(),
            "--web",
            &web.to_string(),
            "--out",
            out.to_str().unwrap(),
        ],
        Some(&log),
    );
    // The page is served before the first tick; the state has the swarm once it ticks.
    assert!(
        wait_until(Duration::from_secs(30), || http_get(web, "/api/state").is_some_and(|s| s.contains("\"agents\":6"))),
        "{}",
        std::fs::read_to_string(&log).unwrap_or_default()
    );
    let page = http_get(web, "/").unwrap();
    // Self-contained: nothing loaded from elsewhere.
    for outside in ["src=\"http", "href=\"http", "@import", "url(", "<link"] {
        assert!(!page.contains(outside), "the page loads {outside}…");
    }
    let url = format!("http://127.0.0.1:{web}/");
    let first = dom(&browser, &url, 1500, &tmp.path().join("profile-1"));
    assert_eq!(attr(&first, "swarm", "data-agents").as_deref(), Some("6"), "{first}");
    assert_eq!(attr(&first, "swarm", "data-drawn").as_deref(), Some("6"), "{first}");
    let tick = number(&first, "tick");
    std::thread::sleep(Duration::from_secs(2));
    let second = dom(&browser, &url, 1500, &tmp.path().join("profile-2"));
    let later = number(&second, "tick");
    assert!(later > tick, "the tick advances: {tick} then {later}");
    screenshot(&browser, &url, &shots().join("live.png"), &tmp.path().join("profile-3"));
    let shown: Vec<f64> = ["t", "lambda2", "lambda2_union", "attentional_work", "polarisation"]
        .iter()
        .map(|id| number(&second, id))
        .collect();
    let status = up.wait_for(Duration::from_secs(90)).expect("stmr up did not finish");
    assert!(status.success(), "{}", std::fs::read_to_string(&log).unwrap_or_default());
    // The same monitor wrote live-metrics.csv: the page's numbers are that tick's row.
    let csv = row(&out.join("live-metrics.csv"), later);
    for (k, v) in shown.iter().enumerate() {
        assert!((csv[k + 1] - v).abs() <= 1e-12 * v.abs().max(1.0), "column {}: page {v}, csv {}", k + 1, csv[k + 1]);
    }
    // And the world's record agrees with it.
    let recorded = row(&out.join("metrics.csv"), later);
    assert!((recorded[5] - shown[4]).abs() <= 1e-12, "polarisation: page {}, metrics.csv {}", shown[4], recorded[5]);
}

#[test]
fn a_recorded_run_replays_at_the_tick_asked_for_with_its_metrics() {
    let _serial = serial();
    let browser = chromium();
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    stmr_tests::sim(&["default", "--set", "duration=10", "--seed", "3"], &run);
    let web = free_port();
    let _server = Reaped::spawn(
        "stmr-monitor",
        &["web", run.to_str().unwrap(), "--port", &web.to_string()],
        Some(&tmp.path().join("web.log")),
    );
    assert!(wait_until(Duration::from_secs(20), || http_get(web, "/api/run").is_some()));
    let url = format!("http://127.0.0.1:{web}/?tick=120");
    let page = dom(&browser, &url, 2000, &tmp.path().join("profile"));
    assert_eq!(number(&page, "tick"), 120.0, "{page}");
    assert_eq!(attr(&page, "swarm", "data-drawn").as_deref(), Some("20"), "{page}");
    // The slider spans every recorded tick (0..=200).
    assert_eq!(attr(&page, "slider", "max").as_deref(), Some("200"), "{page}");
    let csv = row(&run.join("metrics.csv"), 120.0);
    for (k, id) in ["t", "lambda2", "lambda2_union", "attentional_work", "polarisation"].iter().enumerate() {
        let v = number(&page, id);
        assert!((csv[k + 1] - v).abs() <= 1e-12 * v.abs().max(1.0), "{id}: page {v}, metrics.csv {}", csv[k + 1]);
    }
    screenshot(&browser, &url, &shots().join("replay.png"), &tmp.path().join("profile-shot"));
    // What the server refuses, it answers without stopping.
    assert!(http_get(web, "/no/such/page").is_none());
    let mut s = TcpStream::connect(("127.0.0.1", web)).unwrap();
    s.write_all(b"POST / HTTP/1.1\r\n\r\n").unwrap();
    let mut text = String::new();
    s.read_to_string(&mut text).unwrap();
    assert!(text.starts_with("HTTP/1.1 400"), "{text}");
    assert!(http_get(web, "/").is_some(), "still serving");
}
