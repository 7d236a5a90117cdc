//! Each claim of the paper's results section, measured on the suite's runs and judged by a
//! criterion fixed in advance (written next to it here and in the table).

use stmr_proto::{EdgeWeight, wrap_angle};

use super::claims::Claim;
use super::measure::{
    bi_agent_error, bi_agent_rate, centroid, faction_events, group_labels, linearised_bi_agent, mean,
    mean_pairwise_distance, min_pairwise_distance, rms_radius, slope, std_dev, swarm_radius, switch_ticks,
    trial_spread, unwrap,
};
use super::setups::{COMPARED, label};
use super::stats;
use super::{RunData, Runs};
use stmr_agent::dwell::{DWELL_CHECK_TOLERANCE, worst_dwell_excess};
use stmr_metrics::graph::Graph;

/// Two agents closer than this are in the same group (m): about 1.5× the mean spacing of 20
/// agents in the 3 m square the runs start from (3/√20 ≈ 0.67 m).
pub const GROUP_LINK: f64 = 1.0;
/// Agents in the smallest faction: a pair that leaves a group.
pub const FACTION: usize = 2;
/// "Reaches θ* = 0": within this many radians.
pub const HEADING_TOL: f64 = 0.05;
/// λ₂ below this is zero (the eigen-solvers resolve 1e-12).
pub const ZERO: f64 = 1e-9;

/// Every claim, in paper order.
#[must_use]
pub fn all(runs: &Runs) -> Vec<Claim> {
    let mut out = stability(runs);
    out.extend(sim1(runs));
    out.extend(trade_off(runs));
    out.extend(scalability(runs));
    out.extend(simexp2(runs));
    out.extend(comp_a(runs));
    out.extend(compare(runs));
    out.extend(connectivity(runs));
    out.extend(turtlebot(runs));
    out
}

/// The bi-agent stability analysis: the simulated pursuit of a straight-driving agent against
/// the paper's linearised error dynamics (Eq. 14) and its condition K_a > 0.
fn stability(runs: &Runs) -> Vec<Claim> {
    let mut rows = Vec::new();
    let mut values: Vec<(String, f64)> = Vec::new();
    let mut holds = !runs.bi_agent.is_empty();
    for (k, r) in &runs.bi_agent {
        let alpha = r.scenario.speed / super::setups::BI_AGENT_RANGE;
        let errors: Vec<(f64, f64)> = r
            .poses
            .iter()
            .map(|ps| {
                let (a, b) = (&ps[0], &ps[1]);
                bi_agent_error((a.x, a.y, a.theta), (b.x, b.y, b.theta))
            })
            .collect();
        let norm = |e: (f64, f64)| e.0.hypot(e.1);
        let e0 = errors.first().copied().unwrap_or_default();
        let start = norm(e0).max(1e-12);
        let t0 = r.t.first().copied().unwrap_or(0.0);
        let lin: Vec<(f64, f64)> = r.t.iter().map(|t| linearised_bi_agent(alpha, *k, e0, t - t0)).collect();
        let rate = bi_agent_rate(alpha, *k);
        if *k > 0.0 {
            // Stable side: the error shrinks tenfold, along the linearisation.
            let end = norm(errors.last().copied().unwrap_or_default()) / start;
            let off = errors.iter().zip(&lin).map(|(e, l)| norm((e.0 - l.0, e.1 - l.1))).fold(0.0, f64::max) / start;
            let ok = end <= 0.1 && off <= 0.1;
            holds &= ok;
            values.push((format!("final_error_ratio_k{k}"), end));
            values.push((format!("off_linearisation_k{k}"), off));
            rows.push(format!(
                "K = {k}: |e| falls to {end:.3} of its start in {:.0} s (slowest rate {rate:.3} /s), off the linearisation by ≤ {off:.3}",
                r.scenario.duration
            ));
        } else {
            // Unstable side: the error grows tenfold, at the linearisation's rate.
            let first = |es: &[(f64, f64)], times: f64| es.iter().position(|e| norm(*e) >= times * start);
            let grows = first(&errors, 10.0).is_some();
            let (sim5, lin5) = (first(&errors, 5.0), first(&lin, 5.0));
            let timing = match (sim5, lin5) {
                (Some(a), Some(b)) => (r.t[a] - t0) / (r.t[b] - t0).max(1e-12),
                _ => f64::NAN,
            };
            let ok = grows && (timing - 1.0).abs() <= 0.1;
            holds &= ok;
            values.push((format!("growth_time_ratio_k{k}"), timing));
            rows.push(format!(
                "K = {k}: |e| {} 10× its start (rate {rate:.3} /s); time to 5× / the linearisation's = {timing:.3}",
                if grows { "grows past" } else { "does not reach" }
            ));
        }
    }
    vec![Claim::new(
        "stability.bi-agent",
        "Sec. Bi-agent stability",
        "Bi-agent system (b straight, a pursuing with gain K_a): the origin of the linearised error dynamics is exponentially stable for K_a > 0.",
        "two agents 1 m apart at 0.1 m/s (α = v/r = 0.1 /s), γ_a = γ_b = 0.02 rad at the start, b with K_b = 0; for K_a > 0 (0.05, 0.1, 1): the error |(γ_a, γ_b)| ends ≤ 1/10 of its start and stays within 1/10 of its start of the solution of Eq. 14; for K_a < 0 (−0.05, −0.1): it grows past 10× its start, reaching 5× within 10 % of the time Eq. 14 predicts",
        rows.join("; "),
        &values.iter().map(|(k, v)| (k.as_str(), *v)).collect::<Vec<_>>(),
        holds,
    )]
}

/// The ε / μ(k) trade-off of the Discussion, over the dwell bounds of [`super::setups::TRADE_OFF`].
fn trade_off(runs: &Runs) -> Vec<Claim> {
    let rows: Vec<(f64, f64, Vec<f64>)> = runs
        .trade_off
        .iter()
        .map(|(na, ms)| {
            let rate = mean(&ms.iter().map(|m| m.switches_per_agent_second).collect::<Vec<_>>());
            (*na, rate, ms.iter().map(|m| m.cohesion).collect())
        })
        .collect();
    let falls = rows.len() > 1 && rows.windows(2).all(|w| w[1].1 < w[0].1);
    let empty = (f64::NAN, f64::NAN, Vec::new());
    let (first, last) = (rows.first().unwrap_or(&empty), rows.last().unwrap_or(&empty));
    let (bigger, test) = stats::greater(&first.2, &last.2);
    let claim = Claim::new(
        "sim1.dwell-trade-off",
        "Discussion",
        "ε and μ(k) tune the dwell bound: a shorter N̄ₐ allows more frequent switching at the cost of a bigger compact set of trajectories.",
        "paper-sim-20 with (μ, ε) giving N̄ₐ from 0.99 to 23 s, over the seeds: mean switches per agent per second fall with every longer N̄ₐ, and the final / initial RMS radius is larger at the shortest N̄ₐ than at the longest (Welch, one-sided, 5 %)",
        format!(
            "{}; radius at {:.2} s > at {:.2} s: t = {:.2}, df = {:.1}, p = {:.3}",
            rows.iter()
                .map(|(na, rate, set)| format!(
                    "N̄ₐ = {na:.2} s: {rate:.3} switches /s, radius ×{:.2}",
                    stats::interval(set)
                ))
                .collect::<Vec<_>>()
                .join("; "),
            first.0,
            last.0,
            test.t,
            test.df,
            test.p_greater
        ),
        &[("rate_shortest", first.1), ("rate_longest", last.1), ("p", test.p_greater)],
        false,
    );
    // Switching that does not fall with N̄ₐ refutes the claim whatever the radius does.
    vec![if falls { claim.tested(bigger) } else { claim }]
}

