"""Ask a running STMR monitor for its report over Zenoh, as any Python client would.

Usage: python3 query_report.py ENDPOINT [SWARM]. Prints the JSON answer of
`stmr/<swarm>/monitor/report` and exits 0, or exits 1 when nothing answers within ~20 s.
"""

import json
import sys
import time

import zenoh


def main() -> int:
    endpoint = sys.argv[1]
    swarm = sys.argv[2] if len(sys.argv) > 2 else "default"
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    with zenoh.open(conf) as session:
        deadline = time.time() + 20.0
        while time.time() < deadline:
            for reply in session.get(f"stmr/{swarm}/monitor/report", timeout=2.0):
                if reply.ok is not None:
                    report = json.loads(reply.ok.payload.to_string())
                    if report.get("tick") is not None:
                        print(json.dumps(report))
                        return 0
            time.sleep(0.2)
    return 1


if __name__ == "__main__":
    sys.exit(main())
