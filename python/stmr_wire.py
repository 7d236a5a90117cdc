"""The STMR swarm's wire protocol in pure Python: join a running swarm as one agent.

A Python agent receives the world's pose frames, decides a velocity command per frame and
publishes it, exactly as `stmr-agent` does, so a new steering law can be tried without Rust:

    import zenoh, stmr_wire

    def law(me, frame):            # me: this agent's Pose; frame: the PoseFrame of the tick
        return stmr_wire.Decision(v=me.v, omega=0.1)

    stmr_wire.run_agent(session, swarm="default", agent=2, law=law)

The encoding is the Rust codec's (`proto/src/codec.rs`): one protocol-version byte, then
bincode 2 with its standard configuration (little-endian, variable-length integers). Keys are
`stmr/<swarm>/…` (the key table, `proto/src/keys.rs`; docs/python.md). The test `tests/tests/python_agent.rs` checks every
message both ways against the Rust codec and runs a swarm with one Python agent.
"""

from __future__ import annotations

import math
import struct
import threading
from dataclasses import dataclass, field
from typing import Callable, List, Optional

#: The protocol version this module speaks (the Rust codec's `PROTOCOL_VERSION`).
PROTOCOL_VERSION = 9

#: Clock modes, in the Rust enum's order.
CLOCK_MODES = ("lockstep", "realtime", "relay")


class WireError(ValueError):
    """A payload this module cannot decode (another version, truncated, trailing bytes)."""


# --- bincode 2, standard configuration ------------------------------------------------------


class _Writer:
    def __init__(self) -> None:
        self.out = bytearray([PROTOCOL_VERSION])

    def uint(self, v: int) -> None:
        if v < 0:
            raise WireError(f"negative unsigned {v}")
        if v < 251:
            self.out.append(v)
        elif v < 1 << 16:
            self.out.append(251)
            self.out += struct.pack("<H", v)
        elif v < 1 << 32:
            self.out.append(252)
            self.out += struct.pack("<I", v)
        else:
            self.out.append(253)
            self.out += struct.pack("<Q", v)

    def f64(self, v: float) -> None:
        if not math.isfinite(v):
            raise WireError(f"non-finite number {v}")
        self.out += struct.pack("<d", v)

    def boolean(self, v: bool) -> None:
        self.out.append(1 if v else 0)

    def option(self, v, write) -> None:
        if v is None:
            self.out.append(0)
        else:
            self.out.append(1)
            write(v)


class _Reader:
    def __init__(self, data: bytes) -> None:
        if not data:
            raise WireError("empty payload")
        if data[0] != PROTOCOL_VERSION:
            raise WireError(f"protocol version {data[0]}, expected {PROTOCOL_VERSION}")
        self.data = memoryview(data)
        self.at = 1

    def _take(self, n: int) -> memoryview:
        if self.at + n > len(self.data):
            raise WireError("truncated payload")
        part = self.data[self.at:self.at + n]
        self.at += n
        return part

    def uint(self) -> int:
        first = self._take(1)[0]
        if first < 251:
            return first
        size = {251: 2, 252: 4, 253: 8}.get(first)
        if size is None:
            raise WireError(f"bad integer marker {first}")
        return int.from_bytes(self._take(size), "little")

    def f64(self) -> float:
        v = struct.unpack("<d", self._take(8))[0]
        if not math.isfinite(v):
            raise WireError("non-finite number")
        return v

    def boolean(self) -> bool:
        b = self._take(1)[0]
        if b > 1:
            raise WireError(f"bad bool {b}")
        return b == 1

    def option(self, read):
        tag = self._take(1)[0]
        if tag == 0:
            return None
        if tag == 1:
            return read()
        raise WireError(f"bad option tag {tag}")

    def end(self) -> None:
        if self.at != len(self.data):
            raise WireError(f"{len(self.data) - self.at} trailing bytes")


# --- messages -------------------------------------------------------------------------------


