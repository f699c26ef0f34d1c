"""The oracle: a shortest-path follower with privileged access to the house.

It plans with A* over the agent's own action lattice (sim/lattice_planner.py: 0.25 m forward,
30 degree turns, the simulator's collision test), so the plan is always executable. It stops once
the geodesic distance is within half the success distance, as habitat-challenge recommends for
shortest-path followers. It validates episodes and metrics: on the pinned val episodes it must
reach ~100 % success.
"""

from __future__ import annotations

from lerobot_muvla.constants import ACTION_STOP, SUCCESS_DISTANCE
from lerobot_muvla.sim.lattice_planner import plan_actions


class OracleAgent:
    name = "oracle"

    def __init__(self, seed: int = 0, goal_radius: float = SUCCESS_DISTANCE / 2):
        self.seed = seed
        self.goal_radius = goal_radius
        self.plan: list[int] = []

    def reset(self, sim) -> None:
        self.sim = sim
        self.plan = []
        self.replans = 0

    def act(self, observation: dict) -> int:
        sim = self.sim
        # Replan when the executed pose drifted from the planned one (a deduplicated A* state may
        # carry a slightly different position inside its cell), i.e. on a collision or a STOP that
        # would not be within the goal radius.
        stale = sim.collided or (self.plan[:1] == [ACTION_STOP] and sim.distance_to_goal > self.goal_radius)
        if not self.plan or (stale and self.replans < 20):
            if self.plan:
                self.replans += 1
            plan = plan_actions(
                sim.world.nav,
                sim.episode.goal,
                sim.x,
                sim.y,
                sim.yaw,
                self.goal_radius,
                forward_step=sim.forward_step,
                turn_angle=sim.turn_angle,
            )
            # No plan (should not happen on valid episodes): give up honestly with STOP.
            self.plan = plan if plan else [ACTION_STOP]
        return self.plan.pop(0)
