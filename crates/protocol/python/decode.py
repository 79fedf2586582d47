#!/usr/bin/env python3
"""Reference decoder of the mocapd garment wire format, version 1 (docs/protocol.md).

Independent of the Rust crate: it follows the document, using only the standard library
(struct, zlib.crc32, json). Each non-empty line of stdin is one datagram in hex (whitespace
inside a line is ignored); each prints one JSON line: the decoded batch, or
{"error": REASON, ...details} with the same reason labels and check order as the Rust
decoder. Exit status 0 if every datagram decoded, 1 otherwise.

    tr -d ' \\n' < capture.hex | python3 decode.py --segments 13 --imus 2
"""

import argparse
import json
import math
import struct
import sys
import zlib

MAGIC = b"MOCP"
VERSION = 1
HEADER = struct.Struct("<4sBBHIQIHH")  # 28 bytes
SAMPLE = struct.Struct("<BBBB3f3f3fff")  # 48 bytes
CRC_LEN = 4
MIN_LEN = HEADER.size + CRC_LEN
MAX_LEN = 1472
FLAG_IR_PRESENT = 0x01
FIELDS = [
    f"{channel}.{axis}"
    for channel in ("accelerometer", "gyroscope", "magnetometer")
    for axis in "xyz"
] + ["temperature", "ir_proximity"]


class Malformed(Exception):
    def __init__(self, reason, **details):
        super().__init__(reason)
        self.report = {"error": reason, **details}


def decode(data, segments, imus):
    if len(data) < MIN_LEN:
        raise Malformed("short", len=len(data))
    if len(data) > MAX_LEN:
        raise Malformed("long", len=len(data))
    (magic, version, node_id, garment_id, sequence, timestamp_us, period_us, count,
     reserved) = HEADER.unpack_from(data, 0)
    if magic != MAGIC:
        raise Malformed("magic", found=magic.hex())
    if version != VERSION:
        raise Malformed("version", found=version)
    expected = HEADER.size + count * SAMPLE.size + CRC_LEN
    if len(data) != expected:
        raise Malformed("length", expected=expected, got=len(data))
    (stored,) = struct.unpack_from("<I", data, len(data) - CRC_LEN)
    computed = zlib.crc32(data[:-CRC_LEN]) & 0xFFFFFFFF
    if stored != computed:
        raise Malformed("crc", stored=f"{stored:#010x}", computed=f"{computed:#010x}")
    if reserved != 0:
        raise Malformed("reserved", sample=None, bits=reserved)
    if period_us == 0:
        raise Malformed("period")
    samples = []
    for index in range(count):
        segment, imu, tick, flags, *values = SAMPLE.unpack_from(
            data, HEADER.size + index * SAMPLE.size)
        if flags & ~FLAG_IR_PRESENT:
            raise Malformed("reserved", sample=index, bits=flags & ~FLAG_IR_PRESENT)
        if segment >= segments or imu >= imus:
            raise Malformed("slot", sample=index, segment=segment, imu=imu)
        ir_present = bool(flags & FLAG_IR_PRESENT)
        checked = values if ir_present else values[:-1]
        for field, value in zip(FIELDS, checked):
            if not math.isfinite(value):
                raise Malformed("non_finite", sample=index, field=field)
        samples.append({
            "segment": segment,
            "imu": imu,
            "tick": tick,
            "accelerometer": values[0:3],
            "gyroscope": values[3:6],
            "magnetometer": values[6:9],
            "temperature": values[9],
            "ir_proximity": values[10] if ir_present else None,
        })
    return {
        "garment_id": garment_id,
        "node_id": node_id,
        "sequence": sequence,
        "timestamp_us": timestamp_us,
        "sample_period_us": period_us,
        "samples": samples,
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--segments", type=int, default=13, help="segments in the skeleton")
    parser.add_argument("--imus", type=int, default=2, help="IMUs per segment")
    args = parser.parse_args()
    all_valid = True
    for line in sys.stdin:
        text = "".join(line.split())
        if not text:
            continue
        try:
            report = decode(bytes.fromhex(text), args.segments, args.imus)
        except Malformed as malformed:
            report = malformed.report
            all_valid = False
        print(json.dumps(report))
    return 0 if all_valid else 1


if __name__ == "__main__":
    sys.exit(main())
