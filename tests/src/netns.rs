//! Linux network namespaces for the network-fault tests: one namespace per machine of a
//! deployment, joined by veth pairs that a test can cut (`ip link set … down`) and throttle
//! (`tc … tbf`). Needs root and `ip netns`; [`available`] says why not when they are missing, so a
//! test can say it is skipped instead of passing silently.
//!
//! Everything made here is removed on drop, even when the test fails: the processes in a
//! namespace are killed first, then the namespace (which takes its veth ends with it).

use std::io::Write as _;
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};

use crate::{Reaped, bin};

/// Run `ip` (or `tc`) with `args`; a failure is a test failure, with the tool's own words.
fn run(tool: &str, args: &[&str]) {
    let o = Command::new(tool).args(args).output().unwrap_or_else(|e| panic!("{tool}: cannot run it: {e}"));
    assert!(o.status.success(), "{tool} {} failed: {}", args.join(" "), String::from_utf8_lossy(&o.stderr).trim());
}

/// Whether this machine can make network namespaces: `Err` says why not (not root, no `ip`,
/// no namespace support), checked by making and removing one.
pub fn available() -> Result<(), String> {
    let name = format!("stmr-probe-{}", std::process::id());
    let add = Command::new("ip").args(["netns", "add", &name]).stderr(Stdio::piped()).output();
    match add {
        Err(e) => Err(format!("cannot run `ip`: {e}")),
        Ok(o) if !o.status.success() => {
            Err(format!("`ip netns add` failed (root is needed): {}", String::from_utf8_lossy(&o.stderr).trim()))
        }
        Ok(_) => {
            let _ = Command::new("ip").args(["netns", "del", &name]).status();
            Ok(())
        }
    }
}

/// Whether the network-fault tests must run (`STMR_NETNS=require`): then a machine without
/// namespaces fails them instead of skipping them.
#[must_use]
pub fn required() -> bool {
    std::env::var("STMR_NETNS").is_ok_and(|v| v == "require")
}

/// Skip (with a line on stderr that says so and why) or, with `STMR_NETNS=require`, fail, when
/// namespaces are unavailable. Returns whether the test may go on.
///
/// # Panics
/// When namespaces are unavailable and required.
#[must_use]
pub fn or_skip(test: &str) -> bool {
    match available() {
        Ok(()) => true,
        Err(why) => {
            assert!(!required(), "{test}: STMR_NETNS=require, but network namespaces are unavailable: {why}");
            // Straight to the terminal: libtest shows a passing test's captured output to no one.
            let _ = writeln!(
                std::io::stderr(),
                "SKIPPED {test}: network namespaces are unavailable here ({why}); run as root to include it"
            );
            false
        }
    }
}

/// A network namespace, deleted (with everything in it) on drop.
#[derive(Debug)]
pub struct Netns {
    name: String,
}

static SERIAL: AtomicU32 = AtomicU32::new(0);

impl Netns {
    /// A new namespace named after `role`, unique to this process, with its loopback up.
    #[must_use]
    pub fn new(role: &str) -> Self {
        let name = format!("stmr-{}-{}-{role}", std::process::id(), SERIAL.fetch_add(1, Ordering::Relaxed));
        run("ip", &["netns", "add", &name]);
        let ns = Self { name };
        ns.ip(&["link", "set", "lo", "up"]);
        ns
    }

    #[must_use]
    pub fn name(&self) -> &str {
        &self.name
    }

    /// `ip -n <ns> args`.
    pub fn ip(&self, args: &[&str]) {
        let mut a = vec!["-n", self.name.as_str()];
        a.extend_from_slice(args);
        run("ip", &a);
    }

    /// Start workspace binary `name` inside the namespace (`ip netns exec` replaces itself with
    /// the program, so the child's pid is the program's and [`Reaped`] signals it directly).
    #[must_use]
    pub fn spawn(&self, name: &str, args: &[&str], log: Option<&Path>) -> Reaped {
        let program = bin(name);
        let mut all = vec!["netns", "exec", self.name.as_str()];
        let program = program.to_str().expect("a UTF-8 target path");
        all.push(program);
        all.extend_from_slice(args);
        Reaped::spawn_program("ip", &all, &[], log)
    }

