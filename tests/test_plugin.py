"""The installed distribution is found by LeRobot's own plugin discovery, and import stays light."""

import json
import subprocess
import sys
import textwrap


def _run(code: str) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_lerobot_discovers_the_installed_plugin():
    res = _run(
        """
        import json, sys
        from lerobot.utils.import_utils import register_third_party_plugins
        from lerobot.envs.configs import EnvConfig
        before = "objectnav" in EnvConfig.get_known_choices()
        register_third_party_plugins()
        print(json.dumps({
            "before": before,
            "after": "objectnav" in EnvConfig.get_known_choices(),
            "shim": "lerobot_policy_muvla" in sys.modules,
        }))
        """
    )
    assert res == {"before": False, "after": True, "shim": True}


def test_import_is_light():
    res = _run(
        """
        import json, sys, time
        t = time.perf_counter()
        import lerobot_muvla
        dt = time.perf_counter() - t
        heavy = sorted(m for m in sys.modules if m.split(".")[0] in ("lerobot", "torch", "transformers")
                       or m.startswith(("lerobot_muvla.model", "lerobot_muvla.modeling", "lerobot_muvla.sim")))
        print(json.dumps({"seconds": dt, "heavy": heavy}))
        """
    )
    print(f"import lerobot_muvla: {res['seconds']:.2f} s")
    assert res["heavy"] == []


def test_register_by_hand():
    res = _run(
        """
        import json
        import lerobot_muvla
        lerobot_muvla.register_with_lerobot()
        from lerobot.envs.configs import EnvConfig
        print(json.dumps({"objectnav": "objectnav" in EnvConfig.get_known_choices()}))
        """
    )
    assert res == {"objectnav": True}
