"""lerobot_muvla: MUVLA for object-goal navigation, as a LeRobot plugin.

Importing the package registers what LeRobot's CLIs look up by name: the ``objectnav`` EnvConfig
and its gym id (and, as they land, the ``muvla`` policy config and processor steps). No model code
is imported here.
"""

__version__ = "0.1.0"

from lerobot_muvla.envs import objectnav_config as _objectnav_config  # noqa: E402,F401  (registers)