    /// Pids of the processes in the namespace.
    fn pids(&self) -> Vec<u32> {
        let o = Command::new("ip").args(["netns", "pids", &self.name]).output();
        o.map(|o| String::from_utf8_lossy(&o.stdout).split_whitespace().filter_map(|p| p.parse().ok()).collect())
            .unwrap_or_default()
    }
}

impl Drop for Netns {
    fn drop(&mut self) {
        for pid in self.pids() {
            let _ = Command::new("kill").arg("-KILL").arg(pid.to_string()).status();
        }
        let _ = Command::new("ip").args(["netns", "del", &self.name]).status();
    }
}

/// A veth pair between two namespaces, `a` side at `10.<net>.<sub>.1/24`, `b` side at `.2`.
#[derive(Debug)]
pub struct Link {
    a: (String, String),
    b: (String, String),
    /// The addresses of the two ends.
    pub addr_a: String,
    pub addr_b: String,
}

impl Link {
    /// Join `a` and `b` by a veth pair on subnet `10.91.<sub>.0/24`, both ends up.
    #[must_use]
    pub fn new(a: &Netns, b: &Netns, sub: u8) -> Self {
        let (ea, eb) = (format!("veth{sub}a"), format!("veth{sub}b"));
        run("ip", &["link", "add", &ea, "netns", a.name(), "type", "veth", "peer", "name", &eb, "netns", b.name()]);
        let (addr_a, addr_b) = (format!("10.91.{sub}.1"), format!("10.91.{sub}.2"));
        a.ip(&["addr", "add", &format!("{addr_a}/24"), "dev", &ea]);
        b.ip(&["addr", "add", &format!("{addr_b}/24"), "dev", &eb]);
        a.ip(&["link", "set", &ea, "up"]);
        b.ip(&["link", "set", &eb, "up"]);
        Self { a: (a.name().to_owned(), ea), b: (b.name().to_owned(), eb), addr_a, addr_b }
    }

    /// Cut the link (both ends down: nothing passes, no reset is sent either way).
    pub fn cut(&self) {
        for (ns, dev) in [&self.a, &self.b] {
            run("ip", &["-n", ns, "link", "set", dev, "down"]);
        }
    }

    /// Heal a cut link.
    pub fn heal(&self) {
        for (ns, dev) in [&self.a, &self.b] {
            run("ip", &["-n", ns, "link", "set", dev, "up"]);
        }
    }

    /// Throttle both directions with a token bucket: `rate` (e.g. `"256kbit"`), `burst` (e.g.
    /// `"4kb"`), and packets that would wait longer than `latency` (e.g. `"100ms"`) dropped.
    pub fn throttle(&self, rate: &str, burst: &str, latency: &str) {
        for (ns, dev) in [&self.a, &self.b] {
            run(
                "ip",
                &[
                    "netns", "exec", ns, "tc", "qdisc", "replace", "dev", dev, "root", "tbf", "rate", rate, "burst",
                    burst, "latency", latency,
                ],
            );
        }
    }

    /// Bytes the `a` end has sent (towards `b`) and received so far, IP headers included.
    #[must_use]
    pub fn bytes_a(&self) -> (u64, u64) {
        let (ns, dev) = &self.a;
        let read = |what: &str| -> u64 {
            let path = format!("/sys/class/net/{dev}/statistics/{what}");
            let o = Command::new("ip").args(["netns", "exec", ns, "cat", &path]).output().expect("ip netns exec cat");
            String::from_utf8_lossy(&o.stdout).trim().parse().unwrap_or_else(|_| panic!("{path} in {ns}: not a count"))
        };
        (read("tx_bytes"), read("rx_bytes"))
    }

    /// Remove a throttle.
    pub fn unthrottle(&self) {
        for (ns, dev) in [&self.a, &self.b] {
            run("ip", &["netns", "exec", ns, "tc", "qdisc", "del", "dev", dev, "root"]);
        }
    }
}
