"""The machine's interrupts as a real-time loop meets them: counts per CPU, and device
interrupts steered off the loop's CPU for a run.

A device interrupt that lands on the loop's CPU runs its handler (and the softirq after it)
in front of the loop; an inter-processor interrupt (a TLB shootdown, a function call, a
reschedule) does the same. :func:`read_interrupts` reads ``/proc/interrupts`` (every row, per
CPU), :func:`interrupt_deltas` gives what each CPU took between two readings, by kind.
:func:`device_irqs` lists the device interrupts with their affinity and whether the kernel lets
it be changed (a *managed* interrupt, such as a multi-queue block device's, has read-only
``smp_affinity`` files and stays where the kernel put it). :func:`steer_irqs` moves every
movable device interrupt off one CPU and returns an :class:`IrqSteering`, the record of what
it changed and what it could not, whose ``restore()`` puts every changed affinity back.
:func:`quiet_cpu_ranking` orders CPUs by the device interrupts that cannot be moved off them.

Every function takes the ``/proc`` root as a parameter (a fake tree in tests). Nothing here
raises for a missing permission: :func:`steer_irqs` refuses cleanly (not root, a read-only
file, a write the kernel rejects) and says why in the record.
"""

from __future__ import annotations

import errno
import os
from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "IrqInfo",
    "IrqSteering",
    "device_irqs",
    "format_cpu_list",
    "interrupt_deltas",
    "parse_cpu_list",
    "quiet_cpu_ranking",
    "read_interrupts",
    "steer_irqs",
]

#: The rows of ``/proc/interrupts`` reported by name (x86): TLB shootdowns, function-call
#: IPIs, reschedule IPIs, the local timer, IRQ work.
IPI_ROWS = ("TLB", "CAL", "RES", "LOC", "IWI")


def parse_cpu_list(text: str) -> set[int]:
    """The CPUs of a kernel CPU list (``"0-2,5"``) as a set; ``""`` is the empty set.

    Raises:
        ValueError: If the text is not a CPU list.
    """
    cpus: set[int] = set()
    for part in text.strip().split(","):
        if not part:
            continue
        lo, sep, hi = part.partition("-")
        a = int(lo)
        b = int(hi) if sep else a
        if a < 0 or b < a:
            raise ValueError(f"not a CPU list: {text!r}")
        cpus.update(range(a, b + 1))
    return cpus


def format_cpu_list(cpus: set[int] | list[int]) -> str:
    """The kernel's CPU-list text of ``cpus`` (ranges joined by commas: ``{0, 1, 2, 5}`` ->
    ``"0-2,5"``)."""
    out: list[str] = []
    run: list[int] = []
    for c in sorted(set(cpus)):
        if run and c == run[-1] + 1:
            run.append(c)
            continue
        if run:
            out.append(str(run[0]) if len(run) == 1 else f"{run[0]}-{run[-1]}")
        run = [c]
    if run:
        out.append(str(run[0]) if len(run) == 1 else f"{run[0]}-{run[-1]}")
    return ",".join(out)


def read_interrupts(proc: str = "/proc") -> dict[str, tuple[int, ...]]:
    """Every row of ``<proc>/interrupts``: its label (an IRQ number such as ``"36"``, or a name
    such as ``"TLB"``) -> its count on each CPU, in the order of the header's CPUs. Rows with
    fewer counts than CPUs (``ERR``, ``MIS``) are padded with zeros. ``{}`` when the file
    cannot be read."""
    n, table = _rows(proc)
    rows: dict[str, tuple[int, ...]] = {}
    for label, toks in table:
        counts: list[int] = []
        for tok in toks[:n]:
            if not tok.isdigit():
                break
            counts.append(int(tok))
        rows[label] = tuple(counts + [0] * (n - len(counts)))
    return rows


