"""The agents by name. As in habitat-lab's registry, a name maps to where its class lives and the
class is imported only when an agent is built: the registry imports no agent and no agent imports
the registry, so adding one is one line here."""

from __future__ import annotations

import importlib

from lerobot_muvla.agents.base import Agent

AGENT_CLASSES: dict[str, str] = {
    "oracle": "lerobot_muvla.agents.oracle:OracleAgent",
    "random": "lerobot_muvla.agents.random_agent:RandomAgent",
    "fbe": "lerobot_muvla.agents.fbe:FBEAgent",
    "l3mvn": "lerobot_muvla.agents.l3mvn:L3MVNAgent",
    "l3mvn_zs": "lerobot_muvla.agents.l3mvn:L3MVNZeroShotAgent",
    "l3mvn_fh": "lerobot_muvla.agents.l3mvn:L3MVNFrontierHeadAgent",
}
AGENT_NAMES: tuple[str, ...] = tuple(AGENT_CLASSES)


def agent_class(name: str) -> type:
    if name not in AGENT_CLASSES:
        raise ValueError(f"unknown agent {name!r}; available: {sorted(AGENT_CLASSES)}")
    module, _, attr = AGENT_CLASSES[name].partition(":")
    return getattr(importlib.import_module(module), attr)


def make_agent(name: str, seed: int = 0, **kwargs) -> Agent:
    """Build a registered agent by name; deterministic given the seed."""
    return agent_class(name)(seed=seed, **kwargs)
