"""A plain Foxglove WebSocket client (the `websockets` package, not Foxglove's code): connect to
ws://HOST:PORT with the `foxglove.sdk.v1` subprotocol, wait for the server's channel
advertisement, subscribe to every channel and count the message frames that arrive for each
within a few seconds. Prints JSON: the server's name, each topic's schema name and encoding, and
the messages received per topic."""
import asyncio
import json
import struct
import sys

import websockets


async def main(url, seconds):
    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"], open_timeout=20) as ws:
        info, channels = None, {}
        while not channels:
            msg = await asyncio.wait_for(ws.recv(), timeout=20)
            if isinstance(msg, str):
                m = json.loads(msg)
                if m.get("op") == "serverInfo":
                    info = m.get("name")
                elif m.get("op") == "advertise":
                    for c in m["channels"]:
                        channels[c["id"]] = c
        subs = [{"id": i + 1, "channelId": cid} for i, cid in enumerate(channels)]
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        topic_of = {s["id"]: channels[s["channelId"]]["topic"] for s in subs}
        counts = {c["topic"]: 0 for c in channels.values()}
        last_ns = {}
        loop = asyncio.get_running_loop()
        end = loop.time() + seconds
        while loop.time() < end:
            try:
                msg = await asyncio.wait_for(ws.recv(), timeout=max(0.01, end - loop.time()))
            except asyncio.TimeoutError:
                break
            # Binary "message data": opcode 1, subscription id (u32 LE), log time (u64 LE), payload.
            if isinstance(msg, bytes) and msg and msg[0] == 1:
                sub, ns = struct.unpack_from("<IQ", msg, 1)
                topic = topic_of.get(sub)
                if topic is not None:
                    counts[topic] += 1
                    last_ns[topic] = ns
        print(json.dumps({
            "server": info,
            "channels": {c["topic"]: {"schema": c.get("schemaName"), "encoding": c.get("encoding")} for c in channels.values()},
            "messages": counts,
            "last_ns": last_ns,
        }))


asyncio.run(main(sys.argv[1], float(sys.argv[2])))
