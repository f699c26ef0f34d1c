"""Demonstration collection and the three MUVLA stage datasets (LeRobotDataset v3.0).

- plan.py / sources.py / noise.py: which episode, house and demonstrator each episode index gets.
- mapstream.py: the map pipeline (depth + semantics + GPS -> map image, facts, D_t, CoT), the same
  code offline (collection) and online (the policy's processor).
- collect.py / trajectory.py: resumable multi-process collection into one file per episode.
- rewards.py / augment.py / text.py: R_t, RTG and their variants, stop augmentation, token ids.
- stages.py / writer.py / merge.py: the stage datasets, and merging shards with LeRobot's aggregation.
- v3_writer.py / v3_format.py / episode_stats.py / png.py: the files LeRobot's recording API writes,
  written directly (writer.py's default; LeRobot's own path stays as the reference).
- check.py / card.py: validation, summary and the dataset card. bench.py, fixture.py: speed, tests.

Importing this package is light; building the stages imports no LeRobot (the reference writer and
merging do).
"""
