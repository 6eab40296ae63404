"""Experiments as jobs: a training job with its files (results, checkpoints, lock, provenance), the
runners (lockstep, SB3), studies on Ray, and what make asks of a notebook job's outputs."""
