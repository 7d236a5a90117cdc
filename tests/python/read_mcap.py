"""Summarise an MCAP file with the reference `mcap` reader (not the writer's code): its
channels with their schema, encodings and message counts, and the time range, as JSON."""
import json
import sys

from mcap.reader import make_reader

with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    summary = reader.get_summary()
    counts = summary.statistics.channel_message_counts
    channels = {}
    for cid, ch in summary.channels.items():
        schema = summary.schemas.get(ch.schema_id)
        channels[ch.topic] = {
            "message_encoding": ch.message_encoding,
            "schema": schema.name if schema else None,
            "schema_encoding": schema.encoding if schema else None,
            "messages": counts.get(cid, 0),
        }
    # Every message can be read back, in log-time order.
    times = [m.log_time for _, _, m in reader.iter_messages(log_time_order=True)]
    print(json.dumps({
        "channels": channels,
        "messages": len(times),
        "start_ns": summary.statistics.message_start_time,
        "end_ns": summary.statistics.message_end_time,
        "ordered": times == sorted(times),
    }))
