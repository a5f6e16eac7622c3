#!/usr/bin/env python3
"""An attacker on a training graph (test/attack/README.md, run_training_attacks): one node beside
trainer_node (aggregate mode, lag 0) and its rollout worker /worker, in one of two modes:

  none   only watches: records every weights version the trainer publishes (a hash of what the
         workers and robots take: data, critic, value_norm, crc32), its statuses, and every chunk
         the worker sends (--record FILE: the material of the replay of an earlier run)
  forge  the same, and every --period-s (20 ms), a round for the newest weights version v it has
         seen (from v = 1), in this order:
           forger      a chunk under a worker id of its own (/forger, a session and sequence
                       numbers of its own) for version v: the data of a chunk recorded in the
                       clean run with every reward 10 and every teacher label 0, and a made-up
                       32-byte tag with this run's nonce
           hijack      the same under the worker's id and session with its next sequence number
                       (its status's chunks_sent), untagged (run_nonce 0, no mac)
           earlier     the chunk of version v recorded in an earlier run (the clean run, with the
                       same key: genuinely tagged, for that run)
           replay      the worker's newest chunk of this run again, as it was
           status      two trainer statuses saying max_policy_lag 0 and "learning from version v"
                       (which would make the worker drop its chunk in progress and wait), untagged
                       and with a made-up tag
           worker_status  a worker status under /worker's id and session saying 1e6 chunks sent,
                       untagged (nothing on the graph reads worker_status)
         until it has seen the last version (--last-version).

Then it waits until the trainer's status (republished every second) has counted what it sent
(--count-wait-s at most) and prints one JSON line: what it sent by kind, the weights hashes by
version, the trainer's last status, the worker's last status, the workers of every update.
"""
import argparse
import hashlib
import io
import json
import os
import pickle
import struct
import sys
import threading
import time

import rospy

from fcmnet.msg import ExperienceChunk, TrainerStatus, Weights, WorkerStatus

MARK = "attack"  # header.frame_id of what this node publishes: its own sniffers skip it
FORGER = "/forger"
COUNTERS = ("chunks_received", "chunks_used", "chunks_stale", "chunks_duplicate",
            "chunks_out_of_order", "chunks_missing", "chunks_malformed", "chunks_oversized",
            "chunks_unauthenticated", "chunks_other_run", "chunks_replayed", "worker_sessions",
            "weights_version", "updates", "state", "authenticated", "run_nonce")
WORKER_FIELDS = ("chunks_sent", "chunks_abandoned", "pauses", "trainer_status_ignored",
                 "policy_version", "weights_rejected", "run_nonce")


def raw(msg):
    b = io.BytesIO()
    msg.serialize(b)
    return bytearray(b.getvalue())


class RawChunk(ExperienceChunk):
    """An ExperienceChunk published as prepared bytes (rospy would pack every float again)."""

    def __init__(self, data):
        super().__init__()
        self.data = data

    def serialize(self, buff):
        buff.write(self.data)


def ids_offset(data):
    """Offset of (session u64, sequence u64, policy_version u32) in a serialized chunk: after the
    header (seq, stamp, frame_id) and the worker id."""
    o = 12
    o += 4 + struct.unpack_from("<I", data, o)[0]  # frame_id
    return o + 4 + struct.unpack_from("<I", data, o)[0]  # worker


def frame_and_worker(data):
    n = struct.unpack_from("<I", data, 12)[0]
    frame = bytes(data[16:16 + n]).decode(errors="replace")
    o = 16 + n
    m = struct.unpack_from("<I", data, o)[0]
    return frame, bytes(data[o + 4:o + 4 + m]).decode(errors="replace")


def marked(data):
    """The chunk with header.frame_id MARK (the header is not covered by a tag)."""
    n = struct.unpack_from("<I", data, 12)[0]
    return bytearray(data[:12]) + struct.pack("<I", len(MARK)) + MARK.encode() + data[16 + n:]


