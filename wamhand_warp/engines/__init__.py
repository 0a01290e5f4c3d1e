"""The engines behind one seam: the signals every engine fills, Newton's solvers, and MuJoCo C over a native thread pool."""
