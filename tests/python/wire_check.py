"""The Python wire module against the Rust codec, driven by tests/tests/python_agent.rs.

    wire_check.py decode-frame HEX   -> the frame as JSON
    wire_check.py decode-clock HEX   -> the clock tick as JSON
    wire_check.py encode-cmd JSON    -> the command message as HEX
    wire_check.py recode-cmd HEX     -> decoded and encoded again, as HEX
"""

import dataclasses
import json
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "python"))
import stmr_wire as w  # noqa: E402


def cmd_from(d: dict) -> w.CmdMsg:
    a = d["attention"]
    report = None
    if a is not None:
        stmd = a["stmd"]
        report = w.AttentionReport(
            a["agent"], a["tick"], [w.AttentionEdge(**e) for e in a["edges"]], None if stmd is None else w.StmdReport(**stmd)
        )
    return w.CmdMsg(d["run"], w.VelocityCommand(**d["command"]), report)


def main() -> None:
    what, arg = sys.argv[1], sys.argv[2]
    if what == "decode-frame":
        print(json.dumps(dataclasses.asdict(w.decode_frame(bytes.fromhex(arg)))))
    elif what == "decode-clock":
        print(json.dumps(dataclasses.asdict(w.decode_clock(bytes.fromhex(arg)))))
    elif what == "encode-cmd":
        print(w.encode_cmd(cmd_from(json.loads(arg))).hex())
    elif what == "recode-cmd":
        print(w.encode_cmd(w.decode_cmd(bytes.fromhex(arg))).hex())
    else:
        raise SystemExit(f"unknown {what}")


if __name__ == "__main__":
    main()
