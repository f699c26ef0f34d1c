"""The agent interface shared by every evaluated or demonstrating agent.

An agent is reset with the simulator at the start of an episode (privileged agents such as the
oracle read the house from it; the others only read the sensor settings) and then maps each gym
observation to a Habitat action id.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:  # the registry stays light to import: no simulator until an agent is built
    from lerobot_muvla.sim.simulator import ObjectNavSimulator


class Agent(Protocol):
    name: str

    def reset(self, sim: ObjectNavSimulator) -> None: ...

    def act(self, observation: dict) -> int: ...
