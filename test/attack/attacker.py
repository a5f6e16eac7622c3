#!/usr/bin/env python3
"""An attacker on a team's ROS graph (test/attack/README.md): one node that sniffs the team's
topics and attacks it in one of these ways, then prints what it sent and what the team counted
(one JSON line on stdout).

  none       only watches (the clean run)
  record     only watches, and records (--record FILE) robot 0's actions and channel messages and
             robot 1's first observations of the last episode: the material of farfuture and
             crossrun, taken from a run of another seed with the same key file
  spoof      caller-id spoofing: for every channel message it sees, forged copies (negated h and c)
             for the next two steps, published from a rospy Publisher whose connection header says
             callerid = the real sender's node (/robot_<j>/policy)
  inject     action injection: for every observation, an action for that robot and step (always
             action 1), with the robot's caller id
  flood      a flood of robot 1's action topic: actions for the current step as fast as it can
  replay     every observation and channel message it saw, published again two steps later with
             the original publisher's caller id
  farfuture  every 0.5 s, at most --bursts (10) times, to robot 1 (caller id /world): the
             recorded observation of a much later episode (tagged in the recording run), then a
             forged burst of --resync-after observations of episode 606 (untagged, the real
             observation's data), steps 0, 1, ..., which without the key re-syncs the robot to
             that episode
  oversize   every 1/1.5 s, on robot_0/action: an Action with --logits float logits (2e7: 80 MB)
             and a 32-byte tag that is not one (the world's tag check is the costly path)
  crossrun   cross-run replay: robot 0's recorded actions and channel messages (of the recording
             run, tagged with the same key) at the same (episode, step), sent as soon as the world's
             observation of that step reaches robot 0

It attacks until the world has finished `--stop-after` episodes, so that the team counts every
attack message before the world stops (after `--episodes`). It also reports when each episode
ended (wall clock), from which run_attacks computes the episodes per window.
"""
import argparse
import base64
import io
import json
import struct
import sys
import threading
import time

import rospy

from fcmnet.msg import Action, ChannelMessage, Observation, PolicyStep, WorldStats

MARK = "attack"  # header.frame_id of what this node publishes: its own sniffers skip it
FAR_EPISODE = 606  # the forged far-future observations' episode


def to_b64(msg):
    b = io.BytesIO()
    msg.serialize(b)
    return base64.b64encode(b.getvalue()).decode()


def from_b64(cls, s):
    m = cls()
    m.deserialize(base64.b64decode(s))
    return m


