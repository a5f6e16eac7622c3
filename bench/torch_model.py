#!/usr/bin/python3
"""FCMNet actor + critic in PyTorch, the comparison point of bench/run (docs/design.md §2, §7).

Same shapes as fcmnet's model: n robots (default 5), observation 4 + 2(n-1), critic state 6 + 6n,
H = 64, actor encoder 128, critic encoder 256, 5 actions / 1 value. Channel k is the chain over
all robots except k in ascending index, then k; the first cell of a chain starts from zero (no
W_hh·h there); the self-memory cell takes the previous (h, c); the head sees (n+1)·64 features.
Written the way a careful user would: the n channel cells of one chain position as one batched
matmul (torch.baddbmm over channel-stacked weights; no slicing of one big gate tensor, whose
slice/index backward would allocate and zero a full-size gradient per slice), nn.LSTMCell for the
self-memory, float32, no autograd in the team step (torch.inference_mode).

Timed, with `--threads` intra-op threads (torch.set_num_threads):
  update:   forward + backward + Adam (eps 1e-5) of actor and critic on one minibatch of 4096
            samples x n robots (the head gradient is a fixed random tensor, as in bench_model);
  team:     one team step, n robots, actor only, batch 1 (inference);
  gemm:     sgemm (torch.mm, the BLAS) at 20480 x 192 | 320 x 256, best of the repeats.
Prints `RESULT <key> <value>` lines (seconds / microseconds / GFLOP/s) for bench/run, medians over repeats.

Tuning (set by bench/run; a careful user does the same): Debian's python3-torch with OpenBLAS's
OpenMP build selected as libblas.so.3 (update-alternatives), OPENBLAS_CORETYPE for the CPU's ISA,
GLIBC_TUNABLES=glibc.malloc.hugetlb=1.

  /usr/bin/python3 bench/torch_model.py --threads 2 [--robots 5] [--batch 4096] [--reps 5]
                                        [--team-reps 2000] [--what update,team]
"""
import argparse
import statistics
import sys
import time

import torch
import torch.nn as nn


def chains(n):
    """chain[k][p] = robot at position p of channel k (reference order)."""
    return [[r for r in range(n) if r != k] + [k] for k in range(n)]


class FcmNet(nn.Module):
    def __init__(self, n, in_dim, embed, hidden, out):
        super().__init__()
        self.n, self.h = n, hidden
        g = 4 * hidden
        self.encoder = nn.Linear(in_dim, embed)
        # Channel cells, stacked over k for one batched matmul per chain position (transposed:
        # x @ w_ih[k]); b_hh folded into one bias per cell (the same function and gradient).
        self.w_ih = nn.Parameter(torch.empty(n, embed, g))
        self.w_hh = nn.Parameter(torch.empty(n, hidden, g))
        self.bias = nn.Parameter(torch.zeros(n, 1, g))
        self.memory = nn.LSTMCell(embed, hidden)
        self.head = nn.Linear((n + 1) * hidden, out)
        for lin in (self.encoder, self.head):
            nn.init.orthogonal_(lin.weight)
            nn.init.zeros_(lin.bias)
        for w in (self.w_ih, self.w_hh):
            nn.init.uniform_(w, -hidden ** -0.5, hidden ** -0.5)
        with torch.no_grad():
            self.bias.view(n, 4, hidden)[:, 1, :] = 1.0  # forget gate (b_ih 1, b_hh 0)
            self.memory.bias_ih.zero_()
            self.memory.bias_ih[hidden:2 * hidden] = 1.0
            self.memory.bias_hh.zero_()
        ch = torch.tensor(chains(n))  # [k][p]
        pos = torch.empty(n, n, dtype=torch.long)  # pos[i][k] = position of robot i in channel k
        for k in range(n):
            for p in range(n):
                pos[ch[k, p], k] = p
        self.register_buffer("chain", ch, persistent=False)
        self.register_buffer("pos", pos, persistent=False)
        self.register_buffer("ks", torch.arange(n), persistent=False)

    @staticmethod
    def cell(gates, c):
        i, f, g, o = gates.chunk(4, dim=-1)
        c2 = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g) if c is not None \
            else torch.sigmoid(i) * torch.tanh(g)
        return torch.sigmoid(o) * torch.tanh(c2), c2

    def forward(self, inp, mem_h, mem_c):
        """inp [B][n][in], mem_h/mem_c [B][n][H] -> head [B][n][out], new memory (h, c)."""
        B, n, H = inp.shape[0], self.n, self.h
        x = torch.tanh(self.encoder(inp))  # [B][n][E]
        xt = x.transpose(0, 1)  # [n][B][E] (a view)
        hs = []
        h = c = None
        for p in range(n):
            xs = xt[self.chain[:, p]]  # [k][B][E]: the robot at position p of every channel
            g = torch.baddbmm(self.bias, xs, self.w_ih)
            if p > 0:
                g = torch.baddbmm(g, h, self.w_hh)  # the first cell starts from zero: no W_hh·h
            h, c = self.cell(g, c)
            hs.append(h)
        hs = torch.stack(hs)  # [p][k][B][H]
        chan = hs[self.pos, self.ks]  # [i][k][B][H]
        chan = chan.permute(2, 0, 1, 3).reshape(B, n, n * H)
        mh, mc = self.memory(x.reshape(B * n, -1), (mem_h.reshape(B * n, H), mem_c.reshape(B * n, H)))
        mh, mc = mh.view(B, n, H), mc.view(B, n, H)
        return self.head(torch.cat([chan, mh], dim=-1)), mh, mc


