"""Reads an MCAP file with the independent Python `mcap` package and prints what it holds
as one JSON object, for the Rust tests to compare with what mocapd wrote.

    python check_mcap.py FILE                 # seeking reader: summary, indexes, CRCs
    python check_mcap.py FILE --non-seeking   # streaming from the start, as for a crashed file

Output keys: reader, topics ({topic: {count, message_encoding, schema_name,
schema_encoding}}), metadata ({name: entries}, first record of each name), first_json
({topic: first message decoded}), datagram_sha256 (of every /garment/datagram payload in
log-time order, each prefixed by its 4-byte little-endian length), log_time_ordered,
first_log_time, last_log_time, statistics (seeking only: the summary's counts),
overlapping_chunks (seeking only: chunks, in file order, whose first message is logged
before a message of an earlier chunk — what `mcap info` shows as overlapping), error (why a
streaming read stopped early, else null). The non-seeking reader yields messages in file
order, so there log_time_ordered says whether file order is log-time order (what `mcap
doctor` checks).
"""

import argparse
import hashlib
import json
import sys

from mcap.reader import NonSeekingReader, SeekingReader

DATAGRAM_TOPIC = "/garment/datagram"


def summarise(messages, result):
    topics = {}
    first_json = {}
    digest = hashlib.sha256()
    datagrams = []
    previous = None
    ordered = True
    first = last = None
    for schema, channel, message in messages:
        entry = topics.setdefault(
            channel.topic,
            {
                "count": 0,
                "message_encoding": channel.message_encoding,
                "schema_name": schema.name if schema else None,
                "schema_encoding": schema.encoding if schema else None,
            },
        )
        entry["count"] += 1
        if channel.message_encoding == "json" and channel.topic not in first_json:
            first_json[channel.topic] = json.loads(message.data)
        if channel.topic == DATAGRAM_TOPIC:
            datagrams.append((message.log_time, len(datagrams), bytes(message.data)))
        if previous is not None and message.log_time < previous:
            ordered = False
        previous = message.log_time
        first = message.log_time if first is None else min(first, message.log_time)
        last = message.log_time if last is None else max(last, message.log_time)
    # Log-time order, ties in file order: the order mocapd's reader yields them.
    for _, _, data in sorted(datagrams, key=lambda d: (d[0], d[1])):
        digest.update(len(data).to_bytes(4, "little"))
        digest.update(data)
    result.update(
        topics=topics,
        first_json=first_json,
        datagram_sha256=digest.hexdigest(),
        log_time_ordered=ordered,
        first_log_time=first,
        last_log_time=last,
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("path")
    parser.add_argument("--non-seeking", action="store_true")
    args = parser.parse_args()
    result = {"reader": "non-seeking" if args.non_seeking else "seeking", "error": None}
    if args.non_seeking:
        with open(args.path, "rb") as stream:
            reader = NonSeekingReader(stream, validate_crcs=True)
            collected = []
            try:
                for item in reader.iter_messages(log_time_order=False):
                    collected.append(item)
            except Exception as error:  # the stream ends mid-record: report, keep the rest
                result["error"] = f"{type(error).__name__}: {error}"
            summarise(collected, result)
        with open(args.path, "rb") as stream:
            metadata = {}
            try:
                for record in NonSeekingReader(stream).iter_metadata():
                    metadata.setdefault(record.name, dict(record.metadata))
            except Exception:
                pass  # already reported above
            result["metadata"] = metadata
    else:
        with open(args.path, "rb") as stream:
            reader = SeekingReader(stream, validate_crcs=True)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                sys.exit("no summary statistics: the file was not finished")
            summarise(reader.iter_messages(log_time_order=True), result)
            latest_end = None
            overlapping = 0
            for chunk in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
                if latest_end is not None and chunk.message_start_time < latest_end:
                    overlapping += 1
                latest_end = max(latest_end or 0, chunk.message_end_time)
            result["overlapping_chunks"] = overlapping
            result["statistics"] = {
                "message_count": summary.statistics.message_count,
                "channel_message_counts": {
                    summary.channels[cid].topic: n
                    for cid, n in summary.statistics.channel_message_counts.items()
                },
            }
            result["metadata"] = {}
            for record in reader.iter_metadata():
                result["metadata"].setdefault(record.name, dict(record.metadata))
    json.dump(result, sys.stdout)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
