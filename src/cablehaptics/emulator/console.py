"""The text console of the CAN-only emulators (``python -m cablehaptics.emulator.cia402_node``
and ``... .odrive_node``): one command a line on stdin, one answer a line on stdout.

Commands every node kind shares: ``inject NODE FAULT [KEY=VALUE ...]`` (integers, any base),
``drop COB_ID N`` (the hub loses the next N frames of that id), ``torque CABLE`` (the rig's held
torque [N m]) and ``quit``; each node module adds its own (``state``, ``payout``, ``rig``).
Answers start with ``ok`` or ``error``.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

__all__ = ["common_command", "serve_commands"]


def common_command(words: list[str], nodes: dict[int, Any], hub: Any, rig: Any) -> str | None:
    """The answer to a shared command, or ``None`` if ``words`` is not one."""
    cmd = words[0]
    if cmd == "inject":
        params = dict(w.split("=", 1) for w in words[3:])
        node = nodes[int(words[1])]
        node.inject(words[2], **{k: int(v, 0) for k, v in params.items()})
        # what the fault sends at once (EMCY, heartbeat) is on the bus before the answer, as
        # the full emulator's inject does, not only at the node's next frame or timer tick
        frames = node._take_pending()
        if frames:
            hub.broadcast(frames)
        return "ok"
    if cmd == "drop":
        hub.drop(int(words[1], 0), int(words[2]))
        return "ok"
    if cmd == "torque":
        return f"ok {rig.torque(int(words[1])):.9g}"
    if cmd == "quit":
        return "ok"
    return None


def serve_commands(hub: Any, command: Callable[[list[str]], str]) -> int:
    """Answer stdin's commands with ``command(words)`` under the hub's lock until ``quit`` or
    the end of input, then stop the hub; returns the exit code (0)."""
    try:
        for line in sys.stdin:
            words = line.split()
            if not words:
                continue
            try:
                with hub.lock:
                    answer = command(words)
            except (ValueError, KeyError, IndexError) as exc:
                answer = f"error {exc}"
            print(answer, flush=True)
            if words[0] == "quit":
                break
    finally:
        hub.stop()
    return 0
