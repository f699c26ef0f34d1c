"""The ObjectNav gymnasium env and its LeRobot EnvConfig.

Importing this package registers the gym id, so that LeRobot's vector envs (sync, and async
forkserver workers that import ``EnvConfig.package_name``) can ``gym.make`` it.
"""

import gymnasium as gym

GYM_NAMESPACE = "muvla"
GYM_TASK = "ObjectNav-v0"
GYM_ID = f"{GYM_NAMESPACE}/{GYM_TASK}"

if GYM_ID not in gym.registry:
    gym.register(id=GYM_ID, entry_point="lerobot_muvla.envs.objectnav_env:ObjectNavEnv")
