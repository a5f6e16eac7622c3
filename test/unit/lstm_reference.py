#!/usr/bin/env python3
"""Independent plain-Python reference of one LSTM cell step (PyTorch gate order i, f, g, o).

Prints h' and c' for the fixed inputs below; test_model_weights.cpp (NnLstmReference) pastes these
values. Run: python3 test/unit/lstm_reference.py
"""
import math

H, I = 3, 4


def w_ih(r, c):
    return 0.1 * math.sin(1.3 * r + 0.7 * c + 0.2)


def w_hh(r, c):
    return 0.2 * math.cos(0.9 * r - 1.1 * c + 0.4)


def b_ih(r):
    return 0.05 * r - 0.3


def b_hh(r):
    return -0.02 * r + 0.1


x = [0.5, -1.0, 0.25, 2.0]
h = [0.1, -0.2, 0.3]
c = [-0.5, 0.4, 0.9]
sig = lambda v: 1.0 / (1.0 + math.exp(-v))
pre = [sum(w_ih(r, k) * x[k] for k in range(I)) + b_ih(r) +
       sum(w_hh(r, k) * h[k] for k in range(H)) + b_hh(r) for r in range(4 * H)]
i = [sig(v) for v in pre[0:H]]
f = [sig(v) for v in pre[H:2 * H]]
g = [math.tanh(v) for v in pre[2 * H:3 * H]]
o = [sig(v) for v in pre[3 * H:4 * H]]
c2 = [f[j] * c[j] + i[j] * g[j] for j in range(H)]
h2 = [o[j] * math.tanh(c2[j]) for j in range(H)]
print("h'", ", ".join("%.15g" % v for v in h2))
print("c'", ", ".join("%.15g" % v for v in c2))
