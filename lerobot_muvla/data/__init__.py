"""Demonstration collection and the three MUVLA stage datasets (LeRobotDataset v3.0).

- plan.py / sources.py / noise.py: which episode, house and demonstrator each episode index gets.
- mapstream.py: the map pipeline (depth + semantics + GPS -> map image, facts, D_t, CoT), the same
  code offline (collection) and online (the policy's processor).
- collect.py / trajectory.py: resumable multi-process collection into one file per episode.
- rewards.py / augment.py / text.py: R_t, RTG and their variants, stop augmentation, token ids.
- stages.py / writer.py / merge.py: the stage datasets, and merging shards with LeRobot's aggregation.
- check.py / card.py: validation, summary and the dataset card. bench.py, fixture.py: speed, tests.

Importing this package is light; LeRobot is imported only by the modules that write datasets.
"""
