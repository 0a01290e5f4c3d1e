"""Tools shipped with the product: physics cross-checks (validate) and benchmarks (bench)."""
