//! Lockstep: publish tick k, wait for every expected agent (or the deadline), record tick k and,
//! unless it is the last, integrate to k + 1. Deterministic: the same code as `stmr sim` decides
//! and integrates, and the world waits for every decision.

use std::collections::{BTreeMap, BTreeSet};
use std::future::Future;
use std::pin::Pin;
use std::time::Duration;

use stmr_proto::{AgentId, AttentionReport, VelocityCommand};

use super::conflicts::{Commands, Seen};
use super::inbound::{Inbound, dropped};
use super::presence::Presence;
use super::{Ctx, Ending, RunError, sim, unwanted};
use crate::World;

/// How many ticks back a command is still compared with the one used.
const COMMANDS_KEPT: u64 = 8;

/// How long a lockstep tick waits for a command before the frame goes out again (a message
/// lost on the way, e.g. to a router's per-link rate limit): at least this, and four times the
/// last wait that needed no resend, at most a quarter of the deadline; doubling each time.
const RESEND_AFTER: Duration = Duration::from_millis(200);

/// Whether agent `a` needs nothing more for this tick: it has sent its command (with its
/// report), or it (re)joined after the frame went out.
fn answered(late: &BTreeSet<AgentId>, cmds: &BTreeMap<AgentId, VelocityCommand>, a: AgentId) -> bool {
    late.contains(&a) || cmds.contains_key(&a)
}

