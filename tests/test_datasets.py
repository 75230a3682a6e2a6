"""Datasets: the same samples from every executor and worker count (Ray included, on a local
instance the test owns), resumption after a killed worker, the lazy reader, and refusals."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from evgrasp.core.errors import UsageError
from evgrasp.datasets import open as open_dataset
from evgrasp.datasets.generate import generate, repair
from evgrasp.datasets.sample import SampleConfig
from evgrasp.datasets.shards import DatasetSpec, shard_name
from evgrasp.jobs.evaluate import evaluate, wilson_interval

SPEC = DatasetSpec(samples=4, shard_size=2, sample=SampleConfig(seed=7, duration=0.2))


def _hashes(folder: Path) -> dict[str, str]:
    manifest = json.loads((folder / "manifest.json").read_text())
    return {k: v["sha256"] for k, v in manifest["shards"].items()}


def _same_samples(a: Path, b: Path) -> None:
    with open_dataset(a) as da, open_dataset(b) as db:
        assert len(da) == len(db) == SPEC.samples
        for i in range(len(da)):
            x, y = da[i], db[i]
            assert x.keys() == y.keys() and x["labels"] == y["labels"]
            for k in ("events", "depth", "mask"):
                assert x[k].tobytes() == y[k].tobytes(), (i, k)


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("ref") / "ds"
    out = generate(folder, SPEC, workers=1, quiet=True)
    assert out["shards_made"] == 2 and out["samples_made"] == 4
    return folder


def test_two_workers_give_byte_identical_shards(reference, tmp_path) -> None:
    folder = tmp_path / "ds"
    generate(folder, SPEC, workers=2, quiet=True)
    assert _hashes(folder) == _hashes(reference)  # the HDF5 files themselves
    _same_samples(folder, reference)


def test_ray_executor_gives_the_same_samples(reference, tmp_path, monkeypatch) -> None:
    ray = pytest.importorskip("ray")
    monkeypatch.chdir(tmp_path)  # Ray workers start in the driver's folder: not the checkout
    from evgrasp.core.workers import worker_env

    with worker_env():
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        folder = tmp_path / "ds"
        out = generate(folder, SPEC, executor="ray", workers=2, quiet=True)
        assert out["executor"] == "ray" and out["shards_made"] == 2
    finally:
        ray.shutdown()
    assert _hashes(folder) == _hashes(reference)
    _same_samples(folder, reference)


def _children(pid: int) -> list[int]:
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(entry))
    return out


def test_a_killed_worker_then_a_rerun_gives_identical_data(reference, tmp_path) -> None:
    folder = tmp_path / "ds"
    cmd = [sys.executable, "-m", "evgrasp.cli", "dataset", "generate", "--out", str(folder),
           "--samples", "4", "--shard-size", "2", "--seed", "7", "--duration", "0.2",
           "--workers", "1", "--quiet"]  # fmt: skip
    # From a folder without the source checkout: the installed package, as a user runs it.
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    deadline = time.monotonic() + 120
    killed = False
    while not killed and time.monotonic() < deadline and proc.poll() is None:
        # Mid-run: the worker has started making samples (its first shard is written, or
        # over 1.5 s of CPU on a slow machine: past its imports) and the last shard is not
        # complete. (CPU time alone missed the window on a fast machine: the worker made
        # both shards within 1.5 s.)
        for child in _children(proc.pid):
            if "spawn_main" in Path(f"/proc/{child}/cmdline").read_text():
                fields = Path(f"/proc/{child}/stat").read_text().rsplit(")", 1)[1].split()
                cpu_s = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
                started = cpu_s > 1.5 or (folder / shard_name(0)).exists()
                if started and not (folder / shard_name(1)).exists():
                    os.kill(child, signal.SIGKILL)
                    killed = True
        time.sleep(0.005)
    _, err = proc.communicate(timeout=120)
    assert killed, "no worker was caught mid-run"
    assert proc.returncode == 2 and "a worker process died" in err and "Traceback" not in err
    assert not (folder / shard_name(1)).exists()
    out = generate(folder, SPEC, workers=1, quiet=True)
    assert out["shards_made"] >= 1
    assert not list(folder.glob(".shard_*"))
    assert _hashes(folder) == _hashes(reference)


def test_reader_is_lazy_and_labels_match_the_events(reference) -> None:
    with open_dataset(reference) as ds:
        s = ds[-1]
        assert ds._open[0] == 1  # only the shard holding the sample is open
        lab = s["labels"]
        assert lab["index"] == 3 and lab["seed"] == 7
        T = np.array(lab["T_cam_cube"])
        assert 0.25 < T[2, 3] < 0.45  # the cube below the camera at the observation pose
        x0, y0, x1, y1 = lab["cube_box_xyxy"]
        assert s["mask"][y0:y1, x0:x1].any() and s["mask"].sum() == (s["mask"] > 0).sum()
        assert lab["events"] == len(s["events"]) and np.all(np.diff(s["events"]["t"]) >= 0)
        with pytest.raises(IndexError):
            ds[len(ds)]
        # The transparent cube over the black sponge is an event hole: fewer events per pixel
        # inside its silhouette than on the sponge around it, in every sample, and by over 2x
        # on average (one 0.2 s sample ranges 0.2-0.7 with the scene's random light and shade).
        ratios = [_hole_contrast(ds[i]) for i in range(len(ds))]
        assert max(ratios) < 1.0 and np.mean(ratios) < 0.5, ratios


def _hole_contrast(s: dict) -> float:
    """Events per pixel inside the cube's mask over those in a 20 px ring around it."""
    x0, y0, x1, y1 = s["labels"]["cube_box_xyxy"]
    ev = s["events"]
    ring = np.zeros_like(s["mask"])
    ring[max(y0 - 20, 0) : y1 + 20, max(x0 - 20, 0) : x1 + 20] = 1
    ring[s["mask"] > 0] = 0
    inside = (s["mask"][ev["y"], ev["x"]] > 0).sum() / s["mask"].sum()
    return float(inside / ((ring[ev["y"], ev["x"]] > 0).sum() / ring.sum()))


