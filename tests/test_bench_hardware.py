"""The hardware benchmark's overrun attribution: the replay of the loop's fixed-rate schedule
against a brute-force simulation of that schedule (no timing measured here)."""

from __future__ import annotations

import numpy as np

from cablehaptics.bench.hardware import _replay

DT = 1e-3


def _loop(work, jitter):
    """Brute force: period k's slot is k dt; it wakes at max(slot, previous end) + jitter and
    works ``work[k]``; it overruns when it ends after the next slot. Returns the start
    latenesses and the overruns (the first period not counted)."""
    end, late, over = 0.0, [], 0
    for k, (w, j) in enumerate(zip(work, jitter, strict=True)):
        start = max(k * DT, end) + j
        late.append(start - k * DT)
        end = start + w
        if k and end > (k + 1) * DT:
            over += 1
    return np.array(late), over


def test_replay_reproduces_the_schedule_and_its_counterfactuals():
    rng = np.random.default_rng(3)
    n = 4000
    # mostly short periods with bursts of long ones (a loaded machine, a slow wire)
    wire = np.where(rng.random(n) < 0.05, rng.uniform(0.5e-3, 3e-3, n), rng.uniform(0, 3e-4, n))
    code = rng.uniform(2e-5, 6e-5, n)
    rest = rng.uniform(2e-5, 8e-5, n)
    jitter = rng.exponential(2e-5, n)
    work = wire + code + rest
    late, over = _loop(work, jitter)
    assert over > 100
    assert _replay(late, work, work, DT) == over
    for less in (code, wire, code + wire):
        _late, truth = _loop(work - less, jitter)
        assert _replay(late, work, work - less, DT) == truth
    assert _replay(late, work, work - wire, DT) < over


def test_overrun_episodes_and_the_code_s_share_against_brute_force():
    from cablehaptics.bench.hardware import _episodes, _replay_periods

    rng = np.random.default_rng(5)
    n = 3000
    wire = np.where(rng.random(n) < 0.03, rng.uniform(0.5e-3, 4e-3, n), rng.uniform(0, 3e-4, n))
    code = rng.uniform(1e-4, 4e-4, n)
    jitter = rng.exponential(3e-5, n)
    work = wire + code
    late, _ = _loop(work, jitter)

    def brute(w):  # the overrun periods of the brute-force schedule
        end, over = 0.0, np.zeros(n, dtype=bool)
        for k in range(n):
            start = max(k * DT, end) + jitter[k]
            end = start + w[k]
            over[k] = k > 0 and end > (k + 1) * DT
        return over

    np.testing.assert_array_equal(_replay_periods(late, work, work, DT), brute(work))
    free = brute(work - code)
    np.testing.assert_array_equal(_replay_periods(late, work, work - code, DT), free)
    over = brute(work)
    runs, k = [], 1
    while k < n:  # maximal runs of consecutive overruns, by hand
        if over[k]:
            j = k
            while j < n and over[j]:
                j += 1
            runs.append((k, j))
            k = j
        else:
            k += 1
    assert _episodes(over) == runs and len(runs) > 20
    assert not (free & ~over).any()  # removing work removes overruns, never adds one
    code_only = [r for r in runs if not free[r[0]:r[1]].any()]
    assert 0 < len(code_only) < len(runs)


def test_the_socket_ab_row_runs_against_the_emulator_file_as_written():
    """The A/B of the socket routes starts its sessions from the emulator's own hardware file
    (a duplicate key there once made the row an error) and times both routes."""
    import math

    from cablehaptics.bench.hardware import socket_steps

    out = socket_steps(0.2, 1)
    for route in ("fast", "former"):
        for step in ("tcp_send", "tcp_receive", "udp_receive"):
            value = out[f"socket_{route}_{step}_us_median"]
            assert math.isfinite(value) and value > 0.0
        assert len(out[f"socket_{route}_loop_overruns_runs"]) == 1
