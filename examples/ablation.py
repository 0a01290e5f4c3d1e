"""A controller block switched off: the default case study with and without hand-dynamics compensation
and with internal-force regulation off (fixed finger torques), one --set each.

    python examples/ablation.py [--duration 40]

From the shell: ``wamhand run --set controller.h_comp_mode=off`` or
``wamhand run --set controller.force_regulation=false``. The whole table (8 person seeds per block):
``python benchmarks/ablation.py``.
"""

import argparse

SWITCHES = {"default": [], "h_comp off": ["controller.h_comp_mode=off"],
            "force regulation off": ["controller.force_regulation=false"]}  # fmt: skip


def main(duration: float = 40.0) -> dict:
    import wamhand_warp as wh

    out = {}
    for name, overrides in SWITCHES.items():
        s = wh.simulate(wh.make_config("case_study", [*overrides, f"duration={duration}"])).summary
        out[name] = s
        print(f"{name:22s} {s['verdict']:40s} twist {s.get('object_twist_deg_max')} deg, "
              f"peak interaction force {s.get('interaction_force_peak_n')} N")
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=40.0)
    main(ap.parse_args().duration)
