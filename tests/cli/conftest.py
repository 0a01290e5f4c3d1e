"""The real ``wamhand`` command as a subprocess, for the tests that signal, kill or time it.

``cli.run(args, cwd)`` runs it to the end; ``cli.start(args, cwd)`` starts it with piped output;
``cli.wait_for(proc, predicate)`` reads its stderr until a progress line matches.
"""

import os
import signal
import subprocess
import sys
import time

import pytest


def _ignore_sigint():
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class Cli:
    env = dict(os.environ, COLUMNS="200")

    @staticmethod
    def cmd(args):
        return [sys.executable, "-m", "wamhand_warp", *args]

    def run(self, args, cwd=None, timeout=600, **kw):
        return subprocess.run(self.cmd(args), cwd=cwd, env=self.env, text=True, capture_output=True,
                              timeout=timeout, **kw)  # fmt: skip

    def start(self, args, cwd, sigint_ignored=False):
        """``sigint_ignored``: the command starts with SIGINT ignored, as one started in the background
        of a non-interactive shell (nohup, ``cmd &`` in a script, a CI runner) does."""
        return subprocess.Popen(self.cmd(args), cwd=cwd, env=self.env, text=True,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                preexec_fn=_ignore_sigint if sigint_ignored else None)  # fmt: skip

    @staticmethod
    def wait_for(proc, predicate, timeout=600.0):
        """Read stderr lines until ``predicate(line)``; returns the lines read (kills and fails if never)."""
        lines, t0 = [], time.monotonic()
        while time.monotonic() - t0 < timeout:
            line = proc.stderr.readline()
            if not line:
                break
            lines.append(line)
            if predicate(line):
                return lines
        proc.kill()
        raise AssertionError("never saw the expected progress line:\n" + "".join(lines))

    @staticmethod
    def sim_time(line):
        """The simulated time of a ``sim T ...`` progress line, -1 for any other line."""
        return float(line.split()[1]) if line.startswith("sim ") else -1.0


@pytest.fixture(scope="session")
def cli():
    return Cli()
