#!/usr/bin/python3
"""Builds bench/run's table from its raw outputs (RESULT lines, the training run's metrics.csv).

Every ratio is computed inside one round (ours and PyTorch's measured back to back) and the table
shows the median over rounds with the range. Writes a Markdown table and a gnuplot PNG of the
team-size scaling.
"""
import argparse
import csv
import glob
import os
import re
import statistics
import subprocess
import sys


def results(path):
    out = {}
    if not os.path.exists(path):
        return out
    for line in open(path):
        m = re.match(r"RESULT (\S+) (\S+)", line)
        if m:
            out[m.group(1)] = float(m.group(2))
    return out


def rounds(raw, prefix):
    files = sorted(glob.glob(os.path.join(raw, prefix + "_*.txt")),
                   key=lambda p: int(re.search(r"_(\d+)\.txt$", p).group(1)))
    return [results(f) for f in files]


def med(vals, fmt="{:.2f}"):
    vals = [v for v in vals if v is not None]
    if not vals:
        return "n/a"
    m = statistics.median(vals)
    if len(vals) == 1:
        return fmt.format(m)
    return f"{fmt.format(m)} [{fmt.format(min(vals))}-{fmt.format(max(vals))}]"


def get(d, k):
    return d.get(k) if d else None


def ratio(a, b):
    return a / b if a is not None and b not in (None, 0) else None


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--raw", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--plot", required=True)
    a = ap.parse_args()
    raw = a.raw
    model = rounds(raw, "model")
    t1 = rounds(raw, "torch1")
    t2 = rounds(raw, "torch2")
    R = len(model)
    pad = lambda l: l + [{}] * (R - len(l))
    t1, t2 = pad(t1), pad(t2)
    up0 = open(os.path.join(raw, "uptime_start.txt")).read().strip()
    up1 = open(os.path.join(raw, "uptime_end.txt")).read().strip()
    mpath = os.path.join(raw, "machine.txt")
    machine = open(mpath).read().strip() if os.path.exists(mpath) else "cpu: not recorded"
    load = lambda s: s.split("load average:")[-1].strip()

    rows = []  # (what, measured, ratio, target)

    def col(f):
        return [f(m, x, y) for m, x, y in zip(model, t1, t2)]

    r1 = col(lambda m, x, y: get(m, "roofline_1t_gflops"))
    r2 = col(lambda m, x, y: get(m, "roofline_2t_gflops"))
    rows.append(("GEMM roofline, 1 thread (Eigen, 20480x192\\|320x256)", med(r1, "{:.1f}") + " GFLOP/s",
                 "-", "ref ~108"))
    rows.append(("GEMM roofline, 2 threads", med(r2, "{:.1f}") + " GFLOP/s",
                 med(col(lambda m, x, y: ratio(get(m, "roofline_2t_gflops"),
                                                get(m, "roofline_1t_gflops")))) + "x of 1 thread",
                 "ref ~185"))
    for t in (1, 2):
        g = col(lambda m, x, y: get(m, f"fwdbwd_{t}t_gflops"))
        e = col(lambda m, x, y: ratio(get(m, f"fwdbwd_{t}t_gflops"),
                                      get(m, f"fwdbwd_{t}t_roofline_here")))
        rows.append((f"batched fwd+bwd, minibatch 4096x5, {t} thread{'s' if t > 1 else ''}: "
                     "GFLOP/s / roofline (re-measured between runs)",
                     med(g, "{:.1f}") + " GFLOP/s", med(e), ">= 0.90" if t == 2 else "-"))
        o = col(lambda m, x, y: get(m, f"ours_roofline_{t}t_gflops"))
        eb = col(lambda m, x, y: ratio(get(m, f"fwdbwd_{t}t_gflops"),
                                       get(m, f"fwdbwd_{t}t_best_roofline_here")))
        rows.append((f"  the same against the faster of Eigen's GEMM and our own kernel "
                     f"(gemmSmallT, {t} thread{'s' if t > 1 else ''}) at those shapes",
                     "our kernel " + med(o, "{:.1f}") + " GFLOP/s", med(eb), "-"))
    for t, tt in ((1, t1), (2, t2)):
        ours = col(lambda m, x, y: get(m, f"update_{t}t_s"))
        theirs = [get(d, "torch_update_best_s") for d in tt]  # best of runs, as bench_model
        rr = [ratio(o, p) for o, p in zip(ours, theirs)]
        rows.append((f"fwd+bwd+Adam of one minibatch, {t} thread{'s' if t > 1 else ''}: "
                     "ours / PyTorch (best of the runs in each round)",
                     f"ours {med([v * 1e3 if v else None for v in ours], '{:.0f}')} ms, "
                     f"PyTorch {med([v * 1e3 if v else None for v in theirs], '{:.0f}')} ms",
                     med(rr), "< 1"))
    # The same at the recipes' own minibatch (bench/run's modelmb_* / torchmb*_* files).
    mbm = rounds(raw, "modelmb")
    mb1, mb2 = pad(rounds(raw, "torchmb1"))[:len(mbm)], pad(rounds(raw, "torchmb2"))[:len(mbm)]
    mbm_b = next((int(m_.group(1)) for f in sorted(glob.glob(os.path.join(raw, "modelmb_*.txt")))
                  for m_ in [re.search(r"minibatch (\d+) x", open(f).read())] if m_), None)
    for t, tt in ((1, mb1), (2, mb2)):
        if not mbm:
            break
        ours = [get(m, f"update_{t}t_s") for m in mbm]
        theirs = [get(d, "torch_update_best_s") for d in tt] + [None] * (len(mbm) - len(tt))
        g = [get(m, f"fwdbwd_{t}t_gflops") for m in mbm]
        rows.append((f"fwd+bwd+Adam at the recipes' minibatch {mbm_b}x5, {t} thread"
                     f"{'s' if t > 1 else ''}: ours / PyTorch (fwd+bwd {med(g, '{:.1f}')} GFLOP/s)",
                     f"ours {med([v * 1e3 if v else None for v in ours], '{:.0f}')} ms, "
                     f"PyTorch {med([v * 1e3 if v else None for v in theirs], '{:.0f}')} ms",
                     med([ratio(o, p) for o, p in zip(ours, theirs)]), "< 1"))
    team = col(lambda m, x, y: get(m, "team_cpu_us"))
    teamw = col(lambda m, x, y: get(m, "team_wall_us"))
    tteam = [get(d, "torch_team_us") for d in t1]
    rows.append(("team step n=5 (actor, batch 1): ours thread CPU (wall) / 30 us target",
                 f"{med(team)} us ({med(teamw)} us wall)",
                 med([ratio(v, 30.0) for v in team]), "<= 1"))
    tteamw = [get(d, "torch_team_wall_us") for d in t1]
    rows.append(("team step: PyTorch (1 thread, inference_mode) / ours, thread CPU (wall)",
                 f"PyTorch {med(tteam, '{:.0f}')} us ({med(tteamw, '{:.0f}')} us wall)",
                 med([ratio(p, o) for p, o in zip(tteam, team)], "{:.1f}") + "x (" +
                 med([ratio(p, o) for p, o in zip(tteamw, teamw)], "{:.1f}") + "x wall)",
                 ">= 8x"))
    team2 = col(lambda m, x, y: get(m, "team2_wall_us"))
    tteam2w = [get(d, "torch_team_wall_us") for d in t2]
    rows.append(("team step n=5, 2 threads (cells split over two cores): ours wall / 30 us target",
                 f"{med(team2)} us wall", med([ratio(v, 30.0) for v in team2]), "<= 1"))
    rows.append(("team step, 2 threads: PyTorch (2 threads) / ours, wall",
                 f"PyTorch {med(tteam2w, '{:.0f}')} us wall",
                 med([ratio(p, o) for p, o in zip(tteam2w, team2)], "{:.1f}") + "x", ">= 8x"))
    floor = col(lambda m, x, y: ratio(get(m, "team_mflop"), get(m, "small_roofline_gflops")))
    floor = [f * 1e3 if f is not None else None for f in floor]
    rows.append(("team step: FLOPs at the single-sample roofline (5x128->1536 GEMM) / ours",
                 f"floor {med(floor)} us", med([ratio(f, o) for f, o in zip(floor, team)]), "-"))
    rows.append(("per-robot step (RobotStep, one robot, thread CPU)",
                 med(col(lambda m, x, y: get(m, "robot_step_us"))) + " us", "-", "-"))

    # The loop's FLOP limit: its FLOPs per env step at the tuned BLAS's single-thread sgemm rate
    # (PyTorch's torch.mm on OpenBLAS at the model's shapes), times the threads.
    def model_median(key):
        vals = [v for v in (get(m, key) for m in model) if v]
        return statistics.median(vals) if vals else None

    fb, fw = model_median("fwdbwd_flop_per_sample"), model_median("fwd_flop_per_sample")
    blas = [v for v in (get(d, "torch_sgemm_gflops") for d in t1) if v]
    if blas:
        blas_rate, blas_what = statistics.median(blas), "OpenBLAS sgemm (torch.mm)"
    else:
        stand = [max(v for v in (get(m, "roofline_1t_gflops"), get(m, "ours_roofline_1t_gflops"))
                     if v) for m in model if get(m, "roofline_1t_gflops")]
        blas_rate = statistics.median(stand) if stand else None
        blas_what = "no PyTorch: the faster of Eigen's GEMM and our kernel"
    if blas_rate:
        rows.append(("sgemm at the model's shapes (20480x192\\|320x256), 1 thread: the FLOP "
                     "limit's rate", f"{blas_rate:.1f} GFLOP/s ({blas_what})",
                     med(col(lambda m, x, y: ratio(blas_rate, get(m, "roofline_1t_gflops")))) +
                     "x of Eigen's", "-"))
    repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    sc = results(os.path.join(raw, "scaling.txt"))  # bench_scaling: the rollout row, the scaling rows
    # bench_scaling's rollout row (n = 5, 16 arenas) at the loop's thread count: 2 threads in
    # scaling.txt, 1 in scaling_t1.txt.
    rollout5 = {"2": sc.get("scaling_5_rollout_us"),
                "1": results(os.path.join(raw, "scaling_t1.txt")).get("scaling_5_rollout_us")}

    # Training loops: every recipe bench/run trained, at 1 and 2 threads (train_<recipe>_t<T>_metrics.csv).
    for mpath in sorted(glob.glob(os.path.join(raw, "train_*_t*_metrics.csv"))):
        tag = os.path.basename(mpath)[len("train_"):-len("_metrics.csv")]
        recipe, threads = tag.rsplit("_t", 1)
        recs = list(csv.DictReader(open(mpath)))
        if not recs:
            continue
        f = lambda k: sum(float(r[k]) for r in recs)
        steps = float(recs[-1]["env_steps"])
        tot, col_s, learn, arena = f("update_seconds"), f("collect_seconds"), f("learn_seconds"), \
            f("arena_seconds")
        infer = col_s - arena
        other = tot - col_s - learn
        T = steps / 16.0 / len(recs)  # rollout steps per update (16 arenas)
        m_size = re.match(r"(\w+?)_n(\d+)(_ncritic)?$", recipe)
        what = (f"{m_size.group(1)}.yaml, n = {m_size.group(2)}, "
                f"{'per-robot critic' if m_size.group(3) else 'FCMNet critic'}" if m_size
                else f"{recipe}.yaml")
        rows.append((f"training loop ({what}, {threads} thread(s), {len(recs)} update(s), "
                     f"{int(steps)} env steps): env steps/s",
                     f"{steps / tot:.0f} steps/s",
                     f"arena {arena / tot:.2f}, rollout inference {infer / tot:.2f}, "
                     f"update {learn / tot:.2f}, other {other / tot:.2f} (of wall)", "-"))
        rows.append(("  split in steps/s of each phase alone",
                     f"arena {steps / arena:.0f}, rollout inference {steps / infer:.0f}, "
                     f"update {steps / learn:.0f}", "-", "-"))
        per_step_ms = infer / (T * len(recs)) * 1e3
        ro = None if m_size else rollout5.get(threads)  # bench_scaling's row is n = 5
        rows.append(("  rollout inference per step, 16 arenas (actor + critic + sampling + labels) "
                     f"/ bench_scaling's rollout row (n=5, 16 arenas, actor + critic, {threads} "
                     "thread(s))", f"{per_step_ms:.3f} ms",
                     f"{per_step_ms * 1e3 / ro:.2f}" if ro else "-", "<= 1.2"))
        cfg_path = os.path.join(repo, "config", recipe + ".yaml")
        fb_row, fw_row = fb, fw
        size = re.match(r"(\w+?)_n(\d+)(_ncritic)?$", recipe)
        if size:  # a team-size row: its own config and its own FLOPs per sample
            cfg_path = os.path.join(repo, "config", size.group(1) + ".yaml")
            fl = results(os.path.join(raw, "flops_n%s%s.txt" % (size.group(2),
                                                                size.group(3) or "")))
            fb_row, fw_row = fl.get("fwdbwd_flop_per_sample"), fl.get("fwd_flop_per_sample")
        if fb_row and fw_row and blas_rate and os.path.exists(cfg_path):
            text = open(cfg_path).read()
            g = lambda k: int(re.search(r"^  " + k + r": (\d+)", text, re.M).group(1))
            samples = g("num_arenas") * g("rollout_steps")  # per update; epochs pass each once
            flop_step = (g("epochs") * fb_row + fw_row) * samples / (steps / len(recs))
            limit = blas_rate * 1e9 * int(threads) / flop_step
            rows.append((f"  FLOP limit: {flop_step / 1e6:.1f} MFLOP per env step ({g('epochs')} "
                         f"epochs fwd+bwd + the rollout's fwd, actor + critic) at {blas_rate:.0f} "
                         f"GFLOP/s x {threads} thread(s)", f"limit {limit:.0f} steps/s",
                         f"{steps / tot / limit:.2f} of the limit", ">= 0.8"))
        if recipe == "reference" and threads == "2":
            tt2 = [get(d, "torch_update_best_s") for d in t2]
            tt2 = [v for v in tt2 if v]
            if tt2:
                p = 64 * statistics.median(tt2)
                per = learn / len(recs)
                rows.append(("reference-recipe update (8x8 minibatches of 4096): our learn phase / "
                             "64 x PyTorch fwd+bwd+Adam (2 threads)",
                             f"ours {per:.1f} s, PyTorch >= {p:.1f} s", f"{per / p:.2f}", "< 1"))

    # Scaling.
    ts = results(os.path.join(raw, "torch_scaling.txt"))
    ns = sorted({int(m.group(1)) for k in sc for m in [re.match(r"scaling_(\d+)_team_us", k)] if m})
    base = sc.get("scaling_5_team_us")
    dat = os.path.join(raw, "scaling.dat")
    with open(dat, "w") as fdat:
        fdat.write("# n ours_team_us torch_team_us ours_rollout16_us\n")
        for n in ns:
            o = sc[f"scaling_{n}_team_us"]
            p = ts.get(f"torch_scaling_{n}_team_us")
            ro = sc.get(f"scaling_{n}_rollout_us", float("nan"))
            re_ = sc.get(f"scaling_{n}_rollout_eigen_us", float("nan"))
            rows.append((f"scaling n={n}: team step (thread CPU), / n=5; rollout 16 arenas "
                         "(packed weights; Eigen GEMM path)",
                         f"{o:.1f} us ({o / n:.2f} us/robot, {o / n / n:.2f} us/cell-row); "
                         f"rollout {ro:.0f} us (Eigen {re_:.0f} us)",
                         f"{o / base:.2f}" + (f"; PyTorch/ours {p / o:.1f}x" if p else "") +
                         f"; rollout packed/Eigen {ro / re_:.2f}",
                         "-"))
            fdat.write(f"{n} {o} {p if p else 'NaN'} {sc.get(f'scaling_{n}_rollout_us', 'NaN')}\n")
    if ns:
        gp = f"""set terminal pngcairo size 900,600
set output '{a.plot}'
set title 'fcmnet team step vs team size (actor, batch 1; load {load(up0)})'
set xlabel 'robots n'
set ylabel 'microseconds per team step'
set logscale y
set key bottom right
set grid
plot '{dat}' using 1:2 with linespoints lw 2 title 'fcmnet (thread CPU)', \\
     '{dat}' using 1:3 with linespoints lw 2 title 'PyTorch 1 thread', \\
     '{dat}' using 1:4 with linespoints lw 2 title 'fcmnet rollout, 16 arenas, actor+critic (wall)'
"""
        try:
            subprocess.run(["gnuplot"], input=gp.encode(), check=True)
        except (OSError, subprocess.CalledProcessError) as e:
            print(f"report: gnuplot failed: {e}", file=sys.stderr)

    lines = [f"# fcmnet bench/run ({R} round(s); ratios within a round, median [range])", "",
             f"- {machine}", f"- start: {up0}", f"- end:   {up1}",
             "- 2 shared cores: other processes ran alongside (the load above); compare within "
             "this table only.", "",
             "| what | measured | ratio | target |", "|---|---|---|---|"]
    for w, m, r, t in rows:
        lines.append(f"| {w} | {m} | {r} | {t} |")
    ros = os.path.join(os.path.dirname(a.out), "ros_latency.md")
    if os.path.exists(ros):
        lines += ["", "## ROS (from bench/bench_ros_latency, its own run: "
                  f"{os.path.basename(ros)})", "", open(ros).read().strip()]
    else:
        lines += ["", "ROS control step vs hop floor: run bench/bench_ros_latency "
                  "(writes bench/results/ros_latency.md, included here when present)."]
    text = "\n".join(lines) + "\n"
    open(a.out, "w").write(text)
    print(text)
    if ns:
        print(f"plot: {a.plot}")


if __name__ == "__main__":
    main()
