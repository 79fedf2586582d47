#!/usr/bin/env python3
"""Copies the repository's fixtures into fuzz/corpus/<target>/ as seed inputs, as
fuzz/seeds.txt lists them. Seeds are named by their content's hash, so rerunning adds
nothing twice and keeps what the fuzzer has grown. Standard library only."""

import glob
import hashlib
import json
import os
import re
import struct
import sys

FUZZ = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(FUZZ)


def hex_blocks(path):
    text = open(path).read()
    for block in re.findall(r"^```hex [^\n]*\n(.*?)^```", text, re.M | re.S):
        yield bytes.fromhex("".join(block.split()))


def vector_datagrams(path):
    vectors = json.load(open(path))
    for vector in vectors["vectors"]:
        yield bytes.fromhex(vector["datagram"])
    for step in vectors["replay"]:
        yield bytes.fromhex(step["datagram"])


def chunk(mode, datagram):
    return bytes([mode]) + struct.pack("<H", len(datagram)) + datagram


def streams(path):
    vectors = json.load(open(path))
    singles = [bytes.fromhex(v["datagram"]) for v in vectors["vectors"]]
    replay = [bytes.fromhex(s["datagram"]) for s in vectors["replay"]]
    for mode in (0, 1):
        for datagram in singles:
            yield chunk(mode, datagram)
        yield b"".join(chunk(mode, d) for d in replay)


def bvh_head(path, frames=3):
    lines = open(path).read().splitlines()
    at = next(i for i, line in enumerate(lines) if line.startswith("Frames:"))
    head = lines[:at] + [f"Frames: {frames}", lines[at + 1]] + lines[at + 2:at + 2 + frames]
    yield ("\n".join(head) + "\n").encode()


def files(path):
    yield open(path, "rb").read()


def head(path, size=16 * 1024):
    yield open(path, "rb").read(size)


KINDS = {"file": files, "bvh-head": bvh_head, "hex": hex_blocks, "vectors": vector_datagrams,
         "stream": streams, "head": head}


def main():
    written = {}
    for line in open(os.path.join(FUZZ, "seeds.txt")):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        target, kind, pattern = line.split()
        paths = sorted(glob.glob(os.path.join(ROOT, pattern)))
        if not paths:
            sys.exit(f"seeds.txt: {pattern} matches no file")
        corpus = os.path.join(FUZZ, "corpus", target)
        os.makedirs(corpus, exist_ok=True)
        for path in paths:
            for seed in KINDS[kind](path):
                name = hashlib.sha1(seed).hexdigest()
                with open(os.path.join(corpus, name), "wb") as out:
                    out.write(seed)
                written[target] = written.get(target, 0) + 1
    for target, count in sorted(written.items()):
        print(f"seeded {target}: {count} inputs")


if __name__ == "__main__":
    main()