/// "Tracking only one neighbouring agent allows the system to be easily scalable": the sim1
/// measures at growing N, at the same density.
fn scalability(runs: &Runs) -> Vec<Claim> {
    let rows: Vec<(u32, f64, f64)> = runs
        .scale
        .iter()
        .map(|(n, ms)| {
            let p = mean(&ms.iter().map(|m| m.late_polarisation).collect::<Vec<_>>());
            let c = mean(&ms.iter().map(|m| m.cohesion).collect::<Vec<_>>());
            (*n, p, c)
        })
        .collect();
    let base = rows.first().copied();
    let keeps = base.is_some_and(|(_, p0, c0)| rows.iter().all(|(_, p, c)| *p >= p0 - 0.1 && *c <= 1.25 * c0));
    let largest = rows.last().map_or(0, |r| r.0);
    vec![Claim::new(
        "discussion.scalable",
        "Discussion",
        "Tracking only one neighbour lets the system scale to large groups without more sensing or bandwidth.",
        "one attention edge per agent at every N (by construction of the law: it passes by design); and paper-sim-20 at N up to the largest, same density, mean over the seeds: late polarisation ≥ N = 20's − 0.1 and final / initial RMS radius ≤ 1.25 × N = 20's (our margins)",
        rows.iter()
            .map(|(n, p, c)| format!("N = {n}: late polarisation {p:.3}, radius ×{c:.2}"))
            .collect::<Vec<_>>()
            .join("; "),
        &[("largest_n", f64::from(largest))],
        rows.len() > 1 && keeps,
    )]
}

fn fmt_list(v: &[f64], digits: usize) -> String {
    v.iter().map(|x| format!("{x:.digits$}")).collect::<Vec<_>>().join(", ")
}

/// Switches per agent per second of a run.
fn switch_rate(r: &RunData) -> f64 {
    let n = r.agents();
    let total: usize = (0..n).map(|i| switch_ticks(&r.signal(i)).len()).sum();
    let span = r.t.last().copied().unwrap_or(0.0) - r.t.first().copied().unwrap_or(0.0);
    if span > 0.0 { total as f64 / n as f64 / span } else { 0.0 }
}

fn final_polarisation(r: &RunData) -> f64 {
    r.first_last().1.polarisation
}

/// Mean heading variance and polarisation over the first and the last tenth of a run:
/// (variance first, variance last, polarisation first, polarisation last).
fn tenths(r: &RunData) -> (f64, f64, f64, f64) {
    let m = &r.metrics;
    let k = (m.len() / 10).max(1).min(m.len());
    let avg = |rows: &[stmr_metrics::MetricsRow], f: fn(&stmr_metrics::MetricsRow) -> f64| {
        mean(&rows.iter().map(f).collect::<Vec<_>>())
    };
    let (first, last) = (&m[..k], &m[m.len() - k..]);
    (
        avg(first, |x| x.heading_variance),
        avg(last, |x| x.heading_variance),
        avg(first, |x| x.polarisation),
        avg(last, |x| x.polarisation),
    )
}

/// "General directional consensus" as the sentence reads it: in every run the headings come
/// together (variance falls, polarisation rises from the first tenth to the last), at no set
/// level.
fn consensus_as_written(id: &str, rs: &[RunData]) -> Claim {
    let t: Vec<(f64, f64, f64, f64)> = rs.iter().map(tenths).collect();
    let holds = t.iter().filter(|(v0, v1, p0, p1)| v1 < v0 && p1 > p0).count();
    Claim::new(
        id,
        "",
        "",
        "in every run, heading variance over the last tenth < over the first tenth, and polarisation over the last tenth > over the first tenth (no level set)",
        format!(
            "holds in {holds} of {} runs; heading variance first → last tenth: {}; polarisation: {}",
            t.len(),
            t.iter().map(|(a, b, _, _)| format!("{a:.2}→{b:.2}")).collect::<Vec<_>>().join(", "),
            t.iter().map(|(_, _, a, b)| format!("{a:.2}→{b:.2}")).collect::<Vec<_>>().join(", ")
        ),
        &[("runs_holding", holds as f64), ("runs", t.len() as f64)],
        !t.is_empty() && holds == t.len(),
    )
}

/// Why the polarisation ≥ 0.8 criteria were revised.
const CONSENSUS_REVISED: &str = "the sentence says \"general directional consensus\" and gives no level, and the paper calls STMR's polarisation \"continuously variable\"; polarisation ≥ 0.8 reads more into it";

/// The sim1 claims under the physical flow, each twin under Eq. 2 as printed (`<id>.printed`)
/// right after it (and after its as-written row).
fn sim1(runs: &Runs) -> Vec<Claim> {
    let seeds = runs.suite.seeds();
    let physical = sim1_with(&seeds, &runs.dwell, &runs.nodwell, "", "");
    let printed = sim1_with(&seeds, &runs.dwell_printed, &runs.nodwell_printed, ".printed", " (Eq. 2 as printed)");
    groups(physical).into_iter().zip(groups(printed)).flat_map(|(a, p)| a.into_iter().chain(p)).collect()
}

