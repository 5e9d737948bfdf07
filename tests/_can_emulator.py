"""The CAN-only emulator (``python -m cablehaptics.emulator.cia402_node``) as a child process.

Used by the socketcand and CiA 402 tests: the hub and the drive nodes run in ANOTHER process on
127.0.0.1; the test talks to the drives over the socketcand protocol and to the emulator's
command line (stdin/stdout) to inject faults and read the truth. The child dies with the test
process (PR_SET_PDEATHSIG, and it exits at the end of its stdin).
"""

from __future__ import annotations

import os
import select
import subprocess
import sys
import time
from pathlib import Path

import cablehaptics


class CanEmulator:
    def __init__(self, *args: str, timeout: float = 600.0) -> None:
        env = dict(os.environ)
        src = str(Path(cablehaptics.__file__).resolve().parents[1])
        env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "cablehaptics.emulator.cia402_node", *args],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env, bufsize=0,
        )
        self._buf = b""
        first = self._line(timeout)
        assert first.startswith("port "), first
        self.port = int(first.split()[1])

    def _line(self, timeout: float) -> str:
        assert self.proc.stdout is not None
        deadline = time.monotonic() + timeout
        while b"\n" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError("the emulator did not answer")
            ready, _, _ = select.select([self.proc.stdout], [], [], left)
            if ready:
                chunk = os.read(self.proc.stdout.fileno(), 4096)
                if not chunk:
                    raise EOFError("the emulator exited")
                self._buf += chunk
        line, self._buf = self._buf.split(b"\n", 1)
        return line.decode()

    def cmd(self, line: str, timeout: float = 10.0) -> str:
        assert self.proc.stdin is not None
        self.proc.stdin.write(line.encode() + b"\n")
        answer = self._line(timeout)
        assert answer.startswith("ok"), (line, answer)
        return answer[3:]

    def state(self, node: int) -> dict[str, str]:
        words = self.cmd(f"state {node}").split()
        out = {"state": words[0].replace("_", " ")}
        out.update(w.split("=", 1) for w in words[1:])
        return out

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                self.proc.stdin.write(b"quit\n")  # type: ignore[union-attr]
                self.proc.stdin.close()  # type: ignore[union-attr]
                self.proc.wait(5)
            except (OSError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait(5)
        if self.proc.stdout is not None:
            self.proc.stdout.close()
