"""ObjectNav evaluation: the loop every agent and checkpoint is scored with (metrics: sim/metrics.py),
muvla-eval and its shards, and the diagnostics of a trained policy."""