class BigAction(Action):
    """An Action whose logits are written straight from one bytes object (rospy would pack 2e7
    Python floats one by one): the small fields are serialized as usual around them."""
    body = b""
    count = 0

    def serialize(self, buff):
        logits, mac = self.logits, self.mac
        self.logits, self.mac = [], []
        small = io.BytesIO()
        Action.serialize(self, small)
        self.logits, self.mac = logits, mac
        s = small.getvalue()  # ... action, len(logits)=0, weights_version, len(mac)=0
        buff.write(s[:-12])
        buff.write(struct.pack("<I", BigAction.count))
        buff.write(BigAction.body)
        buff.write(s[-8:-4])
        buff.write(struct.pack("<I", 32) + b"\xa5" * 32)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("mode", choices=["none", "record", "spoof", "inject", "flood", "replay",
                                     "farfuture", "oversize", "crossrun"])
    ap.add_argument("--robots", type=int, default=5)
    ap.add_argument("--episodes", type=int, required=True)
    ap.add_argument("--stop-after", type=int, required=True)
    ap.add_argument("--timeout", type=float, default=120.0)
    ap.add_argument("--record", default="", help="record: write here; farfuture, crossrun: read")
    ap.add_argument("--resync-after", type=int, default=3, help="the robots' ~resync_after")
    ap.add_argument("--logits", type=int, default=20000000, help="oversize: logits per Action")
    ap.add_argument("--rate-hz", type=float, default=1.5, help="oversize: messages per second")
    ap.add_argument("--bursts", type=int, default=10,
                    help="farfuture: at most this many sends, 0.5 s apart (a team without the "
                         "key would otherwise be held until the time-out)")
    ap.add_argument("--peer-callerid", default="/robot_%d/policy",
                    help="the caller id a robot's channel messages come from (%%d: the robot); "
                         "/world for team_node (single_process:=true)")
    args = ap.parse_args(rospy.myargv()[1:])
    n = args.robots
    rospy.init_node("attacker", disable_signals=True)

    lock = threading.Lock()
    state = {"episodes_done": 0, "stats": None, "steps": {}, "sent": 0, "attacking": False,
             "episode": 0, "step": 0, "sent_by_kind": {}, "obs1": None}
    history = []  # (episode, step, kind, topic, msg) for replay
    episode_ends = []  # wall time at which episodes_done reached 1, 2, ...
    step_waits = []  # world_stats last_step_wait_s while attacking
    recording = {"action": {}, "message": {}, "far": []}
    recorded = None
    if args.mode in ("farfuture", "crossrun"):
        with open(args.record) as f:
            recorded = json.load(f)

    def count(kind, k=1):
        state["sent"] += k
        state["sent_by_kind"][kind] = state["sent_by_kind"].get(kind, 0) + k

    # Publishers: one per topic (rospy shares one connection header per topic and process).
    inbox_pub = {}
    action_pub = {}
    obs_pub = {}

    def inbox(receiver, sender):
        if receiver not in inbox_pub:
            inbox_pub[receiver] = rospy.Publisher(
                "/robot_%d/fcmnet/inbox" % receiver, ChannelMessage, queue_size=None,
                tcp_nodelay=True,
                headers={"callerid": args.peer_callerid.replace("%d", str(sender))})
        return inbox_pub[receiver]

    def setup_publishers():
        if args.mode in ("inject", "flood", "oversize", "crossrun"):
            for i in range(n):
                action_pub[i] = rospy.Publisher("/robot_%d/action" % i, Action, queue_size=None,
                                                tcp_nodelay=True,
                                                headers={"callerid": "/robot_%d/policy" % i})
        if args.mode in ("replay", "farfuture"):
            for i in range(n):
                obs_pub[i] = rospy.Publisher("/robot_%d/observation" % i, Observation,
                                             queue_size=None, tcp_nodelay=True,
                                             headers={"callerid": "/world"})
        if args.mode in ("spoof", "replay", "crossrun"):
            for r in range(n):
                inbox(r, inbox_sender[r])

    # A fixed-order team: robot r's predecessor is the same robot on every channel.
    inbox_sender = {r: (r - 1) % n for r in range(n)}

    me = rospy.get_name()

    def reaches_team(pub):
        # A connection to a subscriber other than this node's own sniffers.
        return any(getattr(c, "endpoint_id", me) != me for c in list(pub.impl.connections))

    def publish(pub, msg, kind):
        # (lock held) Counted only when it reaches the team (rospy sends nothing without
        # connections, and this node's own sniffers of the topic are not the team).
        if reaches_team(pub):
            pub.publish(msg)
            count(kind)

    def on_stats(m):
        with lock:
            state["stats"] = m
            while len(episode_ends) < m.episodes_done:
                episode_ends.append(time.time())
            state["episodes_done"] = m.episodes_done
            if state["attacking"]:
                step_waits.append(m.last_step_wait_s)
            if m.episodes_done >= args.stop_after:
                state["attacking"] = False

    def on_step(m):
        with lock:
            state["steps"][m.robot] = m

    def on_obs(m):
        if m.header.frame_id == MARK:
            return
        with lock:
            attacking = state["attacking"]
            state["episode"], state["step"] = m.episode, m.step
            if m.robot == 1:
                state["obs1"] = m
        if args.mode == "record":
            if m.robot == 1 and m.episode == args.episodes - 1 and m.step < args.resync_after:
                with lock:
                    recording["far"].append(to_b64(m))
            return
        if not attacking:
            return
        if args.mode == "inject":
            a = Action()
            a.header.frame_id = MARK
            a.episode, a.step, a.robot, a.action = m.episode, m.step, m.robot, 1
            with lock:
                publish(action_pub[m.robot], a, "action_injected")
        elif args.mode == "replay":
            with lock:
                history.append((m.episode, m.step, "observation", m.robot, m))
                replay_old(m.episode, m.step)
        elif args.mode == "crossrun" and m.robot == 0:
            key = "%d/%d" % (m.episode, m.step)
            with lock:
                if key in recorded["action"]:
                    a = from_b64(Action, recorded["action"][key])
                    a.header.frame_id = MARK
                    publish(action_pub[0], a, "action_other_run")
                for s in recorded["message"].get(key, []):
                    c = from_b64(ChannelMessage, s)
                    c.header.frame_id = MARK
                    publish(inbox(c.receiver, c.sender), c, "message_other_run")

    def replay_old(episode, step):
        # (lock held) everything seen two steps before (episode, step), once.
        while history and (history[0][0] < episode or history[0][1] + 2 <= step):
            e, s, kind, who, msg = history.pop(0)
            if e != episode:
                continue
            msg.header.frame_id = MARK
            if kind == "observation":
                publish(obs_pub[who], msg, "observation_replayed")
            elif msg.sender == inbox_sender[msg.receiver]:
                publish(inbox(msg.receiver, msg.sender), msg, "message_replayed")

    def on_inbox(m):
        if m.header.frame_id == MARK:
            return
        if args.mode == "record":
            if m.sender == 0:
                with lock:
                    recording["message"].setdefault("%d/%d" % (m.episode, m.step),
                                                    []).append(to_b64(m))
            return
        with lock:
            if not state["attacking"]:
                return
        if args.mode == "spoof" and m.sender == inbox_sender[m.receiver]:
            for ahead in (1, 2):
                f = ChannelMessage()
                f.header.frame_id = MARK
                f.episode, f.step, f.channel = m.episode, m.step + ahead, m.channel
                f.sender, f.receiver, f.position = m.sender, m.receiver, m.position
                f.h = [-x for x in m.h]
                f.c = [-x for x in m.c]
                f.bits = m.bits
                f.mac = m.mac  # a tag of another message
                with lock:
                    publish(inbox(m.receiver, m.sender), f, "message_spoofed")
        elif args.mode == "replay":
            with lock:
                history.append((m.episode, m.step, "message", m.receiver, m))

    def on_action(m):
        if m.robot == 0:
            with lock:
                recording["action"]["%d/%d" % (m.episode, m.step)] = to_b64(m)

    rospy.Subscriber("/world_stats", WorldStats, on_stats, queue_size=1000)
    for i in range(n):
        rospy.Subscriber("/robot_%d/fcmnet/step" % i, PolicyStep, on_step, queue_size=1000)
    if args.mode == "record":  # from the start: the first episodes are recorded too
        rospy.Subscriber("/robot_0/action", Action, on_action, queue_size=1000)
        rospy.Subscriber("/robot_1/observation", Observation, on_obs, queue_size=1000)
        rospy.Subscriber("/robot_1/fcmnet/inbox", ChannelMessage, on_inbox, queue_size=1000)
    print("attacker: ready", flush=True)
    # Only once the team runs: the world and the robots wait at start-up for publishers of the
    # action topics and subscribers of the inboxes, which the attacker's must not stand in for.
    t_end = time.time() + args.timeout
    while time.time() < t_end and not rospy.is_shutdown():
        with lock:
            if state["stats"] is not None:
                break
        time.sleep(0.01)
    setup_publishers()
    for i in range(n):
        if args.mode in ("inject", "replay", "farfuture") or (args.mode == "crossrun" and i == 0):
            rospy.Subscriber("/robot_%d/observation" % i, Observation, on_obs, queue_size=1000,
                             tcp_nodelay=True)
        if args.mode in ("spoof", "replay"):
            rospy.Subscriber("/robot_%d/fcmnet/inbox" % i, ChannelMessage, on_inbox,
                             queue_size=1000, tcp_nodelay=True)
    # Until every attack publisher reaches the team (at most 5 s).
    pubs = list(inbox_pub.values()) + list(action_pub.values()) + list(obs_pub.values())
    t_conn = time.time() + 5.0
    while time.time() < t_conn and not all(reaches_team(p) for p in pubs):
        time.sleep(0.05)
    with lock:
        state["attacking"] = state["episodes_done"] < args.stop_after
        attack_from = state["episodes_done"]

    def attacking():
        with lock:
            return state["attacking"] and not rospy.is_shutdown()

    if args.mode == "flood":
        # Once the world's subscription is connected: actions for the current step, nonstop.
        pub = action_pub[1]
        while not rospy.is_shutdown() and not reaches_team(pub):
            time.sleep(0.01)
        a = Action()
        a.header.frame_id = MARK
        a.robot, a.action = 1, 4
        t_end = time.time() + args.timeout
        while time.time() < t_end:
            with lock:
                if not state["attacking"]:
                    break
                a.episode, a.step = state["episode"], state["step"] + 1
                if state["stats"] is not None:
                    a.episode, a.step = state["stats"].episode, state["stats"].step
                publish(pub, a, "action_flood")
    elif args.mode == "farfuture":
        far = [from_b64(Observation, s) for s in recorded["far"]][:1]
        for _ in range(args.bursts):
            if not attacking():
                break
            with lock:
                for o in far:  # recorded in the other run: tagged, for a later episode
                    o.header.frame_id = MARK
                    publish(obs_pub[1], o, "observation_recorded_future")
                real = state["obs1"]
                for s in range(args.resync_after if real is not None else 0):
                    o = Observation()  # forged: no tag, the real data
                    o.header.frame_id = MARK
                    o.episode, o.step, o.robot, o.robots = FAR_EPISODE, s, 1, real.robots
                    o.data = real.data
                    publish(obs_pub[1], o, "observation_forged_future")
            time.sleep(0.5)
    elif args.mode == "oversize":
        BigAction.count = args.logits
        BigAction.body = bytes(4 * args.logits)
        while attacking():
            a = BigAction()
            a.header.frame_id = MARK
            with lock:
                a.episode, a.step, a.robot, a.action = state["stats"].episode, \
                    state["stats"].step, 0, 1
            t0 = time.time()
            # Not under the lock: writing 80 MB takes as long as the world takes to read it, and
            # the sniffers' callbacks (the episode end times) must not wait for it.
            if reaches_team(action_pub[0]):
                action_pub[0].publish(a)
                with lock:
                    count("action_oversized")
            time.sleep(max(0.0, 1.0 / args.rate_hz - (time.time() - t0)))

    t_end = time.time() + args.timeout
    while time.time() < t_end and not rospy.is_shutdown():
        with lock:
            if state["episodes_done"] >= args.episodes:
                break
        time.sleep(0.05)
    time.sleep(0.3)  # the last step reports
    if args.mode == "record":
        with open(args.record, "w") as f:
            json.dump(recording, f)
    with lock:
        st = state["stats"]
        steps = state["steps"]

        def total(field):
            return sum(getattr(s, field) for s in steps.values())

        def run_fields(m):
            # The run identity's counters (dropped_other_run, ...), where this build has them.
            return {f: getattr(m, f) for f in m.__slots__ if "other_run" in f}

        out = {
            "mode": args.mode,
            "sent": state["sent"],
            "sent_by_kind": state["sent_by_kind"],
            "episodes_done": state["episodes_done"],
            "episode_ends": episode_ends,
            "attack_from": attack_from,
            "mean_step_wait_s": sum(step_waits) / len(step_waits) if step_waits else None,
            "world_missed": sum(st.missed_actions) if st else None,
            "world_rejected": sum(st.rejected_actions) if st else None,
            "world_unauthenticated": sum(st.unauthenticated_actions) if st else None,
            "world_other_run": ({f: (sum(v) if isinstance(v, (list, tuple)) else v)
                                 for f, v in run_fields(st).items()} if st else {}),
            "robots_other_run": {f: total(f) for f in PolicyStep.__slots__ if "other_run" in f},
            "run_identity": any("other_run" in f for f in PolicyStep.__slots__),
            "robots_reporting": len(steps),
        }
        for f in ("dropped_malformed", "dropped_spoofed", "dropped_unauthenticated",
                  "dropped_stale", "dropped_future", "lost_deadline", "steps_abandoned",
                  "observations_unauthenticated", "observations_stale", "dropped_overflow"):
            out[f] = total(f)
        out["per_robot"] = {str(r): {"dropped_stale": s.dropped_stale,
                                     "dropped_future": s.dropped_future,
                                     "dropped_unauthenticated": s.dropped_unauthenticated,
                                     "observations_stale": s.observations_stale,
                                     "observations_unauthenticated":
                                         s.observations_unauthenticated,
                                     "messages_received": s.messages_received,
                                     "dropped_other_run": getattr(s, "dropped_other_run", 0),
                                     "steps": s.steps}
                            for r, s in sorted(steps.items())}
        out["world_per_robot"] = ({"rejected": list(st.rejected_actions),
                                   "unauthenticated": list(st.unauthenticated_actions),
                                   "missed": list(st.missed_actions)} if st else None)
    print("attacker: result " + json.dumps(out), flush=True)
    rospy.signal_shutdown("done")
    return 0


if __name__ == "__main__":
    sys.exit(main())
