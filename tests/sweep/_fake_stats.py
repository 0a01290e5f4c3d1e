"""Picklable fake chunk runners with known outcomes, for the report and refine tests."""

#: The held/not-held boundary of :func:`step`: held where friction > BOUNDARY.
BOUNDARY = 0.7312


def step(chunk):
    """held = friction > BOUNDARY (+ 0.1 * object_mass when swept); twist = 1 + 2 * friction (+ mass)."""
    out = []
    for v in chunk:
        p = v["params"]
        mu, m = p.get("friction", 0.8), p.get("object_mass", 0.0)
        out.append({"held": mu > BOUNDARY + 0.1 * m, "object_twist_deg_max": 1.0 + 2.0 * mu + m,
                    "object_slip_m": 1e-3 * mu, "y_error_max_m": 2e-3, "grasp_margin_min": mu - 0.5})
    return out


def additive(chunk):
    """twist = x1 + 2 x2 (x1 = friction, x2 = tactile_noise): S1 = ST = 0.2, 0.8 on equal ranges;
    held = x1 + x2 < the range's middle sum (symmetric: equal indices)."""
    out = []
    for v in chunk:
        x1, x2 = v["params"]["friction"], v["params"]["tactile_noise"]
        out.append({"held": x1 + x2 < 1.0, "object_twist_deg_max": x1 + 2.0 * x2})
    return out
