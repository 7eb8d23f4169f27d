"""Shared memory is off in our Zenoh configuration unless a config file sets it, and stale
segments (old, mapped by no process) are found and removed, live or fresh ones kept."""

from __future__ import annotations

import mmap
import os
import time

from folifarm.shared.shm_hygiene import clean_stale_segments, mapped_files, stale_segments
from folifarm.shared.zenoh_config import ZenohFlags, build_config, shm_configured


def test_shared_memory_is_off_unless_a_config_file_sets_it(tmp_path) -> None:
    assert build_config(ZenohFlags()).get_json("transport/shared_memory/enabled") == "false"
    cfg = tmp_path / "z.json5"
    cfg.write_text('{transport: {shared_memory: {enabled: true}}, '
                   'scouting: {multicast: {enabled: false}}}')
    flags = ZenohFlags(config_file=str(cfg))
    assert shm_configured(flags)
    assert build_config(flags).get_json("transport/shared_memory/enabled") == "true"


def test_only_old_unmapped_segments_are_removed(tmp_path) -> None:
    old, fresh, live = (tmp_path / f"{n}.zenoh" for n in ("1", "2", "3"))
    other = tmp_path / "keep.txt"
    for f in (old, fresh, live, other):
        f.write_bytes(b"\0" * 4096)
    past = time.time() - 3600
    for f in (old, live, other):
        os.utime(f, (past, past))
    with open(live, "r+b") as fh, mmap.mmap(fh.fileno(), 4096) as m:
        mapped = mapped_files()
        assert str(live) in mapped  # this process maps it
        assert stale_segments(tmp_path, 60.0, mapped) == [old]
        assert clean_stale_segments(tmp_path, 60.0, mapped) == 1
        m[0] = 1
    assert not old.exists() and fresh.exists() and live.exists() and other.exists()