#[allow(clippy::too_many_lines)]
fn sim1_with(seeds: &[u64], dwell: &[RunData], nodwell: &[RunData], suffix: &str, how: &str) -> Vec<Claim> {
    let id = |base: &str| format!("{base}{suffix}");
    let fig = "Figs. sim1a, sim1b";
    let p_dwell: Vec<f64> = dwell.iter().map(final_polarisation).collect();
    let p_nodwell: Vec<f64> = nodwell.iter().map(final_polarisation).collect();
    let mut out = Claim::new(
        &id("sim1.directional-consensus"),
        fig,
        "N = 20 with dwell time: the agents show general directional consensus for each initial condition.",
        "mean final polarisation over the initial conditions ≥ 0.8",
        format!("final polarisation per seed {seeds:?}: {} (mean {:.3}){how}", fmt_list(&p_dwell, 3), mean(&p_dwell)),
        &[("mean_final_polarisation", mean(&p_dwell))],
        mean(&p_dwell) >= 0.8,
    )
    .revised(CONSENSUS_REVISED, consensus_as_written("", dwell))
    .to_vec();

    // Bounded orientations: no agent's heading runs away (a full turn or more from its start).
    let turn = |r: &RunData| {
        (0..r.agents())
            .map(|i| {
                let u = unwrap(&r.headings(i));
                let start = u.first().copied().unwrap_or(0.0);
                u.iter().map(|v| (v - start).abs()).fold(0.0, f64::max)
            })
            .fold(0.0, f64::max)
    };
    let turns: Vec<f64> = dwell.iter().map(turn).collect();
    let max_turn = turns.iter().copied().fold(0.0, f64::max);
    out.push(Claim::new(
        &id("sim1.bounded-headings"),
        fig,
        "The orientations θᵢ stay bounded.",
        "no agent's unwrapped heading moves more than 2π from its initial value, in any run",
        format!("largest heading excursion per seed: {} rad{how}", fmt_list(&turns, 2)),
        &[("max_heading_excursion", max_turn)],
        max_turn <= std::f64::consts::TAU,
    ));

    // The RMS radius, as `stmr sweep`'s cohesion and "where the claims hold" measure it.
    let radius_at = |r: &RunData, k: usize| rms_radius(&r.positions(k));
    let growth = |r: &RunData| radius_at(r, r.poses.len().saturating_sub(1)) / radius_at(r, 0).max(1e-9);
    let g: Vec<f64> = dwell.iter().map(growth).collect();
    let max_g = g.iter().copied().fold(0.0, f64::max);
    // As written, "bounded over time": the radius stops growing, i.e. its largest value over the
    // last quarter is no new maximum (no more than 5 % above the largest before).
    let stops = |r: &RunData| {
        let radii: Vec<f64> = (0..r.poses.len()).map(|k| radius_at(r, k)).collect();
        let cut = radii.len() * 3 / 4;
        let before = radii[..cut].iter().copied().fold(0.0, f64::max);
        radii[cut..].iter().copied().fold(0.0, f64::max) / before.max(1e-9)
    };
    let late: Vec<f64> = dwell.iter().map(stops).collect();
    let worst_late = late.iter().copied().fold(0.0, f64::max);
    out.extend(
        Claim::new(
            &id("sim1.bounded-states"),
            fig,
            "The agents' states are bounded over time and group motion is achieved (Discussion).",
            "final swarm radius (RMS distance from the centroid) ≤ 2× the initial one, in every run",
            format!("final / initial RMS radius per seed: {}{how}", fmt_list(&g, 2)),
            &[("max_radius_growth", max_g)],
            max_g <= 2.0,
        )
        .revised(
            "the sentence says the states are bounded over time; the factor 2 is ours, and a finite run can only show that the radius stops growing",
            Claim::new(
                "",
                "",
                "",
                "the swarm's RMS radius stops growing: its largest value over the last quarter of the run ≤ 1.05 × its largest value before, in every run (group motion: the consensus rows)",
                format!("largest radius over the last quarter / largest before, per seed: {}{how}", fmt_list(&late, 2)),
                &[("max_late_growth", worst_late)],
                !late.is_empty() && worst_late <= 1.05,
            ),
        ),
    );

    let d = &dwell.first().map(|r| r.scenario.dwell.clone()).unwrap_or_default();
    let na = d.average_dwell_time();
    let mut worst = f64::NEG_INFINITY;
    let mut switches = 0usize;
    for r in dwell {
        for i in 0..r.agents() {
            let s: Vec<u64> = switch_ticks(&r.signal(i)).into_iter().map(|k| k as u64).collect();
            switches += s.len();
            if let Some(w) = worst_dwell_excess(&s, r.scenario.dt, r.scenario.dwell.n0, na) {
                worst = worst.max(w.excess);
            }
        }
    }
    out.push(Claim::new(
        &id("sim1.dwell-bound"),
        "Fig. simexp2",
        "Switching respects the average dwell time bound N_σ(t₀, t) ≤ N₀ + (t − t₀)/N̄ₐ.",
        "every window of every agent's switching signal (read from the recorded targets) in every run with dwell time, excess ≤ 1e-9 (the gate enforces the bound by construction: this checks the runs obey it)",
        format!(
            "{switches} switches checked over all windows; worst N_σ − (N₀ + Δt/N̄ₐ) = {worst:.3} (N₀ = {}, N̄ₐ = {na:.3} s){how}",
            d.n0
        ),
        &[("worst_excess", worst), ("switches", switches as f64)],
        worst <= DWELL_CHECK_TOLERANCE,
    ));

    let rates_d: Vec<f64> = dwell.iter().map(switch_rate).collect();
    let rates_n: Vec<f64> = nodwell.iter().map(switch_rate).collect();
    let ratio = mean(&rates_n) / mean(&rates_d).max(1e-12);
    out.push(Claim::new(
        &id("sim1c.switching-rate"),
        "Figs. simexp2, sim1c",
        "Without the dwell time bound the agents switch at a much higher frequency.",
        "mean switches per agent per second without dwell ≥ 5× with dwell",
        format!("{:.3} /s without vs {:.3} /s with dwell ({ratio:.1}×){how}", mean(&rates_n), mean(&rates_d)),
        &[("rate_nodwell", mean(&rates_n)), ("rate_dwell", mean(&rates_d)), ("ratio", ratio)],
        ratio >= 5.0,
    ));
    out.extend(
        Claim::new(
            &id("sim1c.directional-consensus"),
            "Fig. sim1c",
            "Without dwell time the agents still show general directional consensus over time.",
            "mean final polarisation over the initial conditions ≥ 0.8",
            format!("final polarisation per seed: {} (mean {:.3}){how}", fmt_list(&p_nodwell, 3), mean(&p_nodwell)),
            &[("mean_final_polarisation", mean(&p_nodwell))],
            mean(&p_nodwell) >= 0.8,
        )
        .revised(CONSENSUS_REVISED, consensus_as_written("", nodwell)),
    );
    let groups = |rs: &[RunData]| -> Vec<f64> {
        rs.iter().map(|r| Graph::proximity(&r.final_positions(), GROUP_LINK).components() as f64).collect()
    };
    let (gd, gn) = (groups(dwell), groups(nodwell));
    let fragments = stats::greater(&gn, &gd);
    out.push(Claim::new(
        &id("sim1c.fragmentation"),
        "Fig. sim1c",
        "Without dwell time the swarm fragments into smaller groups (more than with it).",
        "fragmentation = connected components of the final proximity graph (link ≤ 1 m); mean without dwell > mean with dwell (Welch, one-sided, 5 %)",
        format!(
            "groups per seed without dwell: {} (mean {:.2}); with dwell: {} (mean {:.2}); t = {:.2}, df = {:.1}, p = {:.3}{how}",
            fmt_list(&gn, 0),
            mean(&gn),
            fmt_list(&gd, 0),
            mean(&gd),
            fragments.1.t,
            fragments.1.df,
            fragments.1.p_greater
        ),
        &[("groups_nodwell", mean(&gn)), ("groups_dwell", mean(&gd)), ("p", fragments.1.p_greater)],
        false,
    )
    .tested(fragments.0));
    // Factions: groups of the proximity graph sampled once a second (faster, agents crossing the
    // link length would read as splits).
    let events = |rs: &[RunData]| {
        rs.iter().fold((0, 0), |(s, m), r| {
            let every = (1.0 / r.scenario.dt).round().max(1.0) as usize;
            let samples: Vec<Vec<usize>> =
                (0..r.poses.len()).step_by(every).map(|k| group_labels(&r.positions(k), GROUP_LINK)).collect();
            let (a, b) = faction_events(&samples, FACTION);
            (s + a, m + b)
        })
    };
    let ((split, rejoin), (split_n, rejoin_n)) = (events(dwell), events(nodwell));
    out.push(Claim::new(
        &id("sim1.factions-rejoin"),
        "Fig. sim1a",
        "Factions that split off often rejoin, given the average dwell time bound is enforced.",
        "factions = groups of ≥ 2 agents of the proximity graph (link ≤ 1 m), sampled every second; with dwell, over all runs: at least one split, and rejoins ≥ ½ of the splits",
        format!(
            "with dwell: {split} splits, {rejoin} rejoins; without: {split_n} splits, {rejoin_n} rejoins{how}"
        ),
        &[("splits", split as f64), ("rejoins", rejoin as f64), ("splits_nodwell", split_n as f64), ("rejoins_nodwell", rejoin_n as f64)],
        split > 0 && 2 * rejoin >= split,
    ));
    out
}

