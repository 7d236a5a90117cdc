//! CPU time and context switches of the processes of a run, read from `/proc` (Linux).
//!
//! A process's CPU time is the sum of its threads' time on the CPU (`/proc/<pid>/task/*/schedstat`,
//! nanoseconds); its context switches are the sum of its threads' voluntary and involuntary
//! switches (`/proc/<pid>/task/*/status`). Differences are taken thread by thread, so a thread
//! that exits between two readings takes only its own figures with it.

use std::collections::BTreeMap;

/// What one process (or a group of them) used up to a moment.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Usage {
    /// CPU time, user and kernel (s).
    pub cpu_s: f64,
    /// Voluntary context switches (the thread waited).
    pub voluntary: u64,
    /// Involuntary context switches (the thread was preempted).
    pub involuntary: u64,
}

impl Usage {
    /// All context switches.
    #[must_use]
    pub fn switches(&self) -> u64 {
        self.voluntary + self.involuntary
    }

    /// Add `o`'s figures to these.
    pub fn add(&mut self, o: Self) {
        self.cpu_s += o.cpu_s;
        self.voluntary += o.voluntary;
        self.involuntary += o.involuntary;
    }

    /// What was used between `earlier` and `self` (never negative: a thread that exited in
    /// between can make a counter go back).
    #[must_use]
    pub fn since(&self, earlier: &Self) -> Self {
        Self {
            cpu_s: (self.cpu_s - earlier.cpu_s).max(0.0),
            voluntary: self.voluntary.saturating_sub(earlier.voluntary),
            involuntary: self.involuntary.saturating_sub(earlier.involuntary),
        }
    }
}

fn field(status: &str, name: &str) -> Option<u64> {
    status.lines().find(|l| l.starts_with(name))?.split_whitespace().nth(1)?.parse().ok()
}

fn task_usage(path: &std::path::Path) -> Option<Usage> {
    let sched = std::fs::read_to_string(path.join("schedstat")).ok()?;
    let status = std::fs::read_to_string(path.join("status")).ok()?;
    let ns: u64 = sched.split_whitespace().next()?.parse().ok()?;
    Some(Usage {
        cpu_s: ns as f64 * 1e-9,
        voluntary: field(&status, "voluntary_ctxt_switches:").unwrap_or(0),
        involuntary: field(&status, "nonvoluntary_ctxt_switches:").unwrap_or(0),
    })
}

/// Each thread's usage of process `pid` so far, by thread id (empty if the process is gone).
/// A thread may exit while it is read: what it had is then simply not counted.
#[must_use]
pub fn threads(pid: u32) -> BTreeMap<u32, Usage> {
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else { return BTreeMap::new() };
    tasks
        .flatten()
        .filter_map(|t| {
            let tid = t.file_name().to_str()?.parse().ok()?;
            Some((tid, task_usage(&t.path())?))
        })
        .collect()
}

/// The usage of process `pid` so far (its threads alive now), or `None` if it is gone.
#[must_use]
pub fn usage(pid: u32) -> Option<Usage> {
    let t = threads(pid);
    if t.is_empty() {
        return None;
    }
    let mut total = Usage::default();
    for u in t.into_values() {
        total.add(u);
    }
    Some(total)
}