pub(super) async fn run<S: Future<Output = ()>>(
    ctx: Ctx<'_>,
    deadline_span: Duration,
    ready_by: tokio::time::Instant,
    wait_monitor: bool,
    shutdown: &mut Pin<&mut S>,
) -> Result<Ending, RunError> {
    let Ctx { scenario, outputs, rx, recorder, events, drops } = ctx;
    let mut presence = Presence::default();
    if !sim::assemble(scenario, rx, events, &mut presence, ready_by, wait_monitor, shutdown).await? {
        return Ok(Ending { tick: 0, stamp: 0.0, interrupted: true, latency: None, error: None });
    }
    let mut world = World::new(scenario, scenario.seed);
    let ticks = scenario.ticks();
    let deadline_ms = deadline_span.as_millis();
    // A late copy of a tick already integrated is still told from a conflicting one.
    let mut seen = Commands::new(COMMANDS_KEPT);
    let mut clean_wait = Duration::ZERO;
    loop {
        let k = world.frame().tick;
        let stamp = world.frame().stamp;
        let ended = |error: RunError| Ending { tick: k, stamp, interrupted: false, latency: None, error: Some(error) };
        if let Err(e) = outputs.publish(world.frame()).await {
            return Ok(ended(e));
        }
        seen.advance(k);
        let started = tokio::time::Instant::now();
        let deadline = started + deadline_span;
        let mut resend_in = RESEND_AFTER.max(clean_wait * 4).min(deadline_span / 4);
        let mut resent = false;
        let mut resend_at = started + resend_in;
        let mut cmds: BTreeMap<AgentId, VelocityCommand> = BTreeMap::new();
        let mut reports: BTreeMap<AgentId, AttentionReport> = BTreeMap::new();
        // Agents that (re)appear during tick k missed its frame: they are waited for from k + 1.
        let mut late = BTreeSet::new();
        // Kept as commands come in, counted again when presence changes: counting on every
        // message cost O(N²) a tick (5 % of a 1,000-agent swarm's CPU).
        let waiting_now = |presence: &Presence, late: &BTreeSet<AgentId>, cmds: &BTreeMap<AgentId, VelocityCommand>| {
            presence.expected().into_iter().filter(|a| !answered(late, cmds, *a)).count()
        };
        let mut waiting = waiting_now(&presence, &late, &cmds);
        loop {
            if waiting == 0 {
                break;
            }
            let msg = tokio::select! {
                () = &mut *shutdown => return Ok(Ending { tick: k, stamp, interrupted: true, latency: None, error: None }),
                m = tokio::time::timeout_at(deadline.min(resend_at), rx.recv()) => m,
            };
            match msg {
                Err(_) if tokio::time::Instant::now() >= deadline => break,
                Err(_) => {
                    let missing: Vec<AgentId> =
                        presence.expected().into_iter().filter(|a| !answered(&late, &cmds, *a)).collect();
                    let detail =
                        format!("tick {k}: {} command(s) not in after {} ms", missing.len(), resend_in.as_millis());
                    dropped(drops, "frame", "resent", &detail);
                    if let Err(e) = outputs.resend(world.frame(), &missing).await {
                        return Ok(ended(e));
                    }
                    resent = true;
                    resend_in *= 2;
                    resend_at = tokio::time::Instant::now() + resend_in;
                }
                Ok(None) => return Ok(ended(RunError::ChannelClosed)),
                // Beyond the limits every agent saturates to: no agent's, refused (not saturated),
                // whatever its tick; it claims no slot.
                Ok(Some(Inbound::Cmd { cmd, .. })) if !scenario.limits.within(cmd.v, cmd.omega) => {
                    let detail = format!("agent {} tick {}: v {} ω {}", cmd.agent, cmd.tick, cmd.v, cmd.omega);
                    dropped(drops, "cmd", "out-of-limits", &detail);
                }
                Ok(Some(Inbound::Cmd { cmd, attention, bytes, .. })) if cmd.tick == k => {
                    match seen.check(cmd.agent, k, &bytes) {
                        Seen::First => {}
                        Seen::Again => continue,
                        Seen::Conflict => {
                            events.command_conflict(drops, k, cmd.agent, k);
                            continue;
                        }
                    }
                    if presence.is_expected(cmd.agent) && !answered(&late, &cmds, cmd.agent) {
                        waiting -= 1;
                    }
                    // A lost agent answering again is expected again, and has answered.
                    if presence.lost.remove(&cmd.agent) && presence.alive.contains(&cmd.agent) {
                        events.push(k, cmd.agent, "rejoined", "answered again");
                    }
                    cmds.insert(cmd.agent, cmd);
                    if let Some(a) = attention {
                        reports.insert(a.agent, a);
                    }
                }
                // A late copy of an earlier tick's command that differs from the one used.
                Ok(Some(Inbound::Cmd { cmd, bytes, .. }))
                    if cmd.tick < k
                        && seen.covers(cmd.tick, k)
                        && seen.check(cmd.agent, cmd.tick, &bytes) == Seen::Conflict =>
                {
                    events.command_conflict(drops, k, cmd.agent, cmd.tick);
                }
                // Before this tick's frame went out (late, or forged), or after the next one
                // (forged: an agent's parting stop says k + 1): counted, and nothing else.
                Ok(Some(Inbound::Cmd { cmd, .. })) if cmd.tick != k + 1 => {
                    dropped(
                        drops,
                        "cmd",
                        unwanted(cmd.tick, k),
                        &format!("agent {} tick {} at tick {k}", cmd.agent, cmd.tick),
                    );
                }
                // A parting stop, or odometry (no robots here).
                Ok(Some(Inbound::Cmd { .. } | Inbound::Odometry { .. })) => {}
                Ok(Some(Inbound::Agent { agent, up })) => {
                    let was = presence.alive.contains(&agent);
                    presence.alive_changed(events, k, agent, up);
                    if up && !was {
                        late.insert(agent);
                    }
                    waiting = waiting_now(&presence, &late, &cmds);
                }
                Ok(Some(Inbound::Monitor { .. })) => {}
                Ok(Some(Inbound::ForgedFrame { tick })) => events.forged_frame(drops, k, tick),
            }
        }
        if !resent {
            clean_wait = started.elapsed();
        }
        for a in presence.expected() {
            if !answered(&late, &cmds, a) {
                presence.lost.insert(a);
                events.push(k, a, "lost", format!("no command for tick {k} within {deadline_ms} ms; stopped"));
            }
        }
        let reports: Vec<AttentionReport> = reports.into_values().collect();
        let applied: Vec<VelocityCommand> = cmds.values().copied().collect();
        let recorded = recorder.record(world.frame(), world.time_of(k), &applied, &reports);
        if let Err(e) = recorded.and_then(|_| events.flush(recorder)) {
            return Ok(ended(e.into()));
        }
        if k >= ticks {
            return Ok(Ending { tick: k, stamp, interrupted: false, latency: None, error: None });
        }
        world.step(|id| cmds.get(&id).copied());
    }
}
