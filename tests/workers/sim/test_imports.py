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


@pytest.mark.parametrize("module", ["folifarm.shared", "folifarm.shared.problem",
                                    "folifarm.shared.timing", "folifarm.shared.plan_file",
                                    "folifarm.coordinator.loop", "folifarm.coordinator.service",
                                    "folifarm.workers.process", "folifarm.cli",
                                    "folifarm.shared.validation",
                                    "folifarm.workers.validation_server",
                                    "folifarm.validation_client"])
def test_module_does_not_import_sapien(module: str) -> None:
    assert _sapien_imported(f"import sys, {module}\nfrom folifarm.cli import build_parser\n"
                            "build_parser()") == "False"


def test_sim_package_does_import_sapien() -> None:
    """The check above can fail: the physics package does import SAPIEN when it builds."""
    assert _sapien_imported("import sys\n"
                            "from folifarm.workers.sim.scene import build_sapien_scene\n"
                            "from folifarm.shared.scene import scene_from_dict\n"
                            "build_sapien_scene(scene_from_dict({'obstacles': [], 'object': "
                            "{'radius': 0.03, 'height': 0.1}}))") == "True"