fn simexp2(runs: &Runs) -> Vec<Claim> {
    // Before each switch k ≥ 2 of every agent, the average dwell time so far, t/(k − 1), is at least
    // N̄ₐ (with N₀ = 1 this is the bound on the window [0, t]).
    let mut worst = f64::INFINITY;
    let mut count = 0;
    for r in &runs.dwell {
        let na = r.scenario.dwell.average_dwell_time();
        for i in 0..r.agents() {
            // Switch number k + 1 happens after k earlier ones.
            for (k, &tick) in switch_ticks(&r.signal(i)).iter().enumerate().skip(1) {
                worst = worst.min((r.t[tick] - r.t[0]) / k as f64 / na);
                count += 1;
            }
        }
    }
    vec![Claim::new(
        "simexp2.switch-above-minimum",
        "Fig. simexp2",
        "Switching between tracked agents occurs only when the agent's average dwell time is above the minimum N̄ₐ.",
        "at every switch after the first, of every agent in every run with dwell, (time so far)/(earlier switches) ≥ N̄ₐ (holds by construction of the gate, N₀ = 1)",
        if count == 0 {
            "no agent switched twice".to_owned()
        } else {
            format!("{count} switches; smallest (t / earlier switches) / N̄ₐ = {worst:.3}")
        },
        &[("min_ratio", if count == 0 { f64::NAN } else { worst })],
        count > 0 && worst >= 1.0 - 1e-9,
    )]
}

/// Heading of the controlled agent (0) and its distance from the formation's centroid at the end.
fn controlled(r: &RunData) -> (Vec<f64>, f64) {
    let theta: Vec<f64> = r.headings(0).into_iter().map(wrap_angle).collect();
    let last = r.final_positions();
    let ring = centroid(&last[1..]);
    let me = last.first().copied().unwrap_or(ring);
    (theta, (me.0 - ring.0).hypot(me.1 - ring.1))
}

fn by_kind(rs: &[RunData], kind: stmr_config::scenario::ControllerKind) -> Option<&RunData> {
    COMPARED.iter().position(|k| *k == kind).and_then(|i| rs.get(i))
}

fn comp_a(runs: &Runs) -> Vec<Claim> {
    use stmr_config::scenario::ControllerKind as K;
    let fig = "Fig. comp_a";
    let get = |k| by_kind(&runs.comp_a, k).map(controlled);
    let (Some((wfi, _)), Some((vic, _)), Some((stmr, stmr_d)), Some((cs, cs_d))) =
        (get(K::MaWfi), get(K::Vicsek), get(K::StmrPursuit), get(K::CuckerSmale))
    else {
        return Vec::new();
    };
    let t = &runs.comp_a[0].t;
    let last = |v: &[f64]| v.last().copied().unwrap_or(f64::NAN);
    let settle = |v: &[f64]| super::measure::settling_time(t, v, HEADING_TOL);
    let ring_radius = runs.comp_a[0].scenario.initial.poses.get(1).map_or(0.6, |p| p.x.hypot(p.y));
    let offset = stmr.first().copied().unwrap_or(0.0);
    let (sw, sv) = (settle(&wfi), settle(&vic));
    let show = |s: Option<f64>| s.map_or("never".to_owned(), |x| format!("{x:.2} s"));
    let mut out = vec![
        Claim::new(
            "comp_a.ma-wfi-reaches-zero",
            fig,
            "One controlled agent in an established formation: the MA-WFI agent reaches θ* = 0 from its initial offset.",
            "|θ| ≤ 0.05 rad at the end",
            format!("θ from {offset:.2} rad to {:.4} rad (settled {})", last(&wfi), show(sw)),
            &[("final_heading", last(&wfi))],
            last(&wfi).abs() <= HEADING_TOL,
        ),
        Claim::new(
            "comp_a.vicsek-faster",
            fig,
            "The Vicsek agent also reaches θ* = 0, faster than MA-WFI.",
            "Vicsek settles within 0.05 rad for good, earlier than MA-WFI (which must settle too)",
            format!("settling time Vicsek {}, MA-WFI {}", show(sv), show(sw)),
            &[("settle_vicsek", sv.unwrap_or(f64::NAN)), ("settle_ma_wfi", sw.unwrap_or(f64::NAN))],
            matches!((sv, sw), (Some(a), Some(b)) if a < b),
        ),
    ];
    // As written: "initially continues in its initial orientation" (the first 2 s within 0.1 rad
    // of it), "before returning towards the other agents" (its distance to the formation's
    // centroid ends below its largest), "does not reach θ* = 0" (never settles within 0.05 rad)
    // and "participates" (never farther from the centroid than twice the ring's radius).
    let stmr_run = by_kind(&runs.comp_a, K::StmrPursuit);
    let distances: Vec<f64> = stmr_run.map_or_else(Vec::new, |r| {
        (0..r.poses.len())
            .map(|k| {
                let p = r.positions(k);
                let c = centroid(&p[1..]);
                (p[0].0 - c.0).hypot(p[0].1 - c.1)
            })
            .collect()
    });
    let early = t.iter().zip(&stmr).take_while(|(tk, _)| **tk - t[0] <= 2.0).map(|(_, th)| (th - offset).abs());
    let early_turn = early.fold(0.0, f64::max);
    let farthest = distances.iter().copied().fold(0.0, f64::max);
    let stmr_settles = settle(&stmr);
    out.extend(
        Claim::new(
            "comp_a.stmr-rejoins",
            fig,
            "The STMR agent does not reach θ* = 0 but returns towards the other agents and participates in the formation.",
            "|θ| > 0.05 rad at the end, and the agent ends inside the ring (distance to the formation's centroid ≤ its radius)",
            format!(
                "final θ {:.3} rad (settled within 0.05 rad: {}); distance to the formation's centroid {stmr_d:.2} m (ring radius {ring_radius:.2} m)",
                last(&stmr),
                show(stmr_settles)
            ),
            &[("final_heading", last(&stmr)), ("distance_to_formation", stmr_d)],
            last(&stmr).abs() > HEADING_TOL && stmr_d <= ring_radius,
        )
        .revised(
            "the sentence is about the whole run (continues at first, returns, never reaches θ* = 0, participates), not the last tick's θ and position",
            Claim::new(
                "",
                "",
                "",
                "over the first 2 s within 0.1 rad of its initial heading; never settles within 0.05 rad of θ* = 0; its distance to the formation's centroid ends below its largest, and never exceeds twice the ring radius",
                format!(
                    "largest turn over the first 2 s {early_turn:.3} rad; settled within 0.05 rad: {}; distance to the centroid: largest {farthest:.2} m, final {stmr_d:.2} m (ring radius {ring_radius:.2} m)",
                    show(stmr_settles)
                ),
                &[("early_turn", early_turn), ("farthest", farthest), ("distance_to_formation", stmr_d)],
                early_turn <= 0.1
                    && stmr_settles.is_none()
                    && stmr_d < farthest
                    && farthest <= 2.0 * ring_radius,
            ),
        ),
    );
    let [inert, inert_as_written] = Claim::new(
        "comp_a.cucker-smale-inert",
        fig,
        "The Cucker–Smale agent does not participate in the motion (it keeps its initial offset).",
        "|θ(end) − θ(0)| ≤ 0.05 rad",
        format!("θ from {offset:.2} rad to {:.3} rad", last(&cs)),
        &[("heading_change", last(&cs) - offset)],
        (last(&cs) - offset).abs() <= HEADING_TOL,
    )
    .revised(
        "the sentence says only that the agent \"does not participate in the motion\", not that its heading stays within 0.05 rad",
        Claim::new(
            "",
            "",
            "",
            "the agent ends outside the formation: distance to the formation's centroid > the ring radius (the converse of the STMR agent's test)",
            format!("distance to the formation's centroid {cs_d:.2} m (ring radius {ring_radius:.2} m)"),
            &[("distance_to_formation", cs_d)],
            cs_d > ring_radius,
        ),
    );
    out.push(inert);
    out.push(inert_as_written);
    out
}

