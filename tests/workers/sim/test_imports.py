"""Importing the coordinator, the shared layer or a worker process does not import SAPIEN."""

from __future__ import annotations

import subprocess
import sys

import pytest


def _sapien_imported(code: str) -> str:
    """Run ``code`` in a fresh interpreter; it prints whether SAPIEN got imported."""
    return subprocess.run([sys.executable, "-c", code + "\nprint('sapien' in sys.modules)"],
                          capture_output=True, text=True, timeout=120,
                          check=True).stdout.strip().splitlines()[-1]


MODULES = ["folifarm.shared", "folifarm.shared.problem", "folifarm.shared.timing",
           "folifarm.shared.plan_file", "folifarm.coordinator.loop",
           "folifarm.coordinator.service", "folifarm.workers.process", "folifarm.cli",
           "folifarm.shared.validation", "folifarm.workers.validation_server",
           "folifarm.validation_client"]


def _imports(*modules: str) -> str:
    return (f"import sys, {', '.join(modules)}\nfrom folifarm.cli import build_parser\n"
            "build_parser()")


def test_no_module_imports_sapien() -> None:
    """One interpreter imports them all (an import only adds modules, so none of them
    imports SAPIEN if all of them together do not); when they do, one interpreter per
    module names the ones that did."""
    if _sapien_imported(_imports(*MODULES)) == "False":
        return
    culprits = [m for m in MODULES if _sapien_imported(_imports(m)) == "True"]
    pytest.fail(f"importing {culprits or MODULES} imports SAPIEN")


def test_sim_package_does_import_sapien() -> None:
    """The check above can fail: the physics package does import SAPIEN when it builds."""
    assert _sapien_imported("import sys\n"
                            "from folifarm.workers.sim.scene import build_sapien_scene\n"
                            "from folifarm.shared.scene import scene_from_dict\n"
                            "build_sapien_scene(scene_from_dict({'obstacles': [], 'object': "
                            "{'radius': 0.03, 'height': 0.1}}))") == "True"
