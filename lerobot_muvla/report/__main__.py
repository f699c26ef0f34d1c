"""``python -m lerobot_muvla.report``: see lerobot_muvla.report.cli."""

from lerobot_muvla.report.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
