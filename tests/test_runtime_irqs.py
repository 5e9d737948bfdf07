"""The interrupt counts and the steering of device interrupts off the loop's CPU
(`runtime/irqs.py`), on a fake /proc tree and, where this process is root, on the real one."""

from __future__ import annotations

import os
import stat

import pytest
from hypothesis import given
from hypothesis import strategies as st

from cablehaptics.errors import ConfigurationError
from cablehaptics.runtime import irqs
from cablehaptics.runtime.irqs import (
    device_irqs,
    format_cpu_list,
    interrupt_deltas,
    parse_cpu_list,
    quiet_cpu_ranking,
    read_interrupts,
    steer_irqs,
)
from cablehaptics.runtime.pacing import RealtimeOptions, enter_realtime, loop_cpu

#: The layout of this VM's /proc/interrupts (two CPUs; numbers changed).
INTERRUPTS = """\
           CPU0       CPU1
 24:          1          0  IO-APIC   5-edge      ACPI:Ged
 36:          0     976206 PCI-MSIX-0000:00:02.0   1-edge      virtio1-req.0
 38:          0      72679 PCI-MSIX-0000:00:03.0   1-edge      virtio2-input.0
 39:      53107          0 PCI-MSIX-0000:00:03.0   2-edge      virtio2-output.0
 42:         10      54583 PCI-MSIX-0000:00:04.0   2-edge      virtio3-tx
NMI:          0          0   Non-maskable interrupts
LOC:   53517686   23515092   Local timer interrupts
RES:    2506607    2388476   Rescheduling interrupts
CAL:    1786408    1503804   Function call interrupts
TLB:     645319     496267   TLB shootdowns
ERR:          0
"""

#: irq -> (smp_affinity_list, effective_affinity_list, writable)
AFFINITY = {24: ("0-1", "0", True), 36: ("0-1", "1", False), 38: ("0-1", "1", True),
            39: ("0-1", "0", True), 42: ("1", "1", True)}


def fake_proc(root, interrupts: str = INTERRUPTS, affinity=None) -> str:
    proc = root / "proc"
    (proc / "irq").mkdir(parents=True)
    (proc / "interrupts").write_text(interrupts)
    for irq, (aff, eff, writable) in (affinity or AFFINITY).items():
        d = proc / "irq" / str(irq)
        d.mkdir()
        (d / "smp_affinity_list").write_text(aff + "\n")
        (d / "effective_affinity_list").write_text(eff + "\n")
        if not writable:  # a managed interrupt: the kernel makes its files read-only
            os.chmod(d / "smp_affinity_list", stat.S_IRUSR | stat.S_IRGRP | stat.S_IROTH)
    return str(proc)


def affinities(proc: str) -> dict[int, str]:
    out = {}
    for e in os.listdir(os.path.join(proc, "irq")):
        if e.isdigit():
            with open(os.path.join(proc, "irq", e, "smp_affinity_list")) as f:
                out[int(e)] = f.read()
    return out


@given(st.sets(st.integers(0, 300)))
def test_cpu_list_round_trip(cpus):
    text = format_cpu_list(cpus)
    assert parse_cpu_list(text) == cpus
    assert "--" not in text and not text.startswith(",")


def test_cpu_list_examples_and_refusals():
    assert format_cpu_list({0, 1, 2, 5, 7, 8}) == "0-2,5,7-8"
    assert parse_cpu_list("0-2,5\n") == {0, 1, 2, 5}
    assert parse_cpu_list("") == set()
    for bad in ("2-1", "a", "1-"):
        with pytest.raises(ValueError):
            parse_cpu_list(bad)


def test_read_interrupts_every_row_per_cpu(tmp_path):
    rows = read_interrupts(fake_proc(tmp_path))
    assert rows["36"] == (0, 976206)
    assert rows["TLB"] == (645319, 496267)
    assert rows["ERR"] == (0, 0)  # one count, padded to the CPUs
    assert read_interrupts(str(tmp_path / "nowhere")) == {}


def test_interrupt_deltas_sum_by_kind(tmp_path):
    before = read_interrupts(fake_proc(tmp_path / "a"))
    later = INTERRUPTS.replace("976206", "976306").replace("   53107", "   53110") \
        .replace("496267", "496270").replace("1786408", "1786418")
    after = read_interrupts(fake_proc(tmp_path / "b", later))
    d = interrupt_deltas(before, after)
    assert d[1]["device"] == 100 and d[0]["device"] == 3
    assert d[1]["TLB"] == 3 and d[0]["TLB"] == 0
    assert d[0]["CAL"] == 10 and d[1]["CAL"] == 0
    # brute force: every numbered row's difference, per CPU
    for c in (0, 1):
        assert d[c]["device"] == sum(after[k][c] - before[k][c] for k in after if k.isdigit())
    assert interrupt_deltas({}, after) == {}


def test_device_irqs_sees_managed_interrupts(tmp_path):
    info = {i.irq: i for i in device_irqs(fake_proc(tmp_path))}
    assert sorted(info) == sorted(AFFINITY)
    assert not info[36].movable and info[36].name == "virtio1-req.0"
    assert info[36].effective == {1} and info[36].affinity == {0, 1}
    assert info[38].movable and info[38].counts == (0, 72679)


