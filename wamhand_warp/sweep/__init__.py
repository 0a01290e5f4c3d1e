"""Parameter sweeps: spec, variants, storage, the resumable runner and where its chunks run."""
