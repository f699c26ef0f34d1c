"""lerobot_muvla: MUVLA for object-goal navigation, as a LeRobot plugin.

Importing this package is light on purpose (no lerobot, torch or model code: simulator workers and
CLIs start fast). What LeRobot's CLIs look up by name — the ``objectnav`` EnvConfig and its gym id,
and, as they land, the ``muvla`` policy config and processor steps — is registered by
``lerobot_muvla.lerobot_plugin``, which the ``lerobot_policy_muvla`` shim imports when LeRobot
discovers installed plugins. Call ``register_with_lerobot()`` to do it by hand in a script.
"""

__version__ = "0.1.0"


def register_with_lerobot() -> None:
    """Register the plugin's configs with LeRobot (what plugin discovery does)."""
    import lerobot_muvla.lerobot_plugin  # noqa: F401