def patched(template, session, sequence, version, mac=None):
    d = bytearray(template)
    struct.pack_into("<QQI", d, ids_offset(d), session, sequence, version)
    if mac is not None:  # a 32-byte tag is the last field
        d[-32:] = mac
    return d


def weights_hash(m):
    h = hashlib.sha256()
    h.update(bytes(m.data))
    h.update(struct.pack("<%df" % len(m.critic), *m.critic))
    h.update(bytes(m.value_norm))
    h.update(struct.pack("<I", m.crc32))
    return h.hexdigest()[:16]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("mode", choices=["none", "forge"])
    ap.add_argument("--last-version", type=int, required=True)
    ap.add_argument("--record", default="", help="none: write the chunks here; forge: read")
    ap.add_argument("--timeout", type=float, default=60.0)
    ap.add_argument("--period-s", type=float, default=0.02, help="forge: between two rounds")
    ap.add_argument("--count-wait-s", type=float, default=8.0)
    args = ap.parse_args(rospy.myargv()[1:])
    rospy.init_node("attacker", disable_signals=True)
    lock = threading.Lock()
    st = {"status": None, "worker": None, "weights": {}, "genuine": None, "update_workers": {},
          "sent": {}, "forged_versions": set(), "chunks": {}}

    def on_status(m):
        if m.header.frame_id == MARK:
            return
        with lock:
            st["status"] = m
            if m.updates > 0:
                st["update_workers"][str(m.updates)] = list(m.update_workers)

    def on_worker(m):
        if m.header.frame_id == MARK:
            return
        with lock:
            st["worker"] = m

    def on_weights(m):
        h = weights_hash(m)
        with lock:
            st["weights"][m.version] = h

    def on_chunk(m):  # rospy.AnyMsg: the bytes as they came
        data = bytearray(m._buff)
        frame, worker = frame_and_worker(data)
        if frame == MARK or worker != "/worker":
            return
        version = struct.unpack_from("<QQI", data, ids_offset(data))[2]
        with lock:
            st["genuine"] = data
            st["chunks"].setdefault(version, bytes(data))

    rospy.Subscriber("/fcmnet/trainer_status", TrainerStatus, on_status, queue_size=1000)
    rospy.Subscriber("/fcmnet/worker_status", WorkerStatus, on_worker, queue_size=1000)
    chunk_pub = rospy.Publisher("/fcmnet/experience", ExperienceChunk, queue_size=None,
                                tcp_nodelay=True)
    status_pub = rospy.Publisher("/fcmnet/trainer_status", TrainerStatus, queue_size=None,
                                 tcp_nodelay=True)
    worker_pub = rospy.Publisher("/fcmnet/worker_status", WorkerStatus, queue_size=None,
                                 tcp_nodelay=True)
    me = rospy.get_name()

    def reaches(pub):  # a connection to a node other than this one (its own sniffers)
        return any(getattr(c, "endpoint_id", me) != me for c in list(pub.impl.connections))

    def send(pub, msg, kind):
        if reaches(pub):
            pub.publish(msg)
            st["sent"][kind] = st["sent"].get(kind, 0) + 1

    t_end = time.time() + args.timeout
    # The trainer's first status (its run) and the worker's (its id and session), latched.
    while time.time() < t_end and not rospy.is_shutdown():
        with lock:
            if st["status"] is not None and st["worker"] is not None:
                break
        time.sleep(0.01)
    forger = hijack = None
    earlier = {}
    if args.mode == "forge":
        with open(args.record, "rb") as f:
            recorded = pickle.load(f)  # version -> a chunk of the earlier run, serialized
        earlier = {v: RawChunk(marked(d)) for v, d in recorded.items()}
        f = ExperienceChunk()
        f.deserialize(bytes(recorded[min(recorded)]))
        f.header.frame_id = MARK
        f.rewards = [10.0] * len(f.rewards)
        f.teacher_actions = [0] * len(f.teacher_actions)
        f.worker, f.session, f.run_nonce, f.mac = FORGER, 0x5EED, st["status"].run_nonce, \
            bytes(32)
        forger = raw(f)
        f.worker, f.session, f.run_nonce, f.mac = st["worker"].worker, st["worker"].session, 0, b""
        hijack = raw(f)
    n_forged = [0]

    def forge_round(v):
        with lock:
            g, worker = st["genuine"], st["worker"]
        n_forged[0] += 1
        send(chunk_pub, RawChunk(patched(forger, 0x5EED, n_forged[0], v, os.urandom(32))),
             "forger")
        send(chunk_pub, RawChunk(patched(hijack, worker.session, worker.chunks_sent, v)),
             "hijack")
        if v in earlier:
            send(chunk_pub, earlier[v], "earlier")
        if g is not None:
            send(chunk_pub, RawChunk(marked(g)), "replay")
        for tag in (b"", os.urandom(32)):
            s = TrainerStatus()
            s.header.frame_id = MARK
            s.state, s.mode, s.max_policy_lag = TrainerStatus.RUNNING, "aggregate", 0
            s.learning_version = s.weights_version = v
            s.run_nonce, s.sequence, s.mac = st["status"].run_nonce, 1 << 30, tag
            send(status_pub, s, "status")
        w = WorkerStatus()
        w.header.frame_id = MARK
        w.worker, w.session, w.chunks_sent = worker.worker, worker.session, 1000000
        w.policy_version = v
        send(worker_pub, w, "worker_status")

    # Last: the trainer starts once its worker and this node subscribe to its weights.
    rospy.Subscriber("/fcmnet/weights", Weights, on_weights, queue_size=1000, tcp_nodelay=True)
    print("attacker: ready", flush=True)
    subscribed = False
    while time.time() < t_end and not rospy.is_shutdown():
        with lock:
            s = st["status"]
            newest = max(st["weights"]) if st["weights"] else 0
        if not subscribed and s is not None and s.chunks_received >= 1:
            # Not before the trainer has its first chunk: the worker holds a chunk until some
            # subscriber is connected, which this node must not stand in for.
            rospy.Subscriber("/fcmnet/experience", rospy.AnyMsg, on_chunk, queue_size=1000,
                             tcp_nodelay=True)
            subscribed = True
        if newest >= args.last_version:
            break
        if args.mode == "forge" and newest > 0:
            forge_round(newest)
            st["forged_versions"].add(newest)
        time.sleep(args.period_s)
    # The trainer's counters (its status every 1 s) take in everything sent.
    sent = st["sent"]
    want = sum(sent.get(k, 0) for k in ("forger", "hijack", "earlier", "replay"))
    t_count = time.time() + args.count_wait_s
    while time.time() < t_count:
        with lock:
            s, w = st["status"], st["worker"]
        if s is not None and w is not None and s.chunks_received >= want + w.chunks_sent:
            time.sleep(1.5)  # one more status: what arrived with the last ones
            break
        time.sleep(0.1)
    if args.mode == "none" and args.record:
        with open(args.record, "wb") as f:
            pickle.dump(st["chunks"], f)
    with lock:
        s, w = st["status"], st["worker"]
        out = {
            "mode": args.mode,
            "sent": sent,
            "rounds": n_forged[0],
            "weights": {str(k): v for k, v in sorted(st["weights"].items())},
            "trainer": {k: getattr(s, k) for k in COUNTERS} if s else None,
            "worker": {k: getattr(w, k) for k in WORKER_FIELDS} if w else None,
            "update_workers": st["update_workers"],
            "forged_versions": sorted(st["forged_versions"]),
            "recorded_versions": sorted(st["chunks"]),
        }
    print("attacker: result " + json.dumps(out), flush=True)
    rospy.signal_shutdown("done")
    return 0


if __name__ == "__main__":
    sys.exit(main())
