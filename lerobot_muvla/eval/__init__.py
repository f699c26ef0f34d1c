"""ObjectNav evaluation: the metrics and the loop every agent and checkpoint is scored with."""
