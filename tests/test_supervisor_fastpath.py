"""The supervisor's generated per-period tests against plain reference code.

``_follow_function`` runs the ``encoder_frozen`` count and the fast path's input tests in one
call; here it is compared, over random readings (NaN, infinities, repeated lengths, fast wind-in
demands among them), with the count written as a plain loop and with ``inputs_ok`` of
``_fast_path_functions`` (the separate input tests, which the full checks are tested against):
the same return code and the same counts, sums and started cables.
"""

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from cablehaptics.runtime.safety import _fast_path_functions, _follow_function

M = 4
_values = st.one_of(
    st.sampled_from([0.0, 1.0, -1.0, 0.5, math.nan, math.inf, -math.inf]),
    st.floats(-3.0, 3.0),
)


def _reference(L, P, D, c, s, v_min, n, dist, started, V, F, last_F, f_lim, jump, v_max):
    hit = -1
    for i in range(M):
        if L[i] != P[i]:
            if c[i]:
                c[i] = 0
                s[i] = 0.0
        elif D[i] < -v_min:
            if not c[i]:
                started.append(i)
            c[i] += 1
            s[i] -= D[i]
            if (c[i] >= n or s[i] >= dist) and hit < 0:
                hit = i
    if hit >= 0:
        return hit
    inputs_ok = _fast_path_functions(M, [(1.0, 0.0, 0.0, -10.0)], None)[0]
    return -1 if inputs_ok(L, V, F, P, last_F, f_lim, jump, v_max) else -2


@settings(max_examples=400, deadline=None)
@given(
    prev=st.lists(st.sampled_from([0.5, 0.6, 0.7]), min_size=M, max_size=M),
    moved=st.lists(st.sampled_from([0.0, 0.0, 0.01, 0.3, math.nan]), min_size=M, max_size=M),
    demand=st.lists(_values, min_size=M, max_size=M),
    rates=st.lists(_values, min_size=M, max_size=M),
    force=st.tuples(_values, _values, _values),
    same_force=st.booleans(),
    counts=st.lists(st.integers(0, 9), min_size=M, max_size=M),
    sums=st.lists(st.floats(0.0, 2.0), min_size=M, max_size=M),
)
def test_follow_equals_the_count_and_the_input_tests(prev, moved, demand, rates, force,
                                                     same_force, counts, sums):
    lengths = [p + d for p, d in zip(prev, moved, strict=True)]
    last_f = force if same_force else (0.25, 0.0, 0.0)
    args = (0.02, 8, 1.5)  # v_min [m/s], n periods, dist [m/s x periods]
    limits = (40.0, 0.05, 3.0)  # f_lim [N], jump [m], v_max [m/s]
    c1, s1, st1 = list(counts), list(sums), []
    c2, s2, st2 = list(counts), list(sums), []
    got = _follow_function(M)(lengths, prev, demand, c1, s1, *args, st1, rates, force, last_f,
                              *limits)
    want = _reference(lengths, prev, demand, c2, s2, *args, st2, rates, force, last_f, *limits)
    assert got == want
    assert (c1, st1) == (c2, st2)
    assert s1 == s2


def test_follow_refuses_readings_that_do_not_unpack():
    follow = _follow_function(M)
    good = [0.5] * M
    c, s, started = [0] * M, [0.0] * M, []
    common = (0.02, 8, 1.5, started)
    assert follow(good[:3], good, good, c, s, *common, good, (0, 0, 1), None, 40, 1, 3) == -2
    assert follow(good, good, good, c, s, *common, good, (0, 0), None, 40, 1, 3) == -2
    assert follow(good, good, good, c, s, *common, good, (0, 0, 1), None, 40, 1, 3) == -1
