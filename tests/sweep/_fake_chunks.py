"""A picklable fake ``run_chunk`` for executor tests (imported by name in worker processes)."""

import os


def metrics(chunk):
    """Deterministic metrics of a chunk, from its parameters and seeds."""
    out = []
    for v in chunk:
        m = v["params"]["object_mass"]
        out.append({"held": v["params"]["friction"] > 0.35, "object_slip_m": m * 1e-3 + (v["seed"] % 1000) * 1e-9,
                    "table_contact_time_s": None, "carry_force_rms_error_n": {"finger1": m, "thumb": None}})
    return out


def fail_on_variant_7(chunk):
    if any(v["id"] == 7 for v in chunk):
        raise RuntimeError("the engine blew up")
    return metrics(chunk)


class DieOnce:
    """Kill the worker process the first time it runs chunk 1 (marker file), then behave."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __call__(self, chunk):
        if chunk[0]["id"] == 4 and not os.path.exists(self.marker):
            open(self.marker, "w").close()
            os._exit(9)
        return metrics(chunk)


class BothWorkers:
    """Note the worker's pid in ``folder`` and wait (up to ``wait_s``) until two workers have run a
    chunk, so that a two-worker executor must use both; then behave like :func:`metrics`."""

    def __init__(self, folder, wait_s=60.0):
        self.folder = str(folder)
        self.wait_s = wait_s

    def __call__(self, chunk):
        import time

        os.makedirs(self.folder, exist_ok=True)
        open(os.path.join(self.folder, str(os.getpid())), "w").close()
        t0 = time.monotonic()
        while len(os.listdir(self.folder)) < 2 and time.monotonic() - t0 < self.wait_s:
            time.sleep(0.05)
        return metrics(chunk)


class KilledOnce:
    """SIGKILL the worker in the middle of chunk 1 the first time it runs (marker file), then behave."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __call__(self, chunk):
        import signal

        out = metrics(chunk[:1])  # part of the chunk done
        if chunk[0]["id"] == 4 and not os.path.exists(self.marker):
            open(self.marker, "w").close()
            os.kill(os.getpid(), signal.SIGKILL)
        return out + metrics(chunk[1:])


def worker_imports(_chunk=None):
    """Where a worker finds the package's kernels/ and cli/ (and whether any bare module shadows them)."""
    import sys

    import wamhand_warp.cli
    import wamhand_warp.kernels
    import wamhand_warp.tasks.case_study.study  # noqa: F401

    return {"cwd": os.getcwd(), "package": wamhand_warp.__file__, "kernels": wamhand_warp.kernels.__file__, "cli": wamhand_warp.cli.__file__,
            "bare": sorted(m for m in sys.modules if m.split(".")[0] in ("kernels", "cli", "assets"))}
