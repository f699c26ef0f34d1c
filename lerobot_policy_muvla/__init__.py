import lerobot_muvla  # noqa: F401  (LeRobot imports this distribution-named module; it registers the plugin)