def median_time(fn, reps):
    fn()  # warm-up
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), min(ts)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--robots", type=int, default=5)
    ap.add_argument("--batch", type=int, default=4096)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--team-reps", type=int, default=2000)
    ap.add_argument("--what", default="update,team")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    n, H = a.robots, 64
    obs_dim, state_dim = 4 + 2 * (n - 1), 6 + 6 * n
    actor = FcmNet(n, obs_dim, 128, H, 5)
    critic = FcmNet(n, state_dim, 256, H, 1)
    what = a.what.split(",")
    blas = sorted({l.split()[-1] for l in open("/proc/self/maps") if "blas" in l.lower()})
    print(f"INFO torch {torch.__version__} threads {torch.get_num_threads()} n={n} "
          f"blas {','.join(blas) or 'none'}")

    if "update" in what:
        B = a.batch
        obs, st = torch.rand(B, n, obs_dim) * 2 - 1, torch.rand(B, n, state_dim) * 2 - 1
        mh, mc = torch.rand(B, n, H) * 2 - 1, torch.rand(B, n, H) * 2 - 1
        dl, dv = torch.rand(B, n, 5) * 2 - 1, torch.rand(B, n, 1) * 2 - 1
        opt_a = torch.optim.Adam(actor.parameters(), lr=4e-4, eps=1e-5)
        opt_c = torch.optim.Adam(critic.parameters(), lr=4e-4, eps=1e-5)

        def update():
            opt_a.zero_grad(set_to_none=True)
            opt_c.zero_grad(set_to_none=True)
            logits, _, _ = actor(obs, mh, mc)
            values, _, _ = critic(st, mh, mc)
            ((logits * dl).sum() + (values * dv).sum()).backward()
            opt_a.step()
            opt_c.step()

        med, best = median_time(update, a.reps)
        print(f"RESULT torch_update_s {med:.6f}")
        print(f"RESULT torch_update_best_s {best:.6f}")

    if "gemm" in what:
        # The tuned BLAS's sgemm at the batched forward's two largest product shapes (rows =
        # minibatch 4096 x 5 robots, K = 192 | 320 gate inputs, N = 256 gates): bench/run's FLOP
        # limit of the training loop divides by this rate.
        rates = []
        for m, k, nn in ((20480, 192, 256), (20480, 320, 256)):
            x, w = torch.rand(m, k), torch.rand(k, nn)
            y = torch.empty(m, nn)
            _, best = median_time(lambda: torch.mm(x, w, out=y), max(a.reps, 5))
            rates.append(2.0 * m * k * nn / best / 1e9)
        print(f"RESULT torch_sgemm_gflops {statistics.mean(rates):.2f}")

    if "team" in what:
        o = torch.rand(1, n, obs_dim) * 2 - 1
        h, c = torch.zeros(1, n, H), torch.zeros(1, n, H)
        ts, tc = [], []
        block = 50  # steps per timed block, as bench_model (clock reads are system calls here)
        with torch.inference_mode():
            for i in range((a.team_reps + 100) // block):
                t0, c0 = time.perf_counter(), time.thread_time()
                for _ in range(block):
                    logits, h, c = actor(o, h, c)
                    _ = logits.argmax(-1)
                c1, t1 = time.thread_time(), time.perf_counter()
                if i > 0:  # the first block warms up
                    ts.append((t1 - t0) / block)
                    tc.append((c1 - c0) / block)
        # thread CPU (as bench_model's team row: time spent waiting for a core does not count)
        print(f"RESULT torch_team_us {statistics.median(tc) * 1e6:.2f}")
        print(f"RESULT torch_team_wall_us {statistics.median(ts) * 1e6:.2f}")


if __name__ == "__main__":
    main()
