#!/usr/bin/env python3
"""An attacker on a team's ROS graph (test/attack/README.md): one node that sniffs the team's
topics and attacks it in one of these ways, then prints what it sent and what the team counted
(one JSON line on stdout).

  none     only watches (the clean run)
  spoof    caller-id spoofing: for every channel message it sees, forged copies (negated h and c)
           for the next two steps, published from a rospy Publisher whose connection header says
           callerid = the real sender's node (/robot_<j>/policy)
  inject   action injection: for every observation, an action for that robot and step (always
           action 1), with the robot's caller id
  flood    a flood of robot 1's action topic: actions for the current step as fast as it can
  replay   every observation and channel message it saw, published again two steps later with
           the original publisher's caller id

It attacks until the world has finished `--stop-after` episodes, so that the team counts every
attack message before the world stops (after `--episodes`).
"""
import argparse
import json
import sys
import threading
import time

import rospy

from fcmnet.msg import Action, ChannelMessage, Observation, PolicyStep, WorldStats

MARK = "attack"  # header.frame_id of what this node publishes: its own sniffers skip it


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("mode", choices=["none", "spoof", "inject", "flood", "replay"])
    ap.add_argument("--robots", type=int, default=5)
    ap.add_argument("--episodes", type=int, required=True)
    ap.add_argument("--stop-after", type=int, required=True)
    ap.add_argument("--timeout", type=float, default=120.0)
    ap.add_argument("--peer-callerid", default="/robot_%d/policy",
                    help="the caller id a robot's channel messages come from (%%d: the robot); "
                         "/world for team_node (single_process:=true)")
    args = ap.parse_args(rospy.myargv()[1:])
    n = args.robots
    rospy.init_node("attacker", disable_signals=True)

    lock = threading.Lock()
    state = {"episodes_done": 0, "stats": None, "steps": {}, "sent": 0, "attacking": False,
             "episode": 0, "step": 0, "sent_by_kind": {}}
    history = []  # (episode, step, kind, topic, msg) for replay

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
        if args.mode in ("inject", "flood"):
            for i in range(n):
                action_pub[i] = rospy.Publisher("/robot_%d/action" % i, Action, queue_size=None,
                                                tcp_nodelay=True,
                                                headers={"callerid": "/robot_%d/policy" % i})
        if args.mode == "replay":
            for i in range(n):
                obs_pub[i] = rospy.Publisher("/robot_%d/observation" % i, Observation,
                                             queue_size=None, tcp_nodelay=True,
                                             headers={"callerid": "/world"})
        if args.mode in ("spoof", "replay"):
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
            state["episodes_done"] = m.episodes_done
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

    rospy.Subscriber("/world_stats", WorldStats, on_stats, queue_size=1000)
    for i in range(n):
        rospy.Subscriber("/robot_%d/fcmnet/step" % i, PolicyStep, on_step, queue_size=1000)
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
        if args.mode in ("inject", "replay"):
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

    t_end = time.time() + args.timeout
    while time.time() < t_end and not rospy.is_shutdown():
        with lock:
            if state["episodes_done"] >= args.episodes:
                break
        time.sleep(0.05)
    time.sleep(0.3)  # the last step reports
    with lock:
        st = state["stats"]
        steps = state["steps"]

        def total(field):
            return sum(getattr(s, field) for s in steps.values())

        out = {
            "mode": args.mode,
            "sent": state["sent"],
            "sent_by_kind": state["sent_by_kind"],
            "episodes_done": state["episodes_done"],
            "world_missed": sum(st.missed_actions) if st else None,
            "world_rejected": sum(st.rejected_actions) if st else None,
            "world_unauthenticated": sum(st.unauthenticated_actions) if st else None,
            "robots_reporting": len(steps),
        }
        for f in ("dropped_malformed", "dropped_spoofed", "dropped_unauthenticated",
                  "dropped_stale", "dropped_future", "lost_deadline", "steps_abandoned",
                  "observations_unauthenticated", "observations_stale", "dropped_overflow"):
            out[f] = total(f)
        out["per_robot"] = {str(r): {"dropped_stale": s.dropped_stale,
                                     "observations_stale": s.observations_stale,
                                     "messages_received": s.messages_received,
                                     "steps": s.steps}
                            for r, s in sorted(steps.items())}
    print("attacker: result " + json.dumps(out), flush=True)
    rospy.signal_shutdown("done")
    return 0


if __name__ == "__main__":
    sys.exit(main())