fn compare(runs: &Runs) -> Vec<Claim> {
    use stmr_config::scenario::ControllerKind as K;
    let fig = "Fig. compare";
    let (Some(stmr), Some(wfi), Some(vic), Some(cs)) = (
        by_kind(&runs.compare, K::StmrPursuit),
        by_kind(&runs.compare, K::MaWfi),
        by_kind(&runs.compare, K::Vicsek),
        by_kind(&runs.compare, K::CuckerSmale),
    ) else {
        return Vec::new();
    };
    let growth = swarm_radius(&stmr.final_positions()) / swarm_radius(&stmr.positions(0)).max(1e-9);
    let (v0, v1) = vic.first_last();
    let drift = wrap_angle(v1.mean_heading - v0.mean_heading);
    let velocity_spread = |poses: Option<&Vec<stmr_proto::Pose>>| {
        let vel: Vec<(f64, f64)> =
            poses.into_iter().flatten().map(|p| (p.v * p.theta.cos(), p.v * p.theta.sin())).collect();
        let m = centroid(&vel);
        vel.iter().map(|v| (v.0 - m.0).hypot(v.1 - m.1)).fold(0.0, f64::max)
    };
    let (cs_start, cs_spread) = (velocity_spread(cs.poses.first()), velocity_spread(cs.poses.last()));
    let (p_wfi, p_wfi0) = (final_polarisation(wfi), wfi.first_last().0.polarisation);
    // As written, "cohesion and group motion": one group at the end (proximity links ≤ 1 m), and
    // the group travels: its centroid moves at least half of what one agent drives.
    let groups_end = Graph::proximity(&stmr.final_positions(), GROUP_LINK).components();
    let travelled = {
        let (a, b) = (centroid(&stmr.positions(0)), centroid(&stmr.final_positions()));
        (b.0 - a.0).hypot(b.1 - a.1)
    };
    let drive = stmr.scenario.speed * (stmr.t.last().copied().unwrap_or(0.0) - stmr.t.first().copied().unwrap_or(0.0));
    let mut out = Claim::new(
        "compare.stmr-cohesion",
        fig,
        "All agents controlled: STMR agents show cohesion and group motion.",
        "final swarm radius (largest distance from the centroid) ≤ 2× the initial one",
        format!("final / initial radius {growth:.2}; final polarisation {:.3}", final_polarisation(stmr)),
        &[("radius_growth", growth)],
        growth <= 2.0,
    )
    .revised(
        "the sentence gives no radius; the factor 2 of a 0.6 m ring is ours",
        Claim::new(
            "",
            "",
            "",
            "cohesion: the final proximity graph (links ≤ 1 m) is one group; group motion: its centroid moved at least half the distance one agent drives (v·T/2)",
            format!("{groups_end} group(s) at the end; the centroid moved {travelled:.2} m (v·T/2 = {:.2} m)", drive / 2.0),
            &[("groups", groups_end as f64), ("centroid_travel", travelled)],
            groups_end == 1 && travelled >= drive / 2.0,
        ),
    )
    .to_vec();
    out.push(Claim::new(
        "compare.ma-wfi-no-convergence",
        fig,
        "MA-WFI, designed for one controlled agent, does not converge when all agents are controlled.",
        "final polarisation < 0.9",
        format!(
            "final polarisation {p_wfi:.3}; at the start {p_wfi0:.3}: the paper's \"same initial conditions as in the first case\" are an aligned ring, which this MA-WFI (K_w = 40, basis cos γ) keeps"
        ),
        &[("final_polarisation", p_wfi), ("initial_polarisation", p_wfi0)],
        p_wfi < 0.9,
    ));
    out.extend(
        Claim::new(
            "compare.vicsek-average-orientation",
            fig,
            "Vicsek agents converge to the average orientation of the group.",
            "final polarisation ≥ 0.99 and mean heading within 0.1 rad of the initial mean heading",
            format!("final polarisation {:.4}; mean heading moved {drift:.3} rad", v1.polarisation),
            &[("final_polarisation", v1.polarisation), ("mean_heading_drift", drift)],
            v1.polarisation >= 0.99 && drift.abs() <= 0.1,
        )
        .revised(
            "the sentence says the agents converge to the group's average orientation (\"an arbitrary general swarm heading\" in the connectivity results), not to the initial mean heading",
            Claim::new(
                "",
                "",
                "",
                "final polarisation ≥ 0.99 and final heading variance ≤ 0.05 rad² (wherever the common heading lies)",
                format!("final polarisation {:.4}; final heading variance {:.4} rad²", v1.polarisation, v1.heading_variance),
                &[("final_polarisation", v1.polarisation), ("final_heading_variance", v1.heading_variance)],
                v1.polarisation >= 0.99 && v1.heading_variance <= 0.05,
            ),
        ),
    );
    out.push(Claim::new(
        "compare.cucker-smale-equilibrium",
        fig,
        "Cucker–Smale agents converge to an equilibrium velocity.",
        "largest deviation of an agent's velocity from the mean velocity at the end ≤ 0.01 m/s",
        format!("largest velocity deviation {cs_spread:.4} m/s (at the start, with speeds ½ to 3⁄2 of the others': {cs_start:.4} m/s)"),
        &[("velocity_spread", cs_spread), ("velocity_spread_start", cs_start)],
        cs_spread <= 0.01,
    ));
    out
}

/// The connectivity claims under both edge weightings, each claim's feedback twin
/// (`<id>.feedback`) right after it, then the heading claims of Fig. connectivity2.
fn connectivity(runs: &Runs) -> Vec<Claim> {
    let [coupling, feedback] = EdgeWeight::ALL.map(|w| connectivity_graphs(runs, w));
    let mut out: Vec<Claim> = coupling.into_iter().zip(feedback).flat_map(|(a, b)| a.into_iter().chain(b)).collect();
    out.extend(connectivity_headings(runs));
    out
}

