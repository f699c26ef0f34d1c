"""Everything LeRobot must find by name, registered on import.

Imported by the ``lerobot_policy_muvla`` shim, which LeRobot's ``register_third_party_plugins()``
imports in every ``lerobot-*`` command (and by ``--policy.discover_packages_path=lerobot_muvla``).
It costs lerobot's own import time (~5 s on this machine), which is why the package itself does
not import it.
"""

import logging

from lerobot_muvla import (
    configuration_muvla,  # noqa: F401  (registers --policy.type=muvla)
    processor_muvla,  # noqa: F401  (registers the muvla/* processor steps)
)
from lerobot_muvla.data import window_reader
from lerobot_muvla.envs import objectnav_config  # noqa: F401  (registers --env.type=objectnav)

BROKEN_TORCHCODEC = "'torchcodec' is installed but cannot be loaded"
TORCHCODEC_LINE = (
    "torchcodec is installed but cannot load (no FFmpeg shared libraries found): LeRobot decodes video "
    "with pyav instead. MUVLA's datasets store images, not video; `pip uninstall torchcodec` removes this line."
)


class OneLineTorchcodecWarning(logging.Filter):
    """LeRobot picks its video decoder while it parses a command line (DatasetConfig.video_backend's
    default), after plugin discovery, and where torchcodec is installed without FFmpeg it logs
    torchcodec's whole loading report, five tracebacks (~100 lines), twice, above the first line of
    every lerobot-train log. One line says the same. (The project no longer installs torchcodec;
    older environments still have it.)"""

    def __init__(self):
        super().__init__()
        self._seen: set[str] = set()

    def filter(self, record: logging.LogRecord) -> bool:
        message = record.getMessage()
        if BROKEN_TORCHCODEC in message:
            record.msg, record.args = TORCHCODEC_LINE, ()
            message = TORCHCODEC_LINE
        elif "torchcodec" not in message:
            return True
        if message in self._seen:
            return False  # LeRobot asks twice per command line; once is enough
        self._seen.add(message)
        return True


def quiet_torchcodec_warnings() -> None:
    logger = logging.getLogger("lerobot.utils.import_utils")
    if not any(isinstance(f, OneLineTorchcodecWarning) for f in logger.filters):
        logger.addFilter(OneLineTorchcodecWarning())


quiet_torchcodec_warnings()
window_reader.install()  # our datasets' training samples read their window once
