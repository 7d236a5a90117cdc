//! The sentence of the paper each claim comes from, quoted (LaTeX markup turned into text), with
//! where it stands. A claim whose criterion reads more into its sentence than it says has a
//! second, as-written criterion next to it (`<id>.as-written`), which quotes the same sentence;
//! so does a connectivity claim's twin tested with the graphs under the feedback weighting
//! (`<id>.feedback`), and a Turtlebot claim's twin tested on the camera trials (`<id>.camera`).

/// (claim id, section, quote), in the order of the claims.
pub const SOURCES: &[(&str, &str, &str)] = &[
    (
        "stability.bi-agent",
        "Methods and Approach — Bi-agent stability",
        "Assume only one input to the system and let K_b = 0, making the motion of point B a straight line. Then, linearizing the above system about the origin gives [Eq. 14]. From the characteristic equation of this system, it can easily be seen that the origin is exponentially stable for K_a > 0.",
    ),
    (
        "sim1.directional-consensus",
        "Results — Simulation results",
        "Fig. sim1b shows all the agents' orientations θᵢ over the simulation period. The agents show general directional consensus and bounded θᵢ for each of the different initial conditions.",
    ),
    (
        "sim1.bounded-headings",
        "Results — Simulation results",
        "Fig. sim1b shows all the agents' orientations θᵢ over the simulation period. The agents show general directional consensus and bounded θᵢ for each of the different initial conditions.",
    ),
    (
        "sim1.bounded-states",
        "Discussion",
        "The agents' states are bounded over time (Fig. sim1a, sim1b) and group motion is achieved.",
    ),
    (
        "sim1.dwell-bound",
        "Methods and Approach — Simulation Study",
        "Target switching for each agent is allowed only if the average dwell time bound is satisfied.",
    ),
    (
        "sim1c.switching-rate",
        "Discussion",
        "The simulation results of the multi-agent system verifies that the addition of average dwell time bounds on the switching system ensures stability in terms of bounded states and prevents high frequency switching between the subsystems. Trajectories without the average-dwell time bound (Fig. sim1c) suggest very high frequency switching can lead to factions splitting from the group.",
    ),
    (
        "sim1c.directional-consensus",
        "Results — Simulation results",
        "The agents still show general directional consensus over time, but one observes fragmentation into smaller groups of agents in some cases (Fig. sim1c, top right).",
    ),
    (
        "sim1c.fragmentation",
        "Discussion of Assumptions and Implications",
        "Similar behavior can be seen without the constraint (Fig. sim1c) but the agents are then more prone to splitting into multiple groups.",
    ),
    (
        "sim1.factions-rejoin",
        "Discussion",
        "Low connectivity could sometimes lead to factions splitting off, but results suggest that these factions often rejoin, given the average dwell time bounds are enforced (Fig. sim1a, bottom left, bottom right).",
    ),
    (
        "sim1.dwell-trade-off",
        "Discussion",
        "Parameters such as ε and μ(k) can be used to tune the average dwell time bound to allow higher switching frequency at the cost of the trajectories converging to a bigger compact set of solutions.",
    ),
    (
        "discussion.scalable",
        "Discussion",
        "Tracking only one neighboring agent allows the system to be easily scalable to large groups of agents without the need for increased sensory capabilities or communication bandwidth.",
    ),
    (
        "simexp2.switch-above-minimum",
        "Results — Simulation results",
        "It is clear that switching between ‘tracked’ agents occurs only when the average dwell time for that agent is above the minimum specified.",
    ),
    (
        "comp_a.ma-wfi-reaches-zero",
        "Results — Comparison study results",
        "Fig. comp_a shows the output of the first case where only one agent is controlled among an established swarm motion. MA-WFI agent reaches an equilibrium condition of θ* = 0 from its initial orientation offset, as predicted.",
    ),
    (
        "comp_a.vicsek-faster",
        "Results — Comparison study results",
        "The Vicsek agent also reaches equilibrium, using the average orientation of its neighbors as feedback, with a response time faster than MA-WFI.",
    ),
    (
        "comp_a.stmr-rejoins",
        "Results — Comparison study results",
        "The STMR agent initially continues in its initial orientation, before returning towards the other agents. It does not reach θ* = 0 during the simulation but shows it can successfully participate in an established group formation.",
    ),
    (
        "comp_a.cucker-smale-inert",
        "Results — Comparison study results",
        "The C-S model does not participate in the motion; given how it is meant to velocity-match all agents, the model may be less applicable when only one agent is being controlled.",
    ),
    (
        "compare.stmr-cohesion",
        "Results — Comparison study results",
        "Fig. compare shows the trajectory of agents for the second case where all agents are being controlled by the different swarm models. STMR agents show cohesion and group motion, as expected.",
    ),
    (
        "compare.ma-wfi-no-convergence",
        "Results — Comparison study results",
        "MA-WFI (Fig. compare, top) was designed for a single feedback-controlled agent, and does not show convergence when all agents are feedback-controlled.",
    ),
    (
        "compare.vicsek-average-orientation",
        "Results — Comparison study results",
        "Vicsek agents (Fig. compare, middle) converge to the average orientation of the group, whereas the C-S agents (Fig. compare, bottom) converge to an equilibrium velocity.",
    ),
    (
        "compare.cucker-smale-equilibrium",
        "Results — Comparison study results",
        "Vicsek agents (Fig. compare, middle) converge to the average orientation of the group, whereas the C-S agents (Fig. compare, bottom) converge to an equilibrium velocity.",
    ),
    (
        "connectivity.stmr-lambda2-zero",
        "Results — Comparison study results",
        "At each instant in Fig. conn_comp_a, STMR has the lowest connectivity (zero connectivity) since each agent is only connected to one other agent, whereas the other systems are either fully connected (C-S and MA-WFI) or a subset of agents are fully connected (Vicsek).",
    ),
    (
        "connectivity.others-connected",
        "Results — Comparison study results",
        "At each instant in Fig. conn_comp_a, STMR has the lowest connectivity (zero connectivity) since each agent is only connected to one other agent, whereas the other systems are either fully connected (C-S and MA-WFI) or a subset of agents are fully connected (Vicsek).",
    ),
    (
        "connectivity.stmr-lowest",
        "Results — Comparison study results",
        "At each instant in Fig. conn_comp_a, STMR has the lowest connectivity (zero connectivity) since each agent is only connected to one other agent, whereas the other systems are either fully connected (C-S and MA-WFI) or a subset of agents are fully connected (Vicsek).",
    ),
    (
        "connectivity.conventional-fades",
        "Discussion",
        "Since the information shared in conventional approaches is to provide convergence, the connectivity is much higher at the start of the simulation and decreases over time as agents converge to an alignment consensus (Fig. conn_comp_a).",
    ),
    (
        "connectivity.stmr-union-rises",
        "Discussion",
        "Instead of having very high connectivity at the start of the simulation to prioritize convergence, STMR spreads the attentional workload over time to reach bounded trajectories instead, and shows consensus over group directionality (Fig. conn_comp_b).",
    ),
    (
        "connectivity.attentional-work",
        "Results — Comparison study results",
        "The STMR approach achieves similar attentional work as the other approaches with very low instantaneous connectivity.",
    ),
    (
        "connectivity.attentional-work-equality",
        "Discussion of Assumptions and Implications",
        "Different gains might affect the time it takes for attentional work to reach equality for STMR and the other multi-agent systems, but does not necessarily affect the existence of such a finite time.",
    ),
    (
        "connectivity2.vicsek-cs-converge",
        "Results — Comparison study results",
        "The Vicsek and C-S agents reach convergence to an arbitrary general swarm heading, resulting in swarm polarisation reaching 1 and orientation variance reaching close to 0.",
    ),
    (
        "connectivity2.ma-wfi-no-convergence",
        "Results — Comparison study results",
        "The MA-WFI agents show low polarisation and high orientation variance over time, indicating they do not reach convergence, which may result from all agents being controlled.",
    ),
    (
        "connectivity2.stmr-milling",
        "Results — Comparison study results",
        "The STMR agents' swarm polarisation values are continuously variable due to their ‘milling about’ motions, and have a gradually decreasing heading variance, which indicates the agents' convergence towards a time-varying average swarm heading (bulk convection) with bounded individual orientation.",
    ),
    (
        "connectivity2.stmr-lower-polarisation",
        "Discussion",
        "However, the lower group polarisation levels observed in STMR agent trajectories relative to C-S and Vicsek simulations (Fig. connectivity_compare2, top left) are consistent with insect swarms (e.g., honeybees, dragonflies) that have less obviously structured coordination.",
    ),
    (
        "turtlebot.pursuit-converges",
        "Results — Experimental results",
        "The agents converge towards each other for pure pursuit STMR feedback in Fig. STMD_exp (top).",
    ),
    (
        "turtlebot.pursuit-minority-collide",
        "Results — Experimental results",
        "Collision occurs for a minority of agents since no collision avoidance algorithm is being implemented.",
    ),
    (
        "turtlebot.camouflage-no-collision",
        "Results — Experimental results",
        "For the case of using motion camouflage STMR feedback, results shown in Fig. STMD_exp (bottom), the agents do not converge on the same point or collide, and consistently demonstrate low variance in their trajectories across the 15 trials.",
    ),
    (
        "turtlebot.camouflage-less-variance",
        "Results — Experimental results",
        "For the case of using motion camouflage STMR feedback, results shown in Fig. STMD_exp (bottom), the agents do not converge on the same point or collide, and consistently demonstrate low variance in their trajectories across the 15 trials.",
    ),
    (
        "turtlebot.camouflage-polarisation",
        "Results — Experimental results",
        "The agents' group motion demonstrates higher polarisation and more consistent spatial separation.",
    ),
];