def interrupt_deltas(before: dict[str, tuple[int, ...]],
                     after: dict[str, tuple[int, ...]]) -> dict[int, dict[str, int]]:
    """What each CPU took between two :func:`read_interrupts` readings: CPU -> ``{kind:
    count}`` for the kinds of :data:`IPI_ROWS` and ``"device"``, the sum over numbered IRQs
    (device and platform interrupts). ``{}`` when either reading is empty."""
    if not before or not after:
        return {}
    n = min(len(next(iter(before.values()))), len(next(iter(after.values()))))
    kinds = (*IPI_ROWS, "device")
    out: dict[int, dict[str, int]] = {c: dict.fromkeys(kinds, 0) for c in range(n)}
    for label, b in after.items():
        kind = "device" if label.isdigit() else label
        if kind not in kinds:
            continue
        a = before.get(label, (0,) * len(b))
        for c in range(n):
            out[c][kind] += b[c] - a[c]
    return out


@dataclass(frozen=True)
class IrqInfo:
    """One device interrupt of ``<proc>/irq/<N>``.

    Attributes:
        irq: Its number.
        name: Its action's name (the row's last field in ``/proc/interrupts``, e.g.
            ``virtio1-req.0``), or ``""``.
        affinity: The CPUs it may be delivered to (``smp_affinity_list``).
        effective: The CPUs it is delivered to now (``effective_affinity_list``; its affinity
            where the kernel has no such file).
        movable: Whether its ``smp_affinity_list`` is writable (a managed interrupt's is not).
        counts: Its count on each CPU since boot.
    """

    irq: int
    name: str
    affinity: frozenset[int]
    effective: frozenset[int]
    movable: bool
    counts: tuple[int, ...] = ()


def _read(path: str) -> str | None:
    try:
        with open(path) as f:
            return f.read().strip()
    except OSError:
        return None


def _rows(proc: str) -> tuple[int, list[tuple[str, list[str]]]]:
    """``<proc>/interrupts`` split: the number of CPUs in its header, and each row's label
    (stripped) and the tokens after its colon; ``(0, [])`` when it cannot be read."""
    try:
        with open(os.path.join(proc, "interrupts")) as f:
            lines = f.read().splitlines()
    except OSError:
        return 0, []
    if not lines:
        return 0, []
    rows = []
    for line in lines[1:]:
        label, sep, rest = line.partition(":")
        if sep:
            rows.append((label.strip(), rest.split()))
    return len(lines[0].split()), rows


def _names(proc: str) -> dict[str, str]:
    n, rows = _rows(proc)
    return {label: toks[-1] for label, toks in rows if label.isdigit() and len(toks) > n}


def device_irqs(proc: str = "/proc") -> list[IrqInfo]:
    """The numbered interrupts of ``<proc>/irq`` that have an affinity file, by number."""
    base = os.path.join(proc, "irq")
    try:
        entries = sorted((e for e in os.listdir(base) if e.isdigit()), key=int)
    except OSError:
        return []
    names = _names(proc)
    counts = read_interrupts(proc)
    out: list[IrqInfo] = []
    for e in entries:
        path = os.path.join(base, e, "smp_affinity_list")
        text = _read(path)
        if text is None:
            continue
        try:
            affinity = parse_cpu_list(text)
            eff_text = _read(os.path.join(base, e, "effective_affinity_list"))
            effective = parse_cpu_list(eff_text) if eff_text is not None else affinity
            mode = os.stat(path).st_mode
        except (ValueError, OSError):
            continue
        out.append(IrqInfo(int(e), names.get(e, ""), frozenset(affinity),
                           frozenset(effective), bool(mode & 0o222), counts.get(e, ())))
    return out


def quiet_cpu_ranking(candidates: list[int] | set[int], proc: str = "/proc") -> list[int]:
    """``candidates`` ordered from the CPU with the fewest to the most interrupts (counts since
    boot) of the device interrupts that cannot be moved off it (managed, and delivered there),
    ties kept in descending CPU order (CPU 0 last: it takes most of the housekeeping)."""
    load = {c: 0 for c in candidates}
    for info in device_irqs(proc):
        if info.movable:
            continue
        for c in info.effective:
            if c in load and c < len(info.counts):
                load[c] += info.counts[c]
    return sorted(load, key=lambda c: (load[c], -c))


