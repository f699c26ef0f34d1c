"""The agent interface shared by every evaluated or demonstrating agent.

An agent is reset with the simulator at the start of an episode (privileged agents such as the
oracle read the house from it; the others only read the sensor settings) and then maps each gym
observation to a Habitat action id.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

from lerobot_muvla.sim.simulator import ObjectNavSimulator


class Agent(Protocol):
    name: str

    def reset(self, sim: ObjectNavSimulator) -> None: ...

    def act(self, observation: dict) -> int: ...


AGENTS: dict[str, Callable[..., Agent]] = {}


def register_agent(name: str):
    def deco(factory):
        AGENTS[name] = factory
        return factory

    return deco


def make_agent(name: str, seed: int = 0, **kwargs) -> Agent:
    """Build a registered agent by name; deterministic given the seed."""
    import lerobot_muvla.agents.fbe  # noqa: F401  (registers)
    import lerobot_muvla.agents.l3mvn  # noqa: F401
    import lerobot_muvla.agents.oracle  # noqa: F401
    import lerobot_muvla.agents.random_agent  # noqa: F401

    if name not in AGENTS:
        raise ValueError(f"unknown agent {name!r}; available: {sorted(AGENTS)}")
    return AGENTS[name](seed=seed, **kwargs)