/// The source of claim `id` (an as-written criterion's is its revised claim's): (section, quote).
#[must_use]
pub fn source(id: &str) -> Option<(&'static str, &'static str)> {
    let base = id.strip_suffix(".as-written").unwrap_or(id);
    // A connectivity claim tested with the graphs under the feedback weighting.
    let base = base.strip_suffix(".feedback").unwrap_or(base);
    // A Turtlebot claim tested on the trials with camera perception.
    let base = base.strip_suffix(".camera").unwrap_or(base);
    // A sim1 claim tested with the flow of Eq. 2 as printed.
    let base = base.strip_suffix(".printed").unwrap_or(base);
    SOURCES.iter().find(|(i, _, _)| *i == base).map(|(_, s, q)| (*s, *q))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_claim_has_one_plain_text_source() {
        for (k, (id, section, quote)) in SOURCES.iter().enumerate() {
            assert!(SOURCES[..k].iter().all(|(other, _, _)| other != id), "{id} twice");
            assert!(!section.is_empty() && quote.len() > 20, "{id}");
            // LaTeX turned into text: no commands, math or ties left.
            assert!(!quote.contains(['\\', '$', '~', '{', '}']), "{id}: {quote}");
            assert_eq!(source(&format!("{id}.as-written")), Some((*section, *quote)));
            assert_eq!(source(&format!("{id}.feedback.as-written")), Some((*section, *quote)));
            assert_eq!(source(&format!("{id}.camera.as-written")), Some((*section, *quote)));
            assert_eq!(source(&format!("{id}.printed.as-written")), Some((*section, *quote)));
        }
        assert_eq!(SOURCES.len(), 36);
        assert_eq!(source("no.such-claim"), None);
    }
}