/// The claims about the interaction graphs, with the graphs weighted by `w`: one group per
/// claim (a revised criterion and its as-written one form one group).
#[allow(clippy::too_many_lines)]
fn connectivity_graphs(runs: &Runs, w: EdgeWeight) -> Vec<Vec<Claim>> {
    use stmr_config::scenario::ControllerKind as K;
    let (suffix, fig, fig_union) = match w {
        EdgeWeight::Coupling => ("", "Fig. connectivity", "Fig. connectivity (union)"),
        EdgeWeight::Feedback => {
            (".feedback", "Fig. connectivity (feedback weights)", "Fig. connectivity (union, feedback weights)")
        }
    };
    let id = |base: &str| format!("{base}{suffix}");
    let rs = &runs.connectivity;
    let Some(stmr) = by_kind(rs, K::StmrPursuit) else {
        return Vec::new();
    };
    let m = stmr.under(w);
    let n = stmr.agents();
    let max_l2 = m.iter().map(|m| m.lambda2).fold(0.0, f64::max);
    let mut out = vec![vec![Claim::new(
        &id("connectivity.stmr-lambda2-zero"),
        fig,
        "STMR's instantaneous algebraic connectivity λ₂(G) is zero at every instant (each agent attends to one other).",
        "max over ticks of λ₂(G) ≤ 1e-9",
        format!("N = {n}: max λ₂(G) = {max_l2:.2e} over {} ticks", m.len()),
        &[("max_lambda2", max_l2)],
        max_l2 <= ZERO,
    )]];
    let others: Vec<(&str, f64, f64)> = COMPARED
        .iter()
        .zip(rs)
        .filter(|(k, _)| **k != K::StmrPursuit)
        .map(|(k, r)| {
            let m = r.under(w);
            let connected = m.iter().filter(|m| m.lambda2 > ZERO).count() as f64 / m.len().max(1) as f64;
            let min = m.iter().map(|m| m.lambda2).fold(f64::INFINITY, f64::min);
            (label(*k), connected, min)
        })
        .collect();
    let all_connected = others.iter().all(|(_, c, _)| *c >= 1.0);
    // As written: C-S and MA-WFI connected at every tick, Vicsek with some agents interacting
    // (an edge of positive weight, which under coupling weights is two agents within its
    // radius) at every tick.
    let fully: Vec<(&str, f64)> = others
        .iter()
        .zip(COMPARED.iter().filter(|k| **k != K::StmrPursuit))
        .filter(|(_, k)| **k != K::Vicsek)
        .map(|((l, c, _), _)| (*l, *c))
        .collect();
    let vicsek_grouped = by_kind(rs, K::Vicsek).map_or(0.0, |r| {
        let ticks = r.interacting(w);
        ticks.iter().filter(|&&a| a >= 2).count() as f64 / ticks.len().max(1) as f64
    });
    out.push(
        Claim::new(
            &id("connectivity.others-connected"),
            fig,
            "The other models are connected at every instant (C-S and MA-WFI fully, Vicsek in subsets).",
            "λ₂(G) > 1e-9 at every tick for each of MA-WFI, Vicsek, Cucker–Smale",
            others
                .iter()
                .map(|(l, c, m)| format!("{l}: connected on {:.1} % of ticks (min λ₂ {m:.3})", c * 100.0))
                .collect::<Vec<_>>()
                .join("; "),
            &others.iter().map(|(l, c, _)| (*l, *c)).collect::<Vec<_>>(),
            all_connected,
        )
        .revised(
            "for Vicsek the sentence says only that \"a subset of agents are fully connected\", not that its whole graph is (λ₂ > 0)",
            Claim::new(
                "",
                "",
                "",
                "λ₂(G) > 1e-9 at every tick for MA-WFI and Cucker–Smale; Vicsek: at every tick some agents interact (an edge of positive weight between two of them)",
                format!(
                    "{}; Vicsek: agents interacting on {:.1} % of ticks",
                    fully.iter().map(|(l, c)| format!("{l}: connected on {:.1} % of ticks", c * 100.0)).collect::<Vec<_>>().join("; "),
                    vicsek_grouped * 100.0
                ),
                &[fully.as_slice(), &[("vicsek_interacting", vicsek_grouped)]].concat(),
                fully.iter().all(|(_, c)| *c >= 1.0) && vicsek_grouped >= 1.0,
            ),
        )
        .to_vec(),
    );
    let lowest = rs
        .iter()
        .zip(COMPARED)
        .filter(|(_, k)| *k != K::StmrPursuit)
        .all(|(r, _)| m.iter().zip(r.under(w)).all(|(a, b)| a.lambda2 <= b.lambda2 + ZERO));
    out.push(vec![Claim::new(
        &id("connectivity.stmr-lowest"),
        fig,
        "At each instant STMR has the lowest connectivity of the four.",
        "λ₂_STMR(t) ≤ λ₂_X(t) at every tick, for every other model X",
        (if lowest { "holds at every tick" } else { "fails on some tick" }).to_owned(),
        &[("holds", f64::from(u8::from(lowest)))],
        lowest,
    )]);
    // Conventional models: connectivity high at the start, lower as they align.
    let fades: Vec<(&str, f64, f64)> = COMPARED
        .iter()
        .zip(rs)
        .filter(|(k, _)| **k != K::StmrPursuit)
        .map(|(k, r)| {
            let m = r.under(w);
            let tenth = (m.len() / 10).max(1).min(m.len());
            let avg = |rows: &[stmr_metrics::MetricsRow]| mean(&rows.iter().map(|x| x.lambda2).collect::<Vec<_>>());
            (label(*k), avg(&m[..tenth]), avg(&m[m.len() - tenth..]))
        })
        .collect();
    out.push(vec![Claim::new(
        &id("connectivity.conventional-fades"),
        fig,
        "The conventional models' connectivity is much higher at the start and decreases as the agents converge.",
        "for each of MA-WFI, Vicsek and Cucker–Smale, mean λ₂(G) over the last tenth of the run ≤ half its mean over the first tenth",
        fades.iter().map(|(l, a, b)| format!("{l}: mean λ₂(G) {a:.3} → {b:.3}")).collect::<Vec<_>>().join("; "),
        &fades.iter().flat_map(|(l, a, b)| [(*l, *a), (*l, *b)]).collect::<Vec<_>>(),
        fades.iter().all(|(_, a, b)| *b <= 0.5 * a && *a > ZERO),
    )]);
    let (s0, s1) = (m.first().copied().unwrap_or_default(), m.last().copied().unwrap_or_default());
    out.push(vec![Claim::new(
        &id("connectivity.stmr-union-rises"),
        fig_union,
        "STMR's union-graph connectivity λ₂(G∪) rises over time.",
        "λ₂(G∪) at the end > 0 and > its value at the first tick (it never decreases: checked by the monitor's tests)",
        format!("λ₂(G∪) from {:.4} to {:.4}", s0.lambda2_union, s1.lambda2_union),
        &[("initial", s0.lambda2_union), ("final", s1.lambda2_union)],
        s1.lambda2_union > ZERO && s1.lambda2_union > s0.lambda2_union,
    )]);
    let works: Vec<(&str, f64)> = COMPARED
        .iter()
        .zip(rs)
        .map(|(k, r)| (label(*k), r.under(w).last().map_or(0.0, |m| m.attentional_work)))
        .collect();
    let w_stmr = works.first().map_or(0.0, |w| w.1);
    let same_order = works.iter().skip(1).all(|(_, w)| {
        let ratio = w_stmr / w.max(1e-12);
        (0.1..=10.0).contains(&ratio)
    });
    let within = |w: f64| (0.1..=10.0).contains(&(w_stmr / w.max(1e-12)));
    let work = Claim::new(
        &id("connectivity.attentional-work"),
        fig_union,
        "STMR achieves attentional work similar to the other approaches with very low instantaneous connectivity.",
        match w {
            EdgeWeight::Coupling => {
                "W_STMR / W_X within [0.1, 10] for every other model X (\"similar\" read as the same order of magnitude, our band; coupling weights: 1 for STMR, MA-WFI and Vicsek, ψ(r) ≤ 1 for Cucker–Smale, all without unit)"
            }
            EdgeWeight::Feedback => {
                "W_STMR / W_X within [0.1, 10] for every other model X (\"similar\" read as the same order of magnitude, our band)"
            }
        },
        works.iter().map(|(l, w)| format!("{l} W = {w:.2} s")).collect::<Vec<_>>().join("; "),
        &works,
        same_order,
    );
    out.push(match w {
        EdgeWeight::Coupling => vec![work],
        EdgeWeight::Feedback => {
            // Feedback terms are turn rates (rad/s) for STMR, MA-WFI and Vicsek, an acceleration
            // (m/s²) for Cucker–Smale: only the first three share a unit.
            let angular: Vec<(&str, f64)> =
                works.iter().skip(1).filter(|(l, _)| *l != label(K::CuckerSmale)).copied().collect();
            work.revised(
                "Cucker–Smale's feedback term is an acceleration (m/s²), the others' a turn rate (rad/s): its attentional work is in another unit",
                Claim::new(
                    "",
                    "",
                    "",
                    "W_STMR / W_X within [0.1, 10] for the models whose feedback terms are turn rates (MA-WFI, Vicsek)",
                    angular.iter().map(|(l, x)| format!("W_STMR / W_{l} = {:.2}", w_stmr / x.max(1e-12))).collect::<Vec<_>>().join("; "),
                    &angular,
                    !angular.is_empty() && angular.iter().all(|(_, x)| within(*x)),
                ),
            )
            .to_vec()
        }
    });
    // "Different gains might affect the time it takes for attentional work to reach equality …
    // but does not necessarily affect the existence of such a finite time": the first time
    // W_STMR(t) ≥ W_X(t), for each other model X.
    let stmr_work: Vec<f64> = m.iter().map(|r| r.attentional_work).collect();
    let meets: Vec<(&str, Option<f64>)> = COMPARED
        .iter()
        .zip(rs)
        .filter(|(k, _)| **k != K::StmrPursuit)
        .map(|(k, r)| {
            let at = stmr_work
                .iter()
                .zip(r.under(w))
                .zip(&r.t)
                .skip(1)
                .find(|((a, b), _)| **a >= b.attentional_work)
                .map(|(_, t)| t - r.t[0]);
            (label(*k), at)
        })
        .collect();
    out.push(vec![Claim::new(
        &id("connectivity.attentional-work-equality"),
        fig_union,
        "There is a finite time at which STMR's attentional work equals each other model's.",
        "for every other model X, some tick after the first with W_STMR(t) ≥ W_X(t)",
        meets
            .iter()
            .map(|(l, t)| match t {
                Some(t) => format!("{l}: from {t:.2} s"),
                None => format!("{l}: never within the run"),
            })
            .collect::<Vec<_>>()
            .join("; "),
        &meets.iter().map(|(l, t)| (*l, t.unwrap_or(f64::NAN))).collect::<Vec<_>>(),
        meets.iter().all(|(_, t)| t.is_some()),
    )]);
    out
}

