"""The Python overhead of a control step, above the Rust step itself, is under 5 µs.

Measured as CPU time of this thread (`time.thread_time`, so that other processes on a
shared machine do not inflate it) for `n` calls of `Controller.step` from a Python loop,
minus the same for `Controller.benchmark_step(n, ...)`, which runs the library's step `n`
times in a Rust loop on the same inputs; the best of several interleaved rounds.

Recorded (paper controller, N = 3, 2-core shared machine, abi3 release build, CPython
3.11, numpy 2.4): Rust step ≈ 2.1 µs; above it, `step(theta, theta_dot, target)` from
Python ≈ 1.5 µs, `step(...).tau` ≈ 1.8 µs, `torque(theta, theta_dot, target)` ≈ 1.3 µs
(runs spread by about ±0.3 µs).
"""

import time

import numpy as np

import flexbase

LIMIT = 5e-6  # s
N = 20000
ROUNDS = 7


def per_call(f, n=N):
    start = time.thread_time()
    for _ in range(n):
        f()
    return (time.thread_time() - start) / n


def test_step_overhead_below_5_us(record_property):
    c = flexbase.Controller("paper")
    theta = np.array(flexbase.PAPER_INITIAL_POSTURE)
    theta_dot = np.array([0.1, -0.2, 0.3])
    target = c.default_target + [0.5, 0.0, 0.0]
    rust, step, step_tau, torque = [], [], [], []
    for _ in range(ROUNDS):
        rust.append(per_call(lambda: c.benchmark_step(N, theta, theta_dot, target, warmup=0), n=1) / N)
        step.append(per_call(lambda: c.step(theta, theta_dot, target)))
        step_tau.append(per_call(lambda: c.step(theta, theta_dot, target).tau))
        torque.append(per_call(lambda: c.torque(theta, theta_dot, target)))
    r = min(rust)
    overhead = {"step": min(step) - r, "step_tau": min(step_tau) - r, "torque": min(torque) - r}
    report = f"Rust step {r * 1e6:.2f} µs; overhead " + ", ".join(f"{k} {v * 1e6:.2f} µs" for k, v in overhead.items())
    print(report)
    record_property("overhead", report)
    assert overhead["step"] < LIMIT, report
    assert overhead["step_tau"] < LIMIT, report
    assert overhead["torque"] < LIMIT, report
