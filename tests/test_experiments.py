"""The thesis experiments at small size (2 trials): every acceptance claim, and the outputs."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from test_cli import run_cli

from evgrasp.jobs.experiments import fit_thesis_curve, spearman, thesis_curve


@pytest.fixture(scope="module")
def all_results(tmp_path_factory):
    out = tmp_path_factory.mktemp("experiments")
    proc = run_cli("experiment", "all", "--out", str(out), "--trials", "2", "--seed", "1", "--json")
    assert proc.returncode == 0, proc.stderr
    return out, json.loads(proc.stdout.strip().splitlines()[-1])


def test_gray_patches_darker_fires_more(all_results) -> None:
    _, r = all_results
    s = r["sensitivity"]
    assert len(s["gray"]) >= 8 and len(s["s_s"]) == len(s["gray"])
    assert s["spearman"] <= -0.95
    assert s["darkest_over_lightest"] >= 5
    assert np.all(np.diff(s["s_s"]) < 0)
    for fit in (s["fit"], s["fit_free_exponent"]):
        assert np.isfinite(fit["rmse"]) and fit["a"] > 0
    assert s["fit_free_exponent"]["rmse"] <= s["fit"]["rmse"]


def test_colour_order_blue_green_red(all_results) -> None:
    _, r = all_results
    c = r["color"]
    assert set(c["s_s"]) == {"red", "green", "blue"}
    assert c["s_s"]["blue"] > c["s_s"]["green"] > c["s_s"]["red"]
    assert (
        c["ci95"]["blue"][0] > c["ci95"]["green"][1] > c["ci95"]["green"][0] > c["ci95"]["red"][1]
    )


def test_tape_and_bag_suppress_events(all_results) -> None:
    _, r = all_results
    s = r["reflectance"]["s_s"]
    assert set(s) == {"plate", "tape", "bag"}
    assert s["tape"] <= 0.5 * s["plate"] and s["bag"] <= 0.2 * s["plate"]


def test_accumulation_contrast_rises_peaks_and_falls(all_results) -> None:
    _, r = all_results
    a = r["accumulation"]
    assert a["window_s"] == [0.5, 1.0, 2.0, 10.0, 20.0, 40.0]
    c = np.array(a["contrast"])
    peak = int(np.argmax(c))
    assert c[peak] > c[0] and 0 < peak < len(c) - 1 and c[-1] < c[peak]
    # The thesis's time scales: best at 10-20 s, still >= 0.8 of it at 20 s, weaker at 40 s.
    assert a["best_window_s"] in (10.0, 20.0)
    assert c[4] >= 0.8 * c[peak] and c[5] < c[4]


def test_outputs_for_people(all_results) -> None:
    out, r = all_results
    assert all(all(v for v in checks.values()) for checks in r["checks"].values())
    for name in ("sensitivity_plot", "color_plot", "reflectance_plot", "accumulation_plot",
                 "accumulation_frames", "sensitivity_frame_10s"):  # fmt: skip
        img = cv2.imread(str(out / f"{name}.png"))
        assert img is not None and img.std() > 10, name
    report = (out / "report.md").read_text()
    assert report.count("**Thesis:**") == 4 and "NO" not in report
    assert (out / "results.csv").read_text().count("\n") > 15


def test_fit_recovers_known_constants_and_spearman() -> None:
    refl = np.linspace(0.04, 0.6, 8)
    truth = {"a": 0.8, "b": 40.0, "c": 0.1, "k": 0.5}
    s = thesis_curve(truth, refl)
    fit = fit_thesis_curve(refl, s)
    assert fit["rmse"] < 0.01
    np.testing.assert_allclose(thesis_curve(fit, refl), s, atol=0.01)
    assert spearman(np.arange(5), -np.arange(5)) == pytest.approx(-1)
    assert spearman(np.arange(5), np.array([1, 1, 2, 3, 4])) > 0.9


def test_bad_trials_is_a_clear_error(tmp_path) -> None:
    proc = run_cli("experiment", "color", "--out", str(tmp_path), "--trials", "1")
    assert proc.returncode == 2 and "trials" in proc.stderr and "Traceback" not in proc.stderr
