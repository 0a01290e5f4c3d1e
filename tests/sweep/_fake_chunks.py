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
