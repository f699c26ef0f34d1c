import lerobot_muvla.lerobot_plugin  # noqa: F401  (LeRobot imports this distribution-named module; it registers the plugin)