/// The processes of a run, grouped: this process (the launcher with its embedded router) as
/// `"launcher"`, and each child by the file name of its executable (`stmr-agent`, `stmr-world`, …).
#[must_use]
pub fn run_processes() -> BTreeMap<String, Vec<u32>> {
    let me = std::process::id();
    let mut groups: BTreeMap<String, Vec<u32>> = BTreeMap::new();
    groups.entry("launcher".to_owned()).or_default().push(me);
    let Ok(dir) = std::fs::read_dir("/proc") else { return groups };
    let me = me.to_string();
    for entry in dir.flatten() {
        let Some(pid) = entry.file_name().to_str().and_then(|s| s.parse::<u32>().ok()) else { continue };
        let Ok(status) = std::fs::read_to_string(entry.path().join("status")) else { continue };
        let parent = status.lines().find(|l| l.starts_with("PPid:")).and_then(|l| l.split_whitespace().nth(1));
        if parent != Some(me.as_str()) {
            continue;
        }
        let cmdline = std::fs::read(entry.path().join("cmdline")).unwrap_or_default();
        let argv0 = cmdline.split(|&b| b == 0).next().unwrap_or_default();
        let name = String::from_utf8_lossy(argv0).rsplit('/').next().unwrap_or_default().to_owned();
        // A child between fork and exec (or a zombie) has no command line yet: not one of ours.
        if !name.is_empty() {
            groups.entry(name).or_default().push(pid);
        }
    }
    groups
}

/// The TCP payload bytes received so far by the sockets of this run's processes of group `name`
/// (`stmr-agent`), as the kernel counts them per socket (`ss -tinp`'s `bytes_received`), or
/// `None` when `ss` cannot be run.
#[must_use]
pub fn tcp_received(name: &str) -> Option<u64> {
    let pids: std::collections::BTreeSet<u32> = run_processes().remove(name).unwrap_or_default().into_iter().collect();
    let out = std::process::Command::new("ss").args(["-tinpH"]).output().ok()?;
    if !out.status.success() {
        return None;
    }
    Some(sum_received(&String::from_utf8_lossy(&out.stdout), &pids))
}

/// `ss -tinp` output: a line per socket naming its processes (`pid=…`), then a line of its
/// figures (`bytes_received:…`); the sockets of `pids` added up.
fn sum_received(text: &str, pids: &std::collections::BTreeSet<u32>) -> u64 {
    let mut total = 0;
    let mut ours = false;
    for line in text.lines() {
        if line.starts_with(char::is_whitespace) {
            if ours {
                let bytes = line.split_whitespace().find_map(|f| f.strip_prefix("bytes_received:"));
                total += bytes.and_then(|b| b.parse::<u64>().ok()).unwrap_or(0);
            }
            ours = false;
        } else {
            ours = line
                .split("pid=")
                .skip(1)
                .filter_map(|rest| rest.split(|c: char| !c.is_ascii_digit()).next()?.parse::<u32>().ok())
                .any(|pid| pids.contains(&pid));
        }
    }
    total
}

/// Every thread of every process of the run at one moment: group → (pid, tid) → usage.
pub type Snapshot = BTreeMap<String, BTreeMap<(u32, u32), Usage>>;

/// The usage of every thread of the run, now.
#[must_use]
pub fn snapshot() -> Snapshot {
    run_processes()
        .into_iter()
        .map(|(name, pids)| {
            let all = pids.into_iter().flat_map(|pid| threads(pid).into_iter().map(move |(tid, u)| ((pid, tid), u)));
            (name, all.collect())
        })
        .collect()
}

/// How many processes of each group a snapshot holds.
#[must_use]
pub fn processes(s: &Snapshot, group: &str) -> usize {
    s.get(group).map_or(0, |t| t.keys().map(|(pid, _)| pid).collect::<std::collections::BTreeSet<_>>().len())
}

