"""ROC AUC of the grasp-margin quantities for predicting `twisted or dropped`, overall and within cells.

    python benchmarks/margin_auc/analyze.py SWEEP_DIR [OUT.json]

Reads a sweep's results.parquet (rows with ``twisted``, ``dropped``, ``grasp_margin_min``,
``true_grasp_margin_min``, ``pad_friction_usage_max`` and the swept ``param.*`` columns). A score predicts
failure when it is LOW for the least margins and HIGH for the pad usage; the AUC is the probability
that a failed row scores worse than a held one (ties count half: Mann-Whitney). Within cells: the same
statistic over pairs (failed, held) from the same parameter point only (every mixed cell's pairs pooled),
its cells and pair counts reported, with a 95 % bootstrap interval (each mixed cell's failed and held
runs resampled).
"""

from __future__ import annotations

import json
import sys

import numpy as np

SCORES = {  # column -> sign (+1: a higher value predicts failure)
    "grasp_margin_min": -1.0,
    "true_grasp_margin_min": -1.0,
    "pad_friction_usage_max": +1.0,
    "grasp_margin_deficit_s": +1.0,
    "pad_saturated_s": +1.0,
}


def pair_auc(bad: np.ndarray, good: np.ndarray) -> tuple[float, int]:
    """P(score of a failed row > score of a held one) + 0.5 P(tie), over all pairs; (auc, pair count)."""
    if bad.size == 0 or good.size == 0:
        return float("nan"), 0
    d = bad[:, None] - good[None, :]
    return float(((d > 0).sum() + 0.5 * (d == 0).sum()) / d.size), int(d.size)


def _bootstrap_within(mixed, col: str, sign: float, reps: int = 2000, seed: int = 0):
    """95 % percentile interval of the within-cell AUC, resampling each mixed cell's runs with
    replacement (failed and held separately, so every cell stays mixed)."""
    rng = np.random.default_rng(seed)
    cells = []
    for _, g in mixed:
        s = sign * g[col].astype(float).to_numpy()
        f = g["failed"].to_numpy()
        bad, good = s[f & np.isfinite(s)], s[~f & np.isfinite(s)]
        if bad.size and good.size:
            cells.append((bad, good))
    if not cells:
        return None
    vals = []
    for _ in range(reps):
        num = den = 0.0
        for bad, good in cells:
            a, m = pair_auc(rng.choice(bad, bad.size), rng.choice(good, good.size))
            num += a * m
            den += m
        vals.append(num / den)
    return [float(np.percentile(vals, 2.5)), float(np.percentile(vals, 97.5))]


def analyze(rows) -> dict:
    import pandas as pd

    df = pd.DataFrame(rows)
    df = df[df["success"].notna()].copy()
    df["failed"] = df["twisted"].fillna(False).astype(bool) | df["dropped"].fillna(False).astype(bool)
    params = sorted(c for c in df.columns if c.startswith("param."))
    out = {"rows": int(len(df)), "failed": int(df["failed"].sum()), "params": params, "scores": {}}
    cells = df.groupby(params) if params else [((), df)]
    mixed = [(k, g) for k, g in cells if 0 < g["failed"].sum() < len(g)]
    out["mixed_cells"] = [{"cell": dict(zip(params, np.atleast_1d(k).tolist(), strict=True)), "n": len(g),
                           "failed": int(g["failed"].sum())} for k, g in mixed]  # fmt: skip
    for col, sign in SCORES.items():
        if col not in df:
            continue
        s = sign * df[col].astype(float)
        ok = s.notna()
        auc, n = pair_auc(s[ok & df["failed"]].to_numpy(), s[ok & ~df["failed"]].to_numpy())
        num = den = 0.0
        for _, g in mixed:
            gs = sign * g[col].astype(float)
            a, m = pair_auc(gs[g["failed"]].dropna().to_numpy(), gs[~g["failed"]].dropna().to_numpy())
            if m:
                num += a * m
                den += m
        out["scores"][col] = {"auc_overall": auc, "pairs_overall": n,
                              "auc_within_cells": num / den if den else None, "pairs_within_cells": int(den),
                              "within_cells_ci95": _bootstrap_within(mixed, col, sign),
                              "missing": int((~ok).sum())}  # fmt: skip
    # the parameters alone: the failure rate of a row's cell (leave-one-out) as its score
    if params:
        rate = df.groupby(params)["failed"].transform(lambda x: (x.sum() - x) / max(len(x) - 1, 1))
        out["scores"]["cell_failure_rate_loo"] = dict(zip(("auc_overall", "pairs_overall"),
                                                          pair_auc(rate[df["failed"]].to_numpy(), rate[~df["failed"]].to_numpy()), strict=True))  # fmt: skip
    return out


def main(argv) -> None:
    from wamhand_warp import load_sweep

    res = analyze(load_sweep(argv[1], as_pandas=True).to_dict("records"))
    text = json.dumps(res, indent=2)
    print(text)
    if len(argv) > 2:
        open(argv[2], "w").write(text + "\n")


if __name__ == "__main__":
    main(sys.argv)

