"""The numba cache folder is named by every kernel source (a cross-file callee that
changed once kept its stale machine code in a caller's cache, issue 27)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from folifarm.shared.numba_cache import kernel_sources, kernels_digest


def _tree(tmp_path: Path) -> Path:
    for rel, text in {"shared/sphere_kernel.py": "import numba\ndef f(): return 1\n",
                      "workers/chain_kernel.py": "from numba import njit\n",
                      "workers/plain.py": "x = 1\n"}.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    return tmp_path


def test_the_digest_changes_with_any_kernel_file_and_only_with_them(tmp_path) -> None:
    root = _tree(tmp_path)
    assert [p.name for p in kernel_sources(root)] == ["sphere_kernel.py", "chain_kernel.py"]
    d0 = kernels_digest(root)
    (root / "workers/plain.py").write_text("x = 2\n")  # no numba: no new cache
    assert kernels_digest(root) == d0
    (root / "shared/sphere_kernel.py").write_text("import numba\ndef f(): return 2\n")
    assert kernels_digest(root) != d0  # the callee changed: every kernel recompiles


def test_the_cache_folder_is_set_before_numba_and_a_users_choice_wins(tmp_path) -> None:
    code = ("import os, sys; import folifarm.shared; assert 'numba' not in sys.modules; "
            "print(os.environ['NUMBA_CACHE_DIR'])")
    env = {**os.environ, "FOLIFARM_CACHE_DIR": str(tmp_path)}
    env.pop("NUMBA_CACHE_DIR", None)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True).stdout.strip()
    assert Path(out).parent == tmp_path / "numba" and len(Path(out).name) == 16
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "mine")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True).stdout.strip()
    assert out == str(tmp_path / "mine")
