"""Input and output: time series, rerun recording, figures, manifest, limits before work."""