def test_quiet_cpu_ranking_counts_only_what_cannot_move(tmp_path):
    proc = fake_proc(tmp_path)
    # CPU 1 takes the managed disk queue (976206): CPU 0 is the quiet one
    assert quiet_cpu_ranking([0, 1], proc) == [0, 1]
    # with the disk queue movable, nothing is pinned anywhere: ties in descending order
    movable = {**AFFINITY, 36: ("0-1", "1", True)}
    assert quiet_cpu_ranking([0, 1], fake_proc(tmp_path / "m", affinity=movable)) == [1, 0]


def test_steer_moves_what_it_may_and_restores_it_exactly(tmp_path):
    proc = fake_proc(tmp_path)
    before = affinities(proc)
    rec = steer_irqs(1, proc, require_root=False, online={0, 1})
    after = affinities(proc)
    assert {c[0] for c in rec.changed} == {24, 38, 39, 42}
    for irq, _name, old, new in rec.changed:
        assert 1 not in parse_cpu_list(after[irq]) and parse_cpu_list(new) == {0}
        assert old + "\n" == before[irq]
    assert after[36] == before[36]  # managed: left, and said so
    assert rec.refused == [(36, "virtio1-req.0", "managed by the kernel (read-only)")]
    rec.restore()
    assert affinities(proc) == before
    assert rec.restored and not rec.restore_errors
    rec.restore()  # a second call changes nothing
    assert affinities(proc) == before
    d = rec.to_dict()
    assert d["cpu"] == 1 and len(d["changed"]) == 4 and d["refused"][0][0] == 36


def test_steer_off_the_only_cpu_of_an_interrupt_uses_the_others(tmp_path):
    proc = fake_proc(tmp_path, affinity={42: ("1", "1", True)})
    rec = steer_irqs(1, proc, require_root=False, online={0, 1, 2})
    assert rec.changed == [(42, "virtio3-tx", "1", "0,2")]


def test_steer_refuses_cleanly_when_not_root(tmp_path, monkeypatch):
    proc = fake_proc(tmp_path)
    before = affinities(proc)
    monkeypatch.setattr(irqs.os, "geteuid", lambda: 1000)
    rec = steer_irqs(1, proc)
    assert rec.note.startswith("not root") and not rec.changed and not rec.refused
    assert affinities(proc) == before


def test_a_write_the_kernel_rejects_is_recorded_not_raised(tmp_path, monkeypatch):
    proc = fake_proc(tmp_path)
    real_write = irqs._write

    def kernel(proc_root, irq, cpus):
        if irq == 38:  # what this VM's kernel answers for some interrupts
            raise PermissionError(1, "Operation not permitted")
        real_write(proc_root, irq, cpus)

    monkeypatch.setattr(irqs, "_write", kernel)
    rec = steer_irqs(1, proc, require_root=False, online={0, 1})
    assert (38, "virtio2-input.0", "not permitted (Operation not permitted)") in rec.refused
    assert 38 not in {c[0] for c in rec.changed}
    assert affinities(proc)[38] == "0-1\n"


def test_no_irq_tree_is_a_note(tmp_path):
    rec = steer_irqs(1, str(tmp_path), require_root=False)
    assert "no interrupt affinity" in rec.note and not rec.changed


def test_options_check_the_new_values():
    RealtimeOptions(cpu="quiet", steer_irqs=True).check(1e-3)
    with pytest.raises(ConfigurationError, match="steer_irqs"):
        RealtimeOptions(steer_irqs="yes").check(1e-3)
    with pytest.raises(ConfigurationError, match="cpu"):
        RealtimeOptions(cpu="loud").check(1e-3)


def test_quiet_cpu_is_one_this_process_may_use():
    allowed = os.sched_getaffinity(0)
    got = loop_cpu("quiet")
    assert (got is None) == (len(allowed) < 2)
    assert got is None or got in allowed


root = pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0
                          or len(os.sched_getaffinity(0)) < 2
                          or not os.path.isdir("/proc/irq"),
                          reason="needs root, two CPUs and /proc/irq")


@root
def test_real_kernel_steer_and_restore():
    before = affinities("/proc")
    rec = steer_irqs(max(os.sched_getaffinity(0)))
    try:
        for irq, _name, _old, new in rec.changed:
            assert affinities("/proc")[irq].strip() == new
    finally:
        rec.restore()
    assert affinities("/proc") == before
    assert not rec.restore_errors


@root
def test_realtime_session_steers_reports_and_restores():
    before = affinities("/proc")
    _fifo, _mlock, session = enter_realtime(RealtimeOptions(steer_irqs=True,
                                                            idle_latency_us=None))
    try:
        steering = session.irq_steering
        assert steering is not None and steering.cpu == loop_cpu("auto")
    finally:
        session()
    report = session.report()
    assert report["irq_steering"]["restored"] or not report["irq_steering"]["changed"]
    assert affinities("/proc") == before
    cpus = report["interrupts_by_cpu"]
    assert set(cpus) == {str(c) for c in range(len(cpus))}
    assert all(v >= 0 for row in cpus.values() for v in row.values())


def test_realtime_session_counts_interrupts_without_steering():
    _fifo, _mlock, session = enter_realtime(RealtimeOptions(priority=None,
                                                            idle_latency_us=None))
    session()
    report = session.report()
    assert "irq_steering" not in report
    if os.path.exists("/proc/interrupts"):
        assert report["interrupts_by_cpu"]["0"]["LOC"] >= 0