@dataclass
class IrqSteering:
    """The record of :func:`steer_irqs`: what it changed, what it left, and how to undo it.

    Attributes:
        cpu: The CPU the interrupts were steered off.
        changed: ``(irq, name, old, new)`` per interrupt moved (CPU lists as the kernel writes
            them).
        refused: ``(irq, name, reason)`` per interrupt that stays on ``cpu``: managed by the
            kernel (read-only), or a write the kernel rejected.
        note: Why nothing was tried (not root, no ``/proc/irq``), or ``""``.
        restored: Whether ``restore()`` has run; ``restore_errors`` what it could not put back.
    """

    cpu: int
    proc: str = "/proc"
    changed: list[tuple[int, str, str, str]] = field(default_factory=list)
    refused: list[tuple[int, str, str]] = field(default_factory=list)
    note: str = ""
    restored: bool = False
    restore_errors: list[tuple[int, str]] = field(default_factory=list)

    def restore(self) -> None:
        """Write every changed interrupt's old affinity back (once; later calls do nothing)."""
        if self.restored:
            return
        self.restored = True
        for irq, _name, old, _new in reversed(self.changed):
            try:
                _write(self.proc, irq, old)
            except OSError as exc:
                self.restore_errors.append((irq, exc.strerror or str(exc)))

    __call__ = restore

    def to_dict(self) -> dict[str, Any]:
        return {"cpu": self.cpu, "note": self.note, "restored": self.restored,
                "changed": [list(c) for c in self.changed],
                "refused": [list(r) for r in self.refused],
                "restore_errors": [list(e) for e in self.restore_errors]}


def _write(proc: str, irq: int, cpus: str) -> None:
    with open(os.path.join(proc, "irq", str(irq), "smp_affinity_list"), "w") as f:
        f.write(cpus + "\n")


def steer_irqs(cpu: int, proc: str = "/proc", *, require_root: bool = True,
               online: set[int] | None = None) -> IrqSteering:
    """Move every movable device interrupt whose affinity includes ``cpu`` to the rest of its
    affinity (or, if ``cpu`` was its only CPU, to every other online CPU), and return the
    record (``restore()`` undoes it). Interrupts the kernel manages (read-only affinity) and
    writes it refuses are left and listed in ``refused``. With ``require_root`` (the default)
    nothing is tried unless the process is root (``note`` says so); ``online``: the CPUs to
    use (default: ``<proc>/../sys``'s online CPUs are not read; every CPU of
    ``os.sched_getaffinity`` of PID 1's view, falling back to ``os.cpu_count()``)."""
    rec = IrqSteering(cpu=int(cpu), proc=proc)
    if require_root and hasattr(os, "geteuid") and os.geteuid() != 0:
        rec.note = "not root: interrupt affinity left as it is"
        return rec
    irqs = device_irqs(proc)
    if not irqs:
        rec.note = f"no interrupt affinity under {os.path.join(proc, 'irq')}"
        return rec
    if online is None:
        online = set(range(os.cpu_count() or 1))
    rest_all = online - {cpu}
    if not rest_all:
        rec.note = f"CPU {cpu} is the only CPU"
        return rec
    for info in irqs:
        if cpu not in info.affinity and cpu not in info.effective:
            continue
        if not info.movable:
            rec.refused.append((info.irq, info.name, "managed by the kernel (read-only)"))
            continue
        new = set(info.affinity) - {cpu}
        if not new & online:
            new = rest_all
        old_text = format_cpu_list(info.affinity)
        new_text = format_cpu_list(new)
        try:
            _write(proc, info.irq, new_text)
        except OSError as exc:
            reason = exc.strerror or str(exc)
            if exc.errno in (errno.EPERM, errno.EACCES):
                reason = f"not permitted ({reason})"
            rec.refused.append((info.irq, info.name, reason))
            continue
        rec.changed.append((info.irq, info.name, old_text, new_text))
    return rec