/// Per group, what its threads used between two snapshots: a thread seen in both counts its
/// difference, a thread born in between all it has (a thread that died in between is lost).
#[must_use]
pub fn between(earlier: &Snapshot, later: &Snapshot) -> BTreeMap<String, Usage> {
    later
        .iter()
        .map(|(group, threads)| {
            let before = earlier.get(group);
            let mut total = Usage::default();
            for (key, u) in threads {
                match before.and_then(|b| b.get(key)) {
                    Some(e) => total.add(u.since(e)),
                    None => total.add(*u),
                }
            }
            (group.clone(), total)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_busy_thread_shows_its_cpu_time_and_a_sleeping_one_its_switches() {
        // This thread's own figures: other tests' threads come and go in this process.
        let me = std::path::Path::new("/proc/thread-self");
        let before = task_usage(me).expect("own /proc entry");
        // Spin until the kernel's other account of this thread's CPU time (utime + stime in
        // clock ticks, `/proc/thread-self/stat`) has grown by 80 ms, however loaded the machine
        // is, then sleep 20 times.
        let ticks = || -> f64 {
            let stat = std::fs::read_to_string("/proc/thread-self/stat").expect("own stat");
            // Fields after the command's closing parenthesis: utime and stime are the 12th and 13th.
            let rest = stat.rsplit_once(')').expect("stat format").1;
            let f: Vec<&str> = rest.split_whitespace().collect();
            (f[11].parse::<f64>().expect("utime") + f[12].parse::<f64>().expect("stime")) / 100.0
        };
        let (t0, start) = (ticks(), std::time::Instant::now());
        let mut x = 0u64;
        while ticks() - t0 < 0.08 && start.elapsed() < std::time::Duration::from_secs(30) {
            for _ in 0..10_000 {
                x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
            }
        }
        for _ in 0..20 {
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        let after = task_usage(me).expect("own /proc entry");
        // And the whole process has at least as much.
        assert!(usage(std::process::id()).expect("own /proc entry").cpu_s >= after.cpu_s);
        let d = after.since(&before);
        // Clock ticks are 10 ms (USER_HZ, 100 on Linux): at least 70 of the 80 ms.
        assert!(d.cpu_s >= 0.07, "spent {} s", d.cpu_s);
        assert!(d.cpu_s < 5.0, "spent {} s", d.cpu_s);
        assert!(d.voluntary >= 20, "{d:?}");
    }

    #[test]
    fn a_spawned_child_is_grouped_by_its_executable() {
        let mut child = std::process::Command::new("sleep").arg("5").spawn().expect("sleep");
        // Until it has executed `sleep`, the child has no command line of its own.
        let start = std::time::Instant::now();
        let mut groups = run_processes();
        while !groups.contains_key("sleep") && start.elapsed() < std::time::Duration::from_secs(5) {
            std::thread::sleep(std::time::Duration::from_millis(5));
            groups = run_processes();
        }
        let _ = child.kill();
        let _ = child.wait();
        assert_eq!(groups.get("launcher").map(Vec::len), Some(1));
        assert_eq!(groups.get("sleep"), Some(&vec![child.id()]), "{groups:?}");
    }

    #[test]
    fn the_bytes_received_are_those_of_the_sockets_of_the_processes_asked_for() {
        let ss = "ESTAB 0 0 127.0.0.1:1 127.0.0.1:7447 users:((\"stmr-agent\",pid=12,fd=9))\n\
                  \t bbr bytes_sent:10 bytes_acked:11 bytes_received:1000 segs_out:3\n\
                  ESTAB 0 0 127.0.0.1:2 127.0.0.1:7447 users:((\"stmr-agent\",pid=120,fd=9))\n\
                  \t bbr bytes_received:50 segs_out:3\n\
                  ESTAB 0 0 127.0.0.1:3 127.0.0.1:7447 users:((\"stmr-world\",pid=7,fd=9),(\"x\",pid=13,fd=1))\n\
                  \t bbr bytes_received:7 segs_out:3\n\
                  ESTAB 0 0 127.0.0.1:4 127.0.0.1:7447\n\
                  \t bbr bytes_received:9999\n";
        let pids = |p: &[u32]| p.iter().copied().collect();
        assert_eq!(sum_received(ss, &pids(&[12])), 1000, "pid 12, not 120");
        assert_eq!(sum_received(ss, &pids(&[12, 120])), 1050);
        assert_eq!(sum_received(ss, &pids(&[13])), 7, "a socket shared by two processes");
        assert_eq!(sum_received(ss, &pids(&[])), 0, "a socket of nobody we know is not counted");
    }
}
