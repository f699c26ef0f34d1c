"""Non-learned agents: the demonstrators MUVLA learns from and the baselines it is compared with."""

from lerobot_muvla.agents.base import AGENTS, Agent, make_agent

__all__ = ["AGENTS", "Agent", "make_agent"]
