"""The controller registry: names answered without torch, controllers built on demand."""

import subprocess
import sys

import pytest

from research.analysis import controllers


def test_an_unknown_name_lists_the_controllers():
    with pytest.raises(ValueError, match="unknown controller 'pid'; choose one of core-clipped, raw-core, global, "
                                         "local or MODULE:FACTORY"):
        controllers.check_controller("pid")
    assert controllers.check_controller("raw-core") == "raw-core"


def test_a_user_factory_must_import():
    assert controllers.check_controller("research.examples.hip_assist:make") == "research.examples.hip_assist:make"
    with pytest.raises(ValueError, match="cannot import no_such_module_xyz"):
        controllers.check_controller("no_such_module_xyz:make")


def test_the_registry_and_the_configs_import_no_torch():
    code = ("import sys\n"
            "import research.analysis.controllers as c, research.analysis.configs\n"
            "try:\n"
            "    c.check_controller('pid')\n"
            "except ValueError:\n"
            "    pass\n"
            "else:\n"
            "    raise SystemExit('no error')\n"
            "print(sorted(m for m in ('torch', 'numpy', 'mujoco') if m in sys.modules))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


def test_the_core_names_are_the_core_controllers():
    from research.control.core import CONTROLLERS, CoreController

    assert controllers.CORE == CONTROLLERS
    ctrl = controllers.make_controller("raw-core", [1.8, 1.9])
    assert isinstance(ctrl, CoreController)
    with pytest.raises(ValueError, match="unknown controller 'pid'"):
        controllers.make_controller("pid", [1.8])
    with pytest.raises(ValueError, match="takes no core parameters"):
        controllers.make_controller("research.examples.hip_assist:make", [1.8], checkpoint="x.pt")
