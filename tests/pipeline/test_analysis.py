"""Analysis of one movie: torque, wingbeats, timing, controller fit, summary and CLI."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from pipeline.accuracy import front_stroke_per_beat
from pipeline.analysis import analyze_table, fit_controller, perturbation_timing
from pipeline.analysis.summary import window_mean, window_rate
from pipeline.analysis.torque import quasi_steady_torque
from pipeline.analysis.wingbeats import find_wingbeats
from pipeline.cli import cli
from pipeline.errors import InputError
from pipeline.sim.dynamics import Controller
from pipeline.sim.generate import GenerateOptions, generate_movie
from pipeline.tables import sweep_deg, wrap_deg
from pipeline.validation import compare_fit

SAMPLE = Path(__file__).resolve().parents[2] / "sample_data" / "pitch-up"


@pytest.fixture(scope="module")
def truth():
    return pd.read_csv(SAMPLE / "truth.csv")


def test_torque_from_kinematics_is_the_simulators(truth):
    q = quasi_steady_torque(truth, 8000.0)[:, 1] * 1e9
    ref = truth["pitch_torque_nNm"].to_numpy()
    err = np.sqrt(np.mean((q - ref)[2:-2] ** 2))
    assert err < 0.02 * np.ptp(ref)


def test_controller_fit_is_exact_on_exact_data(rng):
    t = np.arange(-20, 80, 0.125)
    dtheta = 25 * np.exp(-(((t - 18) / 12) ** 2)) * (t > 0)
    rate = np.gradient(dtheta, t / 1e3)
    tb = np.arange(-8, 70, 4.0) + rng.uniform(0, 4)
    k_i, k_p, delay = 0.4, 8.0, 5.5
    dphi = k_i * np.interp(tb - delay, t, dtheta) + k_p * np.interp(tb - delay, t, rate) / 1e3
    fit = fit_controller(tb, dphi, t, dtheta, rate)
    assert fit.K_i == pytest.approx(k_i, abs=1e-6)
    assert fit.K_p_ms == pytest.approx(k_p, abs=1e-5)
    assert fit.delta_T_ms == pytest.approx(delay, abs=1e-9)
    assert fit.rms_deg < 1e-6
    noisy = dphi + rng.normal(0, 1.0, len(dphi))
    fit = fit_controller(tb, noisy, t, dtheta, rate)
    assert fit.K_i_ci[0] <= fit.K_i <= fit.K_i_ci[1]
    assert fit.delta_T_ms_ci[0] <= fit.delta_T_ms <= fit.delta_T_ms_ci[1]
    p_only = fit_controller(tb, dphi, t, dtheta, rate, kind="p")
    assert p_only.K_i == 0.0 and p_only.rms_deg > 0
    with pytest.raises(ValueError, match="too few"):
        fit_controller(tb[:3], dphi[:3], t, dtheta, rate)


def test_wingbeat_means_of_a_known_signal():
    t = np.arange(-20, 20, 0.125)
    x = 3.0 + 2.0 * t + 5.0 * np.sin(2 * np.pi * t / 4.0)  # the oscillation averages out
    m, r = window_mean(t, x, 4.0), window_rate(t, x, 4.0)
    inside = np.abs(t) <= 17.9
    np.testing.assert_allclose(m[inside], (3.0 + 2.0 * t)[inside], atol=2e-3)
    np.testing.assert_allclose(r[inside], 2000.0, rtol=1e-9, atol=1e-6)
    assert np.isnan(m[0]) and np.isnan(r[-1])


def test_front_stroke_angle_is_read_at_its_flip():
    # φ_front falls by 2° per beat: the minimum over a whole beat would be the next flip's
    # approach (lower than this flip); the value at the flip is what the controller set
    fps, f = 8000.0, 250.0
    t = np.arange(0, 40, 1000 / fps)
    front = 30.0 - 0.5 * t
    g = np.cos(2 * np.pi * f * t / 1000)  # +1 at the front flips (t = 0, 4, 8... ms)
    stroke = front + (170.0 - front) * (1 - g) / 2
    beats = find_wingbeats(t, stroke, stroke)
    np.testing.assert_allclose(beats.phi_front["mean"], 30.0 - 0.5 * beats.t_ms, atol=0.05)
    np.testing.assert_allclose(beats.phi_back["mean"], 170.0, atol=0.05)


def test_a_stroke_past_180_is_the_back_most_not_the_front_most():
    """A back reversal at 185° reads -175° in the files' range: the wingbeats (and the
    accuracy's per-beat φ_front) read it in the sweep's range, so no false flip appears and
    φ_front and φ_back stay where they are; φ_back is written back in the files' range."""
    fps, f = 8000.0, 250.0
    t = np.arange(0, 40, 1000 / fps)
    g = np.cos(2 * np.pi * f * t / 1000)
    stroke = 20.0 + (185.0 - 20.0) * (1 - g) / 2
    wrapped = wrap_deg(stroke)
    assert wrapped.min() < -170  # as a file holds it
    np.testing.assert_allclose(sweep_deg(wrapped), stroke, atol=1e-9)
    beats = find_wingbeats(t, wrapped, wrapped)
    assert len(beats) == len(find_wingbeats(t, stroke, stroke)) == 8  # flips 32 ... 288
    np.testing.assert_allclose(beats.phi_front["mean"], 20.0, atol=0.05)
    np.testing.assert_allclose(beats.phi_back["mean"], 185.0, atol=0.05)
    flips = beats.start
    np.testing.assert_allclose(front_stroke_per_beat(wrapped, flips), 20.0, atol=0.05)
    # the analysis: changes of φ_back from its baseline are taken in the sweep's range,
    # the angle written in the files' range
    table = pd.DataFrame({"frame": np.arange(len(t)), "t_ms": t,
                          "body_pitch_deg": 45.0 + 0.0 * t,
                          "left_stroke_deg": wrapped, "right_stroke_deg": wrapped})
    for c in ("x_mm", "y_mm", "z_mm", "body_yaw_deg", "body_roll_deg", "left_deviation_deg",
              "right_deviation_deg"):
        table[c] = 0.0
    table["left_pitch_deg"] = table["right_pitch_deg"] = 90.0 + 50.0 * g
    wb, _ = analyze_table(table, fps, 0)
    np.testing.assert_allclose(wb["phi_back_deg"], -175.0, atol=0.05)
    np.testing.assert_allclose(wb["delta_phi_back_deg"], 0.0, atol=0.05)


