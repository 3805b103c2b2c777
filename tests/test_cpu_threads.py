"""The default CPU thread count: the idle cores (cuvo.cpu_threads)."""

from __future__ import annotations

import os

import pytest

from cuvo import cpu_threads


def _stat(busy_per_core: list[int], idle_per_core: list[int]) -> str:
    lines = [f"cpu  {sum(busy_per_core)} 0 0 {sum(idle_per_core)} 0 0 0 0 0 0"]
    lines += [f"cpu{i} {b} 0 0 {d} 0 0 0 0 0 0" for i, (b, d) in enumerate(zip(busy_per_core, idle_per_core))]
    return "\n".join(lines) + "\nintr 0\n"


def test_idle_cores_from_two_samples_of_proc_stat(tmp_path, monkeypatch):
    stat = tmp_path / "stat"
    samples = iter([_stat([100, 100], [100, 100]), _stat([200, 110], [100, 190])])  # core 0 busy, core 1 90 % idle
    monkeypatch.setattr(cpu_threads, "_cpu_times", lambda path, real=cpu_threads._cpu_times: (
        stat.write_text(next(samples)), real(path))[1])
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1})
    monkeypatch.setattr(cpu_threads.time, "sleep", lambda s: None)
    assert cpu_threads.idle_cores(0.2, stat) == pytest.approx(0.9)


@pytest.mark.parametrize("idle, usable, expected", [(2.0, 2, 2), (1.8, 2, 2), (1.1, 2, 1), (0.2, 2, 1),
                                                     (7.9, 8, 8), (3.5, 8, 3), (16.0, 4, 4)])
def test_threads_for_idle_cores(idle, usable, expected):
    assert cpu_threads.threads_for(idle, usable) == expected


def test_missing_proc_stat_counts_every_core(tmp_path):
    assert cpu_threads.idle_cores(0.0, tmp_path / "nothing") == cpu_threads.usable_cores()


def test_cli_threads_option_wins_over_the_default(monkeypatch):
    import torch

    from cuvo.cli.model_args import apply_threads

    before = torch.get_num_threads()
    monkeypatch.setattr(cpu_threads, "default_threads", lambda: 1)
    try:
        assert apply_threads(None) == 1 and torch.get_num_threads() == 1
        assert apply_threads(2) == 2 and torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)