def test_other_datasets_and_foreign_folders_are_refused(reference, tmp_path) -> None:
    other = DatasetSpec(SPEC.samples, SPEC.shard_size, SampleConfig(seed=8, duration=0.2))
    with pytest.raises(UsageError, match=r"holds another dataset.*seed"):
        generate(reference, other, quiet=True)
    foreign = tmp_path / "photos"
    foreign.mkdir()
    (foreign / "cat.png").write_bytes(b"png")
    with pytest.raises(UsageError, match="not empty and holds no evgrasp dataset"):
        generate(foreign, SPEC, quiet=True)


def test_verify_finds_and_redoes_a_damaged_shard(reference, tmp_path) -> None:
    import shutil

    folder = tmp_path / "ds"
    shutil.copytree(reference, folder)
    path = folder / shard_name(1)
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    checked = repair(folder)
    assert checked["damaged"] == [1] and not path.exists()
    assert generate(folder, SPEC, quiet=True)["shards_made"] == 1
    assert _hashes(folder) == _hashes(reference)


def test_wilson_interval() -> None:
    lo, hi = wilson_interval(98, 100)
    assert 0.92 < lo < 0.95 and 0.99 < hi < 1.0
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == 1.0


def test_evaluate_reports_rate_interval_and_replayable_failures() -> None:
    out = evaluate(2, 0, window=1.0, workers=1, quiet=True)
    assert out["episodes"] == 2 and 0 <= out["ci95"][0] <= out["success_rate"] <= out["ci95"][1]
    assert sum(out["failures_by_phase"].values()) == 2 - out["successes"]
    for f in out["failed_seeds"]:
        assert f["replay"] == f"evgrasp demo --seed {f['seed']} --episodes 1"


def test_a_full_disk_is_a_clear_error_and_leaves_no_shard(tmp_path) -> None:
    """A 600 kB tmpfs (needs root and mount rights; skipped elsewhere)."""
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=600k", "tmpfs", str(mnt)],
                          capture_output=True)  # fmt: skip
    if done.returncode:
        pytest.skip("cannot mount a small tmpfs here")
    try:
        cmd = [sys.executable, "-m", "evgrasp.cli", "dataset", "generate", "--out",
               str(mnt / "ds"), "--samples", "2", "--shard-size", "2", "--duration", "0.5",
               "--quiet"]  # fmt: skip
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=tmp_path)
        assert proc.returncode == 2 and "Traceback" not in proc.stderr
        assert "cannot write shard 0" in proc.stderr and "No space left" in proc.stderr
        assert sorted(p.name for p in (mnt / "ds").iterdir()) == ["manifest.json"]
        assert json.loads((mnt / "ds" / "manifest.json").read_text())["shards"] == {}
    finally:
        subprocess.run(["umount", str(mnt)], check=False)
