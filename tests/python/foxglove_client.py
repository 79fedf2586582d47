"""An independent Foxglove WebSocket client for the Foxglove live output test: `websockets`
speaks the protocol (subprotocol `foxglove.sdk.v1`, the `foxglove.websocket.v1` protocol
under the name the Foxglove SDK uses), and Foxglove's own generated protobuf classes
(`foxglove-schemas-protobuf`) decode the skeleton.

    foxglove_client.py URL SECONDS [--stall]

Connects, reads `serverInfo` and the `advertise` messages, subscribes to every channel,
then receives binary message data (opcode 0x01: subscription id u32 LE, log time u64 LE,
payload) for SECONDS, and prints one JSON document: the server info, the channels as
advertised (with the message names of each protobuf schema's FileDescriptorSet), and per
message its topic, log time, the wall time it arrived and its payload decoded (JSON topics as
text, the SceneUpdate as a summary of its entities).

With --stall its socket has a receive buffer of a few kB; it subscribes, prints what was
advertised, and then reads nothing for SECONDS (a client that has stopped reading: the
server's writes to it soon block).
"""

import base64
import json
import os
import socket
import struct
import sys
import time

from google.protobuf import descriptor_pb2
from websockets.sync.client import connect

from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive

WANTED = {"/pose/joints", "/tf", "/diagnostics", "/pose/skeleton"}


def color(c):
    return [c.r, c.g, c.b, c.a]


def scene_summary(payload: bytes):
    update = SceneUpdate.FromString(payload)
    entities = []
    for entity in update.entities:
        entities.append(
            {
                "id": entity.id,
                "frame_id": entity.frame_id,
                "timestamp_ns": entity.timestamp.seconds * 1_000_000_000 + entity.timestamp.nanos,
                "metadata": {kv.key: kv.value for kv in entity.metadata},
                "lines": [
                    {
                        "type": LinePrimitive.Type.Name(line.type),
                        "points": [[p.x, p.y, p.z] for p in line.points],
                        "color": color(line.color),
                        "thickness": line.thickness,
                    }
                    for line in entity.lines
                ],
                "spheres": [
                    {
                        "position": [s.pose.position.x, s.pose.position.y, s.pose.position.z],
                        "size": [s.size.x, s.size.y, s.size.z],
                        "color": color(s.color),
                    }
                    for s in entity.spheres
                ],
            }
        )
    return {"deletions": len(update.deletions), "entities": entities}


def schema_messages(channel):
    """The message names a protobuf channel's schema (a FileDescriptorSet) defines."""
    if channel.get("schemaEncoding") != "protobuf":
        return None
    files = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
    return sorted(f"{f.package}.{m.name}" for f in files.file for m in f.message_type)


def main() -> None:
    url, seconds = sys.argv[1], float(sys.argv[2])
    stall = "--stall" in sys.argv[3:]
    deadline = time.monotonic() + 10.0
    host, port = url.removeprefix("ws://").rsplit(":", 1)
    while True:
        try:
            sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            if stall:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            sock.connect((host, int(port)))
            ws = connect(
                url,
                sock=sock,
                subprotocols=["foxglove.sdk.v1"],
                open_timeout=2,
                close_timeout=1,
                max_size=None,
                # A stalled client stops reading its socket after one waiting frame.
                max_queue=1 if stall else 16,
            )
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)
    with ws:
        info = None
        channels = {}
        while info is None or not WANTED <= {c["topic"] for c in channels.values()}:
            message = ws.recv(timeout=10)
            if isinstance(message, bytes):
                continue
            message = json.loads(message)
            if message["op"] == "serverInfo":
                info = message
            elif message["op"] == "advertise":
                for channel in message["channels"]:
                    channels[channel["id"]] = channel
        subscriptions = {n + 1: cid for n, cid in enumerate(sorted(channels))}
        ws.send(
            json.dumps(
                {
                    "op": "subscribe",
                    "subscriptions": [
                        {"id": sid, "channelId": cid} for sid, cid in subscriptions.items()
                    ],
                }
            )
        )
        if stall:
            print(json.dumps(summary(ws, info, channels, [])), flush=True)
            time.sleep(seconds)
            # No closing handshake: a client that went away.
            os._exit(0)
        received = []
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                message = ws.recv(timeout=max(0.01, end - time.monotonic()))
            except TimeoutError:
                break
            if not isinstance(message, bytes) or message[0] != 0x01:
                continue
            subscription, log_time = struct.unpack_from("<IQ", message, 1)
            payload = message[13:]
            topic = channels[subscriptions[subscription]]["topic"]
            entry = {"topic": topic, "log_time_ns": log_time, "wall_s": time.time()}
            if topic == "/pose/skeleton":
                entry["scene"] = scene_summary(payload)
            else:
                entry["text"] = payload.decode("utf-8")
            received.append(entry)
    print(json.dumps(summary(ws, info, channels, received)))


def summary(ws, info, channels, received):
    return {
        "subprotocol": ws.subprotocol,
        "server": {k: info.get(k) for k in ("name", "capabilities")},
        "channels": [
            {
                "topic": c["topic"],
                "encoding": c["encoding"],
                "schemaName": c["schemaName"],
                "schemaEncoding": c.get("schemaEncoding"),
                "schemaMessages": schema_messages(c),
                "schema": c["schema"] if c.get("schemaEncoding") == "jsonschema" else None,
            }
            for c in channels.values()
        ],
        "messages": received,
    }


if __name__ == "__main__":
    main()
