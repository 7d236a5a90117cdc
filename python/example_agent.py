"""An STMR swarm agent written in Python: it steers towards the centroid of the others.

    python3 python/example_agent.py --connect tcp/127.0.0.1:7447 --id 2 [--swarm default] [--gain 0.5]

Start the world and the other agents as docs/running.md ("Running the parts by hand") shows,
with this one in place of `stmr-agent --id 2`. It needs the `eclipse-zenoh` package
(`pip install eclipse-zenoh==1.10.2`) and `stmr_wire.py` next to it.
"""

import argparse
import json
import math

import zenoh

import stmr_wire

OMEGA_MAX = 2.84  # rad/s, the Turtlebot's (the scenario's `limits.omega_max`)


def towards_centroid(gain: float):
    """ω = K·wrap(bearing of the others' centroid − θ), at the agent's own speed."""

    def law(me: stmr_wire.Pose, frame: stmr_wire.PoseFrame) -> stmr_wire.Decision:
        others = [p for p in frame.poses if p.agent != me.agent]
        if not others:
            return stmr_wire.Decision(v=me.v, omega=0.0)
        cx = sum(p.x for p in others) / len(others)
        cy = sum(p.y for p in others) / len(others)
        error = math.atan2(cy - me.y, cx - me.x) - me.theta
        error = math.atan2(math.sin(error), math.cos(error))
        omega = max(-OMEGA_MAX, min(OMEGA_MAX, gain * error))
        return stmr_wire.Decision(v=me.v, omega=omega)

    return law


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", required=True)
    ap.add_argument("--swarm", default="default")
    ap.add_argument("--id", type=int, required=True)
    ap.add_argument("--gain", type=float, default=0.5)
    a = ap.parse_args()
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([a.connect]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    with zenoh.open(conf) as session:
        n = stmr_wire.run_agent(session, a.swarm, a.id, towards_centroid(a.gain))
    print(json.dumps({"agent": a.id, "frames_answered": n}))


if __name__ == "__main__":
    main()
