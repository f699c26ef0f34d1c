"""A small real dataset in seconds, for tests and for the policy work: a few short oracle and noisy
oracle episodes on one train house, collected and built into the three stages.

Defaults (house 0, 3 episodes, 30 steps): an oracle success, an eps-noisy oracle episode and a
missed-stop one cut by the step limit, so the data hold a correct STOP (stop augmentation has
something to copy), failures and partial episodes.
"""

from __future__ import annotations

import os
from pathlib import Path

FIXTURE_MIX = "oracle=0.2,oracle+missed=0.3,oracle+eps:0.3=0.5"


def collect_fixture(
    out: str | os.PathLike,
    n_episodes: int = 3,
    max_steps: int = 30,
    mix: str = FIXTURE_MIX,
    seed: int = 0,
    first_house: int = 0,
) -> Path:
    """Collect the fixture's trajectories into ``out``; returns it."""
    from lerobot_muvla.data.collect import CollectConfig, collect

    collect(
        CollectConfig(
            out=str(out),
            episodes=n_episodes,
            seed=seed,
            mix=mix,
            workers=1,
            episodes_per_house=n_episodes,
            first_house=first_house,
            max_steps=max_steps,
            progress=False,
        )  # fmt: skip
    )
    return Path(out)


def build_fixture(
    root: str | os.PathLike,
    n_episodes: int = 3,
    max_steps: int = 30,
    mix: str = FIXTURE_MIX,
    seed: int = 0,
    first_house: int = 0,
    stages: tuple[str, ...] = ("stage1", "stage2", "stage3"),
    description_tokens: int | None = None,
    cot_tokens: int | None = None,
    writer: str = "fast",
) -> dict[str, Path]:
    """Collect into root/trajectories and build root/stages/<stage>; returns their paths."""
    from lerobot_muvla.data.stages import BuildConfig, build_stages

    root = Path(root)
    traj = collect_fixture(root / "trajectories", n_episodes, max_steps, mix, seed, first_house)
    report = build_stages(
        BuildConfig(
            trajectories=[str(traj)],
            out=str(root / "stages"),
            stages=stages,
            overwrite=True,
            progress=False,
            description_tokens=description_tokens,
            cot_tokens=cot_tokens,
            command="build_fixture",
            writer=writer,
        )  # fmt: skip
    )
    return {"trajectories": traj, **{s: Path(r["root"]) for s, r in report.items()}}
