"""Run a command with all its output in a log file while echoing its lines as progress: the
runner behind ``make reproduce``'s steps and ``make demo``'s."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
import time
from pathlib import Path


class SubprocessRunner:
    """Runs a command with all its output in a log file, echoing its lines as progress.

    Progress bars rewrite one line with carriage returns; those updates are echoed at most every
    ``every_s`` seconds, other lines as they come (with ``throttle_lines``, every line is: a
    chatty tool then shows its latest line every ``every_s`` seconds). A line longer than
    ``max_echo`` characters (a tool's JSON result) is echoed cut, with its length: the log keeps
    it whole."""

    def __init__(
        self,
        every_s: float = 30.0,
        stream=None,
        max_echo: int = 300,
        throttle_lines: bool = False,
        clock=time.monotonic,
    ):
        self.every_s = every_s
        self.clock = clock
        self.stream = stream or sys.stdout
        self.max_echo = max_echo
        self.throttle_lines = throttle_lines

    def __call__(self, cmd: list[str], *, log: Path, env: dict[str, str], cwd: Path) -> int:
        log.parent.mkdir(parents=True, exist_ok=True)
        with open(log, "ab") as f:
            f.write(f"$ {shlex.join(cmd)}\n".encode())
            f.flush()
            proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env, cwd=cwd)
            try:
                self._pump(proc, f)
            except BaseException:
                proc.terminate()
                proc.wait()
                raise
            return proc.wait()

    def _pump(self, proc, f) -> None:
        # No echo yet: the first line always shows, whatever the clock's origin (monotonic time
        # may start at boot, so a start at 0.0 silenced it on a machine up for less than every_s).
        pending, last = b"", None
        fd = proc.stdout.fileno()
        while chunk := os.read(fd, 65536):
            f.write(chunk)
            f.flush()
            pending += chunk
            parts = re.split(rb"(\r|\n)", pending)
            pending = parts.pop()
            for text, sep in zip(parts[::2], parts[1::2], strict=True):
                line = text.decode(errors="replace").strip()
                now = self.clock()
                due = last is None or now - last >= self.every_s
                if line and ((sep == b"\n" and not self.throttle_lines) or due):
                    if len(line) > self.max_echo:
                        line = f"{line[: self.max_echo]} ... ({len(line)} characters, whole in the log)"
                    print(f"    | {line}", file=self.stream, flush=True)
                    last = now