@dataclass
class Pose:
    """One agent's raw pose in the arena frame: m, rad (CCW from +x), m/s, rad/s."""

    agent: int
    tick: int
    stamp: float
    x: float
    y: float
    theta: float
    v: float
    omega: float


@dataclass
class PoseFrame:
    tick: int
    stamp: float
    poses: List[Pose]

    def get(self, agent: int) -> Optional[Pose]:
        return next((p for p in self.poses if p.agent == agent), None)


@dataclass
class FrameMsg:
    """What the world publishes on `frame` each tick."""

    run: int
    frame: PoseFrame


@dataclass
class VelocityCommand:
    agent: int
    tick: int
    v: float
    omega: float


@dataclass
class AttentionEdge:
    """The reporting agent attended to `neighbour`: coupling `weight`, and `feedback`, the
    magnitude of the term taken from it (both ≥ 0)."""

    neighbour: int
    weight: float
    feedback: float


@dataclass
class StmdReport:
    peak_flow: float
    bearing: float
    candidate: Optional[int]
    target: Optional[int]
    switched: bool
    tokens: float


@dataclass
class AttentionReport:
    agent: int
    tick: int
    edges: List[AttentionEdge] = field(default_factory=list)
    stmd: Optional[StmdReport] = None


@dataclass
class CmdMsg:
    """What an agent publishes on `cmd/<id>` for each frame it decided on."""

    run: int
    command: VelocityCommand
    attention: Optional[AttentionReport]


@dataclass
class ClockTick:
    run: int
    tick: int
    stamp: float
    dt: float
    mode: str
    ticks: Optional[int]
    finished: bool


def _read_pose(r: _Reader) -> Pose:
    return Pose(r.uint(), r.uint(), r.f64(), r.f64(), r.f64(), r.f64(), r.f64(), r.f64())


def _write_pose(w: _Writer, p: Pose) -> None:
    w.uint(p.agent)
    w.uint(p.tick)
    for v in (p.stamp, p.x, p.y, p.theta, p.v, p.omega):
        w.f64(v)


def decode_frame(data: bytes) -> FrameMsg:
    r = _Reader(data)
    run, tick, stamp = r.uint(), r.uint(), r.f64()
    poses = [_read_pose(r) for _ in range(r.uint())]
    r.end()
    return FrameMsg(run, PoseFrame(tick, stamp, poses))


def encode_frame(m: FrameMsg) -> bytes:
    w = _Writer()
    w.uint(m.run)
    w.uint(m.frame.tick)
    w.f64(m.frame.stamp)
    w.uint(len(m.frame.poses))
    for p in m.frame.poses:
        _write_pose(w, p)
    return bytes(w.out)


def _write_report(w: _Writer, a: AttentionReport) -> None:
    w.uint(a.agent)
    w.uint(a.tick)
    w.uint(len(a.edges))
    for e in a.edges:
        w.uint(e.neighbour)
        w.f64(e.weight)
        w.f64(e.feedback)

    def stmd(s: StmdReport) -> None:
        w.f64(s.peak_flow)
        w.f64(s.bearing)
        w.option(s.candidate, w.uint)
        w.option(s.target, w.uint)
        w.boolean(s.switched)
        w.f64(s.tokens)

    w.option(a.stmd, stmd)


def _read_report(r: _Reader) -> AttentionReport:
    agent, tick = r.uint(), r.uint()
    edges = [AttentionEdge(r.uint(), r.f64(), r.f64()) for _ in range(r.uint())]
    stmd = r.option(lambda: StmdReport(r.f64(), r.f64(), r.option(r.uint), r.option(r.uint), r.boolean(), r.f64()))
    return AttentionReport(agent, tick, edges, stmd)


def encode_cmd(m: CmdMsg) -> bytes:
    c = m.command
    if m.attention is not None and (m.attention.agent, m.attention.tick) != (c.agent, c.tick):
        raise WireError("the attention report names another agent or tick than its command")
    w = _Writer()
    w.uint(m.run)
    w.uint(c.agent)
    w.uint(c.tick)
    w.f64(c.v)
    w.f64(c.omega)
    w.option(m.attention, lambda a: _write_report(w, a))
    return bytes(w.out)