@pytest.mark.slow
def test_closed_loop_on_truth_with_other_gains(tmp_path):
    # a fly with gains far from the paper's means; only its truth.csv is used (tiny images,
    # a pulse given rather than searched for)
    ctrl = Controller(k_i=0.5, k_p_ms=10.0, delay_ms=4.0)
    movie = generate_movie(tmp_path / "m", GenerateOptions(
        scenario="pitch-down", controller=ctrl, seed=5, image_size=(48, 48), mm_per_px=0.3,
        pulse_accel=-1.3e4), progress=False)
    _, s = analyze_table(pd.read_csv(movie / "truth.csv"), 8000.0,
                         json.loads((movie / "truth.json").read_text())["onset_frame"])
    cmp = compare_fit(s["controller"], {"K_i": 0.5, "K_p_ms": 10.0, "delta_T_ms": 4.0})
    assert abs(cmp["error"]["K_i"]) <= 0.05 and abs(cmp["error"]["K_p_ms"]) <= 0.5
    assert abs(cmp["error"]["delta_T_ms"]) <= 0.5
    assert all(cmp["covered"].values())


def test_timing_on_a_known_response():
    t = np.arange(-10, 100, 0.125)
    pitch = 45 + 30 * np.where(t > 0, (t / 15) * np.exp(1 - t / 15), 0.0)
    beat_t = np.arange(-8, 100, 4.0)
    dphi = np.where(beat_t > 9, 6.0, 0.0)
    tm = perturbation_timing(t, pitch, beat_t, dphi)
    assert tm.pitch_ref_deg == pytest.approx(45.0)
    assert tm.max_deflection_deg == pytest.approx(30.0, abs=0.5)
    assert tm.max_deflection_ms == pytest.approx(15.0, abs=1.0)
    # 10 % of the peak: (t/15) e^(1-t/15) = 0.1 at t ≈ 73.4 ms
    assert tm.correction_time_ms == pytest.approx(73.4, abs=1.0)
    assert tm.latency_ms == 12.0


def test_sample_truth_analysis(truth):
    wb, s = analyze_table(truth, 8000.0, 80)
    assert list(wb.columns[:8]) == ["beat", "t_ms", "phi_front_deg", "phi_back_deg",
                                    "delta_phi_front_deg", "body_pitch_deg",
                                    "body_pitch_rate_deg_s", "pitch_torque_nNm"]
    assert s["max_pitch_deflection_deg"] == pytest.approx(25, abs=1.5)
    assert 5 <= s["latency_ms"] <= 15
    assert 30 <= s["correction_time_ms"] <= 50
    c = s["controller"]
    # the simulated fly: K_i 0.3, K_p 7 ms, ΔT 6 ms; exact kinematics recover them far
    # inside the paper's population spread (0.15, 2.1 ms, 1.7 ms), within their intervals
    true = {"K_i": 0.3, "K_p_ms": 7.0, "delta_T_ms": 6.0}
    cmp = compare_fit(c, true)
    assert abs(cmp["error"]["K_i"]) <= 0.05 and abs(cmp["error"]["K_p_ms"]) <= 0.5
    assert abs(cmp["error"]["delta_T_ms"]) <= 0.5
    assert all(cmp["covered"].values())


