"""Non-learned agents: the demonstrators MUVLA learns from and the baselines it is compared with."""

from lerobot_muvla.agents.base import Agent
from lerobot_muvla.agents.registry import AGENT_NAMES, make_agent

__all__ = ["AGENT_NAMES", "Agent", "make_agent"]
