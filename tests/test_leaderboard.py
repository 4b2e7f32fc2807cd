"""fourws leaderboard: trains what is missing, resumes or skips what is there, and writes the
table of reward, cost, spin-outs and criteria per row over the seeds."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from agents.eval import leaderboard as lb

TINY = {
    "algo": "ppo", "n_envs": 2, "total_timesteps": 512, "eval_interval": 10_000, "eval_seeds": [0],
    "eval_episodes": 2, "checkpoint_interval": 10_000, "resume_interval_s": 0.0,
    "env_kwargs": {"curriculum": {"episode_duration": 2.5}},
    "algo_kwargs": {"n_steps": 128, "batch_size": 64, "n_epochs": 1, "policy_kwargs": {"net_arch": [8]}},
}


def test_leaderboard_trains_resumes_and_tabulates(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    configs = tmp_path / "configs"
    configs.mkdir()
    (configs / "tiny.yaml").write_text(yaml.safe_dump(TINY))
    entries = (lb.Entry("AnalyticFourWS", None, 0, "baseline"), lb.Entry("tiny_ppo", "tiny.yaml", 512, "tiny PPO"))
    monkeypatch.setattr(lb, "ENTRIES", entries)
    monkeypatch.setattr(lb, "CONFIGS", configs)
    monkeypatch.setattr(lb, "NOISE_SEEDS", (0,))
    monkeypatch.setattr(lb, "HELDOUT_EPISODES", 4)
    out = tmp_path / "lb"
    assert lb.main(["--out", str(out), "--seeds", "2"]) == 0
    runs = [lb._run_dir(out / "runs" / "tiny_ppo" / f"seed{s}") for s in (0, 1)]
    assert all(r is not None and (r / "done.json").exists() for r in runs)
    assert [json.loads((r / "done.json").read_text())["num_timesteps"] for r in runs if r] == [512, 512]
    assert [yaml.safe_load((r / "config.yaml").read_text())["seed"] for r in runs if r] == [0, 1]
    data = json.loads((out / "leaderboard.json").read_text())
    assert [len(data["rows"][e.name]) for e in entries] == [1, 2]
    base = data["rows"]["AnalyticFourWS"][0]
    # the baseline against itself meets all but "take half the room below it where it is outside > 5 %"
    assert base["goals"]["sedan"] == {"met": 5, "judged": 6, "missed": ["time_outside"]}
    md = (out / "leaderboard.md").read_text()
    assert "| tiny_ppo | tiny PPO | 2 | 512 |" in md and " +- " in md
    # a second call trains nothing and evaluates nothing again
    stamps = {p: p.stat().st_mtime_ns for p in out.rglob("leaderboard_eval.json")}
    assert len(stamps) == 2
    assert lb._train_command(entries[1], 0, out / "runs" / "tiny_ppo" / "seed0") is None
    assert lb.main(["--out", str(out), "--seeds", "2", "--no-train"]) == 0
    assert {p: p.stat().st_mtime_ns for p in out.rglob("leaderboard_eval.json")} == stamps
    # an unfinished run (no done.json) is resumed, not started again
    assert runs[0] is not None
    (runs[0] / "done.json").unlink()
    cmd = lb._train_command(entries[1], 0, out / "runs" / "tiny_ppo" / "seed0")
    assert cmd is not None and cmd[-2:] == ["--resume", str(runs[0])]
    assert lb.main(["--only", "nope"]) == 2
