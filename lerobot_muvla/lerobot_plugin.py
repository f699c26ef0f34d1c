"""Everything LeRobot must find by name, registered on import.

Imported by the ``lerobot_policy_muvla`` shim, which LeRobot's ``register_third_party_plugins()``
imports in every ``lerobot-*`` command (and by ``--policy.discover_packages_path=lerobot_muvla``).
It costs lerobot's own import time (~5 s on this machine), which is why the package itself does
not import it.
"""

from lerobot_muvla import (
    configuration_muvla,  # noqa: F401  (registers --policy.type=muvla)
    processor_muvla,  # noqa: F401  (registers the muvla/* processor steps)
)
from lerobot_muvla.envs import objectnav_config  # noqa: F401  (registers --env.type=objectnav)