def decode_cmd(data: bytes) -> CmdMsg:
    r = _Reader(data)
    run = r.uint()
    command = VelocityCommand(r.uint(), r.uint(), r.f64(), r.f64())
    attention = r.option(lambda: _read_report(r))
    r.end()
    return CmdMsg(run, command, attention)


def decode_clock(data: bytes) -> ClockTick:
    r = _Reader(data)
    run, tick, stamp, dt = r.uint(), r.uint(), r.f64(), r.f64()
    mode = r.uint()
    if mode >= len(CLOCK_MODES):
        raise WireError(f"bad clock mode {mode}")
    ticks = r.option(r.uint)
    finished = r.boolean()
    r.end()
    return ClockTick(run, tick, stamp, dt, CLOCK_MODES[mode], ticks, finished)


# --- keys and the agent loop ----------------------------------------------------------------


def keys(swarm: str, agent: int) -> dict:
    """The keys an agent uses in `swarm` (`proto/src/keys.rs`)."""
    base = f"stmr/{swarm}"
    return {
        "frame": f"{base}/frame",
        "near": f"{base}/near/{agent}",
        "cmd": f"{base}/cmd/{agent}",
        "clock": f"{base}/clock",
        "alive": f"{base}/alive/agent/{agent}",
    }


@dataclass
class Decision:
    """A law's answer for one frame: the command, and the neighbour it attended to (if any)."""

    v: float
    omega: float
    target: Optional[int] = None


Law = Callable[[Pose, PoseFrame], Decision]


def decide(run: int, agent: int, frame: PoseFrame, law: Law) -> Optional[CmdMsg]:
    """The command message of `agent` for `frame` (None when the frame has no pose of it)."""
    me = frame.get(agent)
    if me is None:
        return None
    d = law(me, frame)
    edges = [] if d.target is None else [AttentionEdge(d.target, 1.0, abs(d.omega))]
    report = AttentionReport(agent, frame.tick, edges, None)
    return CmdMsg(run, VelocityCommand(agent, frame.tick, d.v, d.omega), report)


def run_agent(session, swarm: str, agent: int, law: Law, exit_when_done: bool = True, near: bool = False) -> int:
    """Be agent `agent` of `swarm` on an open zenoh `session`: announce it (the world waits for
    every agent before tick 0), answer every frame with `law`'s command, and return the number
    of frames answered when the world says its run is finished (with `exit_when_done`).

    `near`: take this agent's near frames (`near/<id>`) instead of the whole frame, as the Rust
    agent does when the scenario sends them (a `sensing.range` with perfect perception, unless
    `sensing.frames = "full"`)."""
    k = keys(swarm, agent)
    done = threading.Event()
    answered = [0]
    seen = set()
    lock = threading.Lock()
    publisher = session.declare_publisher(k["cmd"])

    def on_frame(sample) -> None:
        try:
            m = decode_frame(bytes(sample.payload.to_bytes()))
        except WireError:
            return  # the Rust agent counts these; a foreign payload is not ours to answer
        with lock:
            # Lockstep may send a tick's frame again: the same answer again.
            cmd = decide(m.run, agent, m.frame, law)
            if cmd is None:
                return
            publisher.put(encode_cmd(cmd))
            if (m.run, m.frame.tick) not in seen:
                seen.add((m.run, m.frame.tick))
                answered[0] += 1

    def on_clock(sample) -> None:
        try:
            c = decode_clock(bytes(sample.payload.to_bytes()))
        except WireError:
            return
        if c.finished and exit_when_done:
            done.set()

    frames = session.declare_subscriber(k["near" if near else "frame"], on_frame)
    clock = session.declare_subscriber(k["clock"], on_clock)
    token = session.liveliness().declare_token(k["alive"])
    done.wait()
    token.undeclare()
    frames.undeclare()
    clock.undeclare()
    publisher.undeclare()
    return answered[0]