/// The heading claims of Fig. connectivity2 (no graph in them).
fn connectivity_headings(runs: &Runs) -> Vec<Claim> {
    use stmr_config::scenario::ControllerKind as K;
    let rs = &runs.connectivity;
    let Some(stmr) = by_kind(rs, K::StmrPursuit) else {
        return Vec::new();
    };
    let (s0, s1) = stmr.first_last();
    let mut out = Vec::new();
    let fig2 = "Fig. connectivity2";
    let finals = |k| by_kind(rs, k).map(|r| r.first_last().1);
    if let (Some(v), Some(c)) = (finals(K::Vicsek), finals(K::CuckerSmale)) {
        let radius = by_kind(rs, K::Vicsek).map_or(f64::NAN, |r| r.scenario.controller.radius);
        out.push(Claim::new(
            "connectivity2.vicsek-cs-converge",
            fig2,
            "Vicsek and C-S agents converge to a common heading: polarisation reaches 1 and heading variance close to 0.",
            "final polarisation ≥ 0.95 and heading variance ≤ 0.05 rad², for both",
            format!(
                "Vicsek P = {:.3}, var = {:.3}; Cucker–Smale P = {:.3}, var = {:.3} (Vicsek's radius R = {radius} m is ours, the paper gives none: see where the claims hold)",
                v.polarisation, v.heading_variance, c.polarisation, c.heading_variance
            ),
            &[
                ("vicsek_polarisation", v.polarisation),
                ("vicsek_variance", v.heading_variance),
                ("cs_polarisation", c.polarisation),
                ("cs_variance", c.heading_variance),
            ],
            [v, c].iter().all(|m| m.polarisation >= 0.95 && m.heading_variance <= 0.05),
        ));
    }
    if let Some(w) = finals(K::MaWfi) {
        out.push(Claim::new(
            "connectivity2.ma-wfi-no-convergence",
            fig2,
            "MA-WFI agents (all controlled) show low polarisation and high heading variance: no convergence.",
            "final polarisation < 0.9",
            format!("final polarisation {:.3}, heading variance {:.3} rad²", w.polarisation, w.heading_variance),
            &[("final_polarisation", w.polarisation), ("heading_variance", w.heading_variance)],
            w.polarisation < 0.9,
        ));
    }
    let half = stmr.metrics.len() / 2;
    let p_late: Vec<f64> = stmr.metrics[half..].iter().map(|m| m.polarisation).collect();
    let p_std = std_dev(&p_late);
    let variance: Vec<f64> = stmr.metrics.iter().map(|m| m.heading_variance).collect();
    let trend = slope(&stmr.t, &variance);
    out.extend(
        Claim::new(
            "connectivity2.stmr-milling",
            fig2,
            "STMR polarisation is continuously variable ('milling about') while the heading variance gradually decreases.",
            "std of polarisation over the second half ≥ 0.02, and final heading variance < initial",
            format!(
                "polarisation std {p_std:.3} over the second half; heading variance from {:.3} to {:.3} rad²",
                s0.heading_variance, s1.heading_variance
            ),
            &[
                ("polarisation_std", p_std),
                ("variance_initial", s0.heading_variance),
                ("variance_final", s1.heading_variance),
            ],
            p_std >= 0.02 && s1.heading_variance < s0.heading_variance,
        )
        .revised(
            "\"gradually decreasing\" is a trend over the run, not two ticks compared",
            Claim::new(
                "",
                "",
                "",
                "std of polarisation over the second half ≥ 0.02 (\"continuously variable\"; the level is ours), and the least-squares slope of the heading variance over the run < 0",
                format!("polarisation std {p_std:.3}; heading variance slope {trend:.2e} rad²/s"),
                &[("polarisation_std", p_std), ("variance_slope", trend)],
                p_std >= 0.02 && trend < 0.0,
            ),
        ),
    );
    // "The lower group polarisation levels observed in STMR agent trajectories relative to C-S
    // and Vicsek simulations": polarisation averaged over the run (one run per model, as the
    // paper's).
    let run_mean = |r: &RunData| mean(&r.metrics.iter().map(|m| m.polarisation).collect::<Vec<_>>());
    let lower: Vec<(&str, f64)> = [K::StmrPursuit, K::CuckerSmale, K::Vicsek]
        .into_iter()
        .filter_map(|k| by_kind(rs, k).map(|r| (label(k), run_mean(r))))
        .collect();
    if let [(_, p_stmr), others @ ..] = lower.as_slice() {
        out.push(Claim::new(
            "connectivity2.stmr-lower-polarisation",
            fig2,
            "STMR's group polarisation is lower than Cucker–Smale's and Vicsek's.",
            "polarisation averaged over the run: STMR < Cucker–Smale and STMR < Vicsek (one run each, as in the paper)",
            lower.iter().map(|(l, p)| format!("{l} {p:.3}")).collect::<Vec<_>>().join("; "),
            &lower,
            others.len() == 2 && others.iter().all(|(_, p)| p_stmr < p),
        ));
    }
    out
}

/// The Turtlebot claims for both perception models, each camera claim (`<id>.camera`: flow
/// measured on rendered images) right after its analytic one (and after the row that tests the
/// analytic one as written, when it was revised: that row stays right below what it replaces).
fn turtlebot(runs: &Runs) -> Vec<Claim> {
    let analytic = turtlebot_with(
        &runs.pursuit,
        &runs.camouflage,
        "",
        "Fig. STMD_exp (Turtlebots, simulated)",
        "analytic flow; sensing noise 2 cm / 0.03 rad, latency 50–150 ms",
    );
    let camera = turtlebot_with(
        &runs.pursuit_camera,
        &runs.camouflage_camera,
        ".camera",
        "Fig. STMD_exp (Turtlebots, simulated, camera)",
        "flow measured on 640-pixel lines at 20 fps by Farnebäck; camera noise σ 0.01, sensing noise 2 cm / 0.03 rad, latency 50–150 ms",
    );
    groups(analytic).into_iter().zip(groups(camera)).flat_map(|(a, c)| a.into_iter().chain(c)).collect()
}

