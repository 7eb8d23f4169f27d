"""The shipped deploy configs load in Zenoh and keep multicast scouting off; ``folifarm bench
farm`` runs (tiny sizes) and writes its JSON report."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import zenoh

from folifarm.shared.zenoh_config import ZenohFlags, ZenohMode, build_config

DEPLOY = Path(__file__).resolve().parents[2] / "deploy"


@pytest.mark.parametrize("name", ["router.json5", "worker.json5", "secure/router.json5",
                                  "secure/worker.json5", "secure/client.json5"])
def test_deploy_configs_load(name: str) -> None:
    cfg = zenoh.Config.from_file(str(DEPLOY / name))
    assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False
    flags = ZenohFlags(config_file=str(DEPLOY / name), connect=("tcp/127.0.0.1:1",),
                       mode=ZenohMode.CLIENT)
    merged = build_config(flags, wait_for_router=True)
    assert json.loads(merged.get_json("connect/endpoints")) == ["tcp/127.0.0.1:1"]
    assert json.loads(merged.get_json("mode")) == "client"


def test_secure_templates_are_in_step_with_folifarm_secure() -> None:
    from folifarm.secure import access_control
    from folifarm.shared.keys import Keys

    text = (DEPLOY / "secure" / "router.json5").read_text()
    body = json.loads(text[text.index("{"):])
    assert body["access_control"] == access_control(Keys())
    assert body["transport"]["link"]["protocols"] == ["tls"]
    assert body["transport"]["auth"]["usrpwd"]["dictionary_file"].endswith("users.txt")
    assert body["scouting"]["gossip"]["enabled"] is False


def test_default_config_has_multicast_off() -> None:
    cfg = build_config(ZenohFlags(listen=("tcp/127.0.0.1:0",), mode=ZenohMode.ROUTER))
    assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False


@pytest.mark.slow
def test_bench_farm_cli(tmp_path: Path, built_problems) -> None:
    built_problems("simple")
    out = tmp_path / "farm.json"
    r = subprocess.run([sys.executable, "-m", "folifarm.cli", "bench", "farm", "--seeds", "0",
                        "--round-trips", "5", "--batch", "4", "--json", str(out)],
                       capture_output=True, text=True, timeout=300, env=os.environ.copy())
    assert r.returncode == 0, r.stderr
    report = json.loads(out.read_text())
    assert report["dispatch_round_trip"]["median_ms"] > 0
    assert report["overhead"]["runs"][0]["farm_success"]
    assert report["scaling"]["2"]["solved"] == 4


HEADROOM_KEYS = {"dispatch_jobs_per_second", "offer_p99_ms", "ingest_samples_per_second",
                 "coordinator_peak_rss_mb", "false_requeues", "malformed_batches",
                 "dropped_batches", "workers"}


@pytest.mark.slow
def test_bench_farm_simulated_workers_cli(tmp_path: Path, built_problems) -> None:
    built_problems("simple")
    out = tmp_path / "headroom.json"
    r = subprocess.run([sys.executable, "-m", "folifarm.cli", "bench", "farm",
                        "--simulated-workers", "2", "--seconds", "0.5", "--no-raw",
                        "--json", str(out)],
                       capture_output=True, text=True, timeout=300, env=os.environ.copy())
    assert r.returncode == 0, r.stderr
    report = json.loads(out.read_text())
    assert set(report) >= HEADROOM_KEYS and report["workers"] == 2
    assert report["dispatch_jobs_per_second"] > 0 and report["ingest_samples_per_second"] > 0
    assert report["false_requeues"] == 0 and report["malformed_batches"] == 0
    assert report["ingest_counted"]["ledger_exact"]
    d = report["dispatch"]  # the CPU split says who limits the dispatch rate
    assert d["coordinator_cpu_ms_per_job"] > 0 and d["sim_workers_cpu_ms_per_job"] > 0
    assert "CPU per job" in r.stdout
