#!/usr/bin/env python3
"""Writes fuzz/seeds/live_boxing_excerpt.mcap, the recording_reader target's seed: the golden
live recording (tests/fixtures/golden/live_boxing.mcap, simulated data of this project) cut
to its metadata and the first messages of each topic, in small zstd chunks with a summary,
so that the fuzzer starts from a complete, indexed file of a few kilobytes. Needs the venv's
`mcap` package (bash training/setup.sh):

    .venv/bin/python fuzz/make_mcap_seed.py
"""

import os

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SOURCE = os.path.join(ROOT, "tests/fixtures/golden/live_boxing.mcap")
OUT = os.path.join(ROOT, "fuzz/seeds/live_boxing_excerpt.mcap")
PER_TOPIC = 3

with open(SOURCE, "rb") as stream:
    reader = make_reader(stream)
    summary = reader.get_summary()
    metadata = list(reader.iter_metadata())
    kept, counts = [], {}
    for _, channel, message in reader.iter_messages(log_time_order=False):
        if counts.get(channel.topic, 0) < PER_TOPIC:
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            kept.append((channel, message))

with open(OUT, "wb") as out:
    writer = Writer(out, chunk_size=2048, compression=CompressionType.ZSTD)
    writer.start(profile="", library="mocapd fuzz seed")
    schema_ids = {
        sid: writer.register_schema(s.name, s.encoding, s.data)
        for sid, s in summary.schemas.items()
    }
    channel_ids = {
        cid: writer.register_channel(
            c.topic, c.message_encoding, schema_ids.get(c.schema_id, 0), c.metadata
        )
        for cid, c in summary.channels.items()
    }
    for record in metadata:
        writer.add_metadata(record.name, dict(record.metadata))
    for channel, message in kept:
        writer.add_message(
            channel_ids[channel.id],
            message.log_time,
            message.data,
            message.publish_time,
            message.sequence,
        )
    writer.finish()
print(f"wrote {OUT}: {os.path.getsize(OUT)} bytes, {len(kept)} messages, {len(metadata)} metadata")