/// `claims` cut into groups: each claim with the rows that replace it.
fn groups(claims: Vec<Claim>) -> Vec<Vec<Claim>> {
    let mut out: Vec<Vec<Claim>> = Vec::new();
    for c in claims {
        match out.last_mut() {
            Some(group) if c.replaces.is_some() => group.push(c),
            _ => out.push(vec![c]),
        }
    }
    out
}

fn turtlebot_with(pursuit: &[RunData], camouflage: &[RunData], suffix: &str, fig: &str, how: &str) -> Vec<Claim> {
    let id = |base: &str| format!("{base}{suffix}");
    let trials = |rs: &[RunData]| -> Vec<Vec<Vec<(f64, f64)>>> {
        rs.iter().map(|r| (0..r.poses.len()).map(|k| r.positions(k)).collect()).collect()
    };
    let spread_p = trial_spread(&trials(pursuit)).overall;
    let camouflage_spread = trial_spread(&trials(camouflage));
    let spread_m = camouflage_spread.overall;
    let shrink = |r: &RunData| mean_pairwise_distance(&r.final_positions()) / mean_pairwise_distance(&r.positions(0));
    let shrink_p: Vec<f64> = pursuit.iter().map(shrink).collect();
    let footprint = camouflage.first().map_or(0.2, |r| 2.0 * r.scenario.render.radius);
    let closest = |rs: &[RunData]| {
        rs.iter()
            .flat_map(|r| (0..r.poses.len()).map(|k| min_pairwise_distance(&r.positions(k))))
            .fold(f64::INFINITY, f64::min)
    };
    let (close_m, close_p) = (closest(camouflage), closest(pursuit));
    // In contact the model holds two robots exactly 2ρ apart: touching is within a micrometre.
    let touching = footprint + 1e-6;
    // Per trial, the fraction of robots that touched another at some tick.
    let collided = |r: &RunData| {
        let n = r.scenario.agents as usize;
        let mut hit = vec![false; n];
        for k in 0..r.poses.len() {
            let p = r.positions(k);
            for i in 0..p.len() {
                for j in i + 1..p.len() {
                    if (p[i].0 - p[j].0).hypot(p[i].1 - p[j].1) <= touching {
                        hit[i] = true;
                        hit[j] = true;
                    }
                }
            }
        }
        hit.iter().filter(|h| **h).count() as f64 / n.max(1) as f64
    };
    let collided_p: Vec<f64> = pursuit.iter().map(collided).collect();
    let (below_half, minority) = stats::below(&collided_p, 0.5);
    let pol = |rs: &[RunData]| rs.iter().map(final_polarisation).collect::<Vec<_>>();
    let (pols_p, pols_m) = (pol(pursuit), pol(camouflage));
    let (pol_p, pol_m) = (stats::interval(&pols_p), stats::interval(&pols_m));
    let (higher, welch) = stats::greater(&pols_m, &pols_p);
    let n = pursuit.len();
    let robot_spread_m: Vec<f64> = camouflage_spread.rms.iter().map(|r| mean(r)).collect();
    let converges = stats::below(&shrink_p, 1.0);
    let mut out = vec![
        Claim::new(
            &id("turtlebot.pursuit-converges"),
            fig,
            "With pure-pursuit STMR the agents converge towards each other.",
            "mean pairwise distance at the end < at the start: the 95 % interval of the trials' mean final / initial ratio below 1",
            format!(
                "final / initial mean pairwise distance over {n} trials: mean {:.2} (K = {}: the paper's robots' gain is \"chosen arbitrarily\"; see where the claims hold)",
                converges.1,
                pursuit.first().map_or(f64::NAN, |r| r.scenario.controller.gain())
            ),
            &[("distance_ratio", converges.1.mean), ("distance_ratio_lo", converges.1.lo), ("distance_ratio_hi", converges.1.hi)],
            false,
        )
        .tested(converges.0),
        Claim::new(
            &id("turtlebot.camouflage-no-collision"),
            fig,
            "With motion-camouflage STMR the agents do not converge on one point or collide.",
            "no two robots touch in any camouflage trial: closest approach > the 2ρ = 0.2 m footprint (robots start ≥ 0.5 m apart and cannot overlap; touching is 2ρ)",
            format!(
                "closest approach: camouflage {close_m:.3} m, pursuit {close_p:.3} m (K_mc = {}, chosen arbitrarily in the paper; see where the claims hold)",
                camouflage.first().map_or(f64::NAN, |r| r.scenario.controller.gain())
            ),
            &[("closest_camouflage", close_m), ("closest_pursuit", close_p)],
            close_m > touching,
        ),
        Claim::new(
            &id("turtlebot.pursuit-minority-collide"),
            fig,
            "Under pure pursuit, collision occurs for a minority of agents.",
            "fraction of robots that touch another at some tick, over the pursuit trials: some robot touches in some trial, and the 95 % interval of the mean fraction is below ½",
            format!("fraction of the robots that touched another: {minority:.2} (mean over {n} trials, 95 % interval)"),
            &[("collided_fraction", minority.mean), ("collided_fraction_hi", minority.hi)],
            false,
        )
        .tested(if collided_p.iter().any(|f| *f > 0.0) { below_half } else { stats::Outcome::Fails }),
    ];
    let worst_robot = robot_spread_m.iter().copied().fold(0.0, f64::max);
    let pursuit_spread = trial_spread(&trials(pursuit));
    let (less, spread_test) = stats::greater(&pursuit_spread.per_trial, &camouflage_spread.per_trial);
    let (ci_m, ci_p) = (stats::interval(&camouflage_spread.per_trial), stats::interval(&pursuit_spread.per_trial));
    out.extend(
        Claim::new(
            &id("turtlebot.camouflage-less-variance"),
            fig,
            "Camouflage trials consistently show lower variance of the trajectories than pursuit trials.",
            "each trial's mean distance from its case's mean trajectory: camouflage < pursuit (Welch, one-sided, 5 %)",
            format!(
                "camouflage {ci_m:.3} m vs pursuit {ci_p:.3} m (means, 95 % intervals; RMS over trials {spread_m:.3} vs {spread_p:.3} m); t = {:.2}, df = {:.1}, p = {:.3} ({n} trials each, {how})",
                spread_test.t, spread_test.df, spread_test.p_greater
            ),
            &[("spread_camouflage", spread_m), ("spread_pursuit", spread_p), ("p", spread_test.p_greater)],
            false,
        )
        .tested(less)
        .revised(
            "the sentence says the camouflage trials \"consistently demonstrate low variance\" and compares them with nothing",
            Claim::new(
                "",
                "",
                "",
                "every robot's RMS deviation of its camouflage trials from their mean trajectory, averaged over time, < the 2ρ = 0.2 m footprint",
                format!("per robot: {} m (largest {worst_robot:.3} m)", fmt_list(&robot_spread_m, 3)),
                &[("largest_robot_spread", worst_robot)],
                !robot_spread_m.is_empty() && worst_robot < footprint,
            ),
        ),
    );
    out.push(
        Claim::new(
            &id("turtlebot.camouflage-polarisation"),
            fig,
            "The camouflage group motion shows higher polarisation than pursuit.",
            "mean final polarisation over the trials: camouflage > pursuit (Welch, one-sided, 5 %)",
            format!(
                "camouflage {pol_m:.3} vs pursuit {pol_p:.3} (means, 95 % intervals); t = {:.2}, df = {:.1}, p = {:.3}",
                welch.t, welch.df, welch.p_greater
            ),
            &[("polarisation_camouflage", pol_m.mean), ("polarisation_pursuit", pol_p.mean), ("p", welch.p_greater)],
            false,
        )
        .tested(higher),
    );
    out
}