def test_no_perturbation_gives_no_controller(truth):
    calm = truth[truth.t_ms < 0].copy()
    calm = pd.concat([calm] * 4, ignore_index=True)
    calm["frame"] = np.arange(len(calm))
    _, s = analyze_table(calm, 8000.0, 100)
    assert s["controller"] is None and "no perturbation" in s["controller_reason"]
    assert s["latency_ms"] is None


def test_bad_tables(truth, tmp_path):
    with pytest.raises(InputError, match="missing column"):
        analyze_table(truth.drop(columns=["left_stroke_deg"]), 8000.0, 80)
    with pytest.raises(InputError, match="wingbeats"):
        analyze_table(truth.iloc[:40], 8000.0, 10)
    runner = CliRunner()
    r = runner.invoke(cli, ["analyze", str(tmp_path / "nope.csv"), "--fps", "8000",
                            "--onset-frame", "0", "-o", str(tmp_path / "out")])
    assert r.exit_code == 1 and "kinematics file not found" in r.output
    r = runner.invoke(cli, ["analyze", str(SAMPLE / "truth.csv"), "--fps", "8000",
                            "--onset-frame", "80", "-o", str(tmp_path / "out")])
    assert r.exit_code == 0, r.output
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    for key in ("latency_ms", "correction_time_ms", "max_pitch_deflection_deg", "controller"):
        assert key in s
    assert set(s["controller"]) >= {"K_i", "K_p_ms", "delta_T_ms", "K_i_ci", "K_p_ms_ci",
                                    "delta_T_ms_ci", "rms_deg", "n_beats"}


def test_rows_in_any_order_give_the_same_analysis(truth, rng):
    _, ref = analyze_table(truth, 8000.0, 80)
    shuffled = truth.sample(frac=1.0, random_state=np.random.RandomState(rng.integers(2**31)))
    _, got = analyze_table(shuffled, 8000.0, 80)
    assert got["latency_ms"] == ref["latency_ms"] and got["frames_missing"] == 0
    assert got["controller"]["K_i"] == ref["controller"]["K_i"]
    # frames left out by a tracker: reported, and the time axis stays that of the frames
    holes = truth.drop(index=range(200, 206))
    _, got = analyze_table(holes, 8000.0, 80)
    assert got["frames_missing"] == 6
    assert got["latency_ms"] == pytest.approx(ref["latency_ms"], abs=0.5)


@pytest.mark.parametrize("change, message", [
    (lambda t: pd.concat([t, t.iloc[[5, 9]]]), "duplicate frame.s. 5, 9"),
    (lambda t: t.assign(frame=t.frame.where(t.index != 3)), r"frame must be a whole number "
                                                            r"in every row \(row 5: nan\)"),
    (lambda t: t.assign(frame=t.frame + 0.5), "frame must be a whole number"),
    (lambda t: t.astype({"left_pitch_deg": object}).assign(
        left_pitch_deg=lambda d: d.left_pitch_deg.where(d.index != 7, "x")),
     r"left_pitch_deg is not a number in row 9 \('x'\)"),
    (lambda t: t.assign(x_mm=t.x_mm.where(t.index != 2, np.inf)), "x_mm is infinite in row 4"),
    (lambda t: t.iloc[100:], r"the onset frame 80 is outside the table's frames 100\.\.439"),
    (lambda t: t.iloc[:0], "no rows"),
    (lambda t: t.assign(frame=t.frame.where(t.index != 439, 10**7)),
     r"frames 0\.\.10000000 for 440 rows: most frame numbers are missing"),
])
def test_bad_numbers_are_named(truth, change, message):
    with pytest.raises(InputError, match=message) as err:
        analyze_table(change(truth), 8000.0, 80, name="k.csv")
    assert str(err.value).startswith("k.csv: ") and "\n" not in str(err.value)


def test_analyze_never_overwrites_with_a_failed_run(truth, tmp_path):
    runner = CliRunner()
    out = tmp_path / "out"
    args = ["analyze", str(SAMPLE / "truth.csv"), "-o", str(out)]
    assert runner.invoke(cli, [*args, "--fps", "8000", "--onset-frame", "80"]).exit_code == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    for bad in (["--fps", "inf", "--onset-frame", "80"], ["--fps", "nan", "--onset-frame", "80"],
                ["--fps", "8000", "--onset-frame", "500"]):
        r = runner.invoke(cli, [*args, *bad])
        assert r.exit_code != 0 and "Traceback" not in r.output, (bad, r.output)
        assert len(r.output.strip().splitlines()) <= 3, r.output  # click's usage + one line
        assert {p.name: p.read_bytes() for p in out.iterdir()} == before
