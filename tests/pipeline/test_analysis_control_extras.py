"""The paper's remaining analyses (issue 14): which wing angle corrects pitch (Fig. 4), the
peak corrective acceleration against the stroke angles (Fig. 5a-b), the controller model
comparison, and tethered flies under a sinusoidal pitch (the supplement)."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from scipy.integrate import trapezoid

from hullrec.morphology import Morphology
from pipeline.analysis import analyze_file, analyze_table
from pipeline.analysis.acceleration import peak_pitch_acceleration
from pipeline.analysis.attribution import beat_still_torque, wing_angle_attribution
from pipeline.analysis.models import compare_controllers
from pipeline.analysis.sinusoid import fit_sinusoid, pitch_derivatives
from pipeline.analysis.summary import controller_inputs, window_mean, window_rate
from pipeline.analysis.wingbeats import find_wingbeats
from pipeline.cli import cli
from pipeline.report import fig5_statistics, write_experiment_report, write_movie_report
from pipeline.sim import dynamics as dyn

SAMPLE = Path(__file__).resolve().parents[2] / "sample_data" / "pitch-up"


@pytest.fixture(scope="module")
def truth():
    return pd.read_csv(SAMPLE / "truth.csv")


@pytest.fixture(scope="module")
def analysed(truth):
    """The sample's exact kinematics (a simulated PI fly: K_i 0.3, K_p 7 ms, ΔT 6 ms)."""
    return analyze_table(truth, 8000.0, 80)


# --- Fig. 4: which wing angle corrects ---------------------------------------------------

def test_on_the_simulator_the_stroke_does_all_the_correcting(analysed):
    # the simulated fly moves only φ_front: the deviation and wing pitch of a corrective beat
    # are those of a steady one
    a = analysed[1]["attribution"]
    shares = {c["label"]: c["share_pct"] for c in a["combinations"]}
    assert len(shares) == 8
    for label, share in shares.items():
        assert share == pytest.approx(100.0 if "stroke" in label else 0.0, abs=1.0), label
    assert a["baseline_t_ms"] < 0 <= a["corrective_t_ms"]
    assert a["direction"] == -1 and a["correction_deg"] > 0.5  # pitched up: corrects nose down


def _still_flapping(t_ms, deviation_from_ms=None, theta_m_deg=15.0):
    """A body held at 45° flapping the simplified stroke, the deviation oscillating
    (θm) from ``deviation_from_ms`` on; front flips fall on frames 3 ms + 4k ms."""
    st = dyn.WingStroke()
    t = np.asarray(t_ms) / 1e3
    phi, _, eta, _, _ = dyn.stroke_angles(t, st)
    dev = dyn.stroke_angles(t, replace(st, thetam_deg=theta_m_deg))[1]
    theta = np.where(np.asarray(t_ms) >= deviation_from_ms, dev, 0.0)
    n = len(t)
    z = np.zeros(n)
    return pd.DataFrame({
        "frame": np.arange(n), "x_mm": z, "y_mm": z, "z_mm": z, "body_yaw_deg": z,
        "body_pitch_deg": z + 45.0, "body_roll_deg": z,
        **{f"{s}_{q}_deg": np.degrees(v) for s in ("left", "right")
           for q, v in (("stroke", phi), ("deviation", theta), ("pitch", eta))}})


def test_a_deviation_change_alone_is_found_as_such():
    fps = 8000.0
    t = np.arange(-12.0, 20.0, 1000 / fps)
    table = _still_flapping(t, deviation_from_ms=3.0)
    beats = find_wingbeats(t, table.left_stroke_deg.to_numpy(), table.right_stroke_deg.to_numpy())
    base = int(np.flatnonzero(beats.t_ms < -4)[0])
    corr = int(np.flatnonzero(beats.t_ms >= 3)[0])
    torque = beat_still_torque(table, beats, fps)
    # the deflection the deviation change would correct
    deflection = -np.sign(torque[corr] - torque[base]) * 20.0
    a = wing_angle_attribution(table, beats, fps, deflection, baseline_beat=base,
                               corrective_beat=corr)
    assert abs(a.correction_deg) > 0.05
    for angles, share in (((), 0), (("stroke",), 0), (("pitch",), 0), (("stroke", "pitch"), 0),
                          (("deviation",), 100), (("deviation", "pitch"), 100),
                          (("stroke", "deviation"), 100)):
        assert a.share(*angles) == pytest.approx(share, abs=1e-6), angles
    # the pitch change from rest over one beat is the double integral of the torque
    assert a.combinations[-1].delta_pitch_deg == pytest.approx(a.correction_deg)


def test_attribution_refuses_what_it_cannot_do(truth):
    t = 1000 * (truth.frame.to_numpy() - 80) / 8000.0
    beats = find_wingbeats(t, truth.left_stroke_deg.to_numpy(), truth.right_stroke_deg.to_numpy())
    with pytest.raises(ValueError, match="no pitch deflection"):
        wing_angle_attribution(truth, beats, 8000.0, 0.0)
    with pytest.raises(ValueError, match=r"beat 99 is not one of"):
        wing_angle_attribution(truth, beats, 8000.0, 20.0, corrective_beat=99)
    gappy = truth.copy()
    gappy.loc[gappy.t_ms < 0, "left_pitch_deg"] = np.nan
    with pytest.raises(ValueError, match="no non-manoeuvring wingbeat"):
        wing_angle_attribution(gappy, beats, 8000.0, 20.0)


def test_still_body_torque_matches_the_simulators_model():
    # the same model as the simulator's cycle mean for a body at rest
    from pipeline.aero import still_body_pitch_torque

    m, st = Morphology(), dyn.WingStroke()
    t = np.linspace(0, st.period, 801)
    for pf in (20.0, 35.0):
        phi, theta, eta, _, _ = dyn.stroke_angles(t, st, pf)
        tau = still_body_pitch_torque(t, {"left": (phi, theta, eta),
                                          "right": (phi, theta, eta)}, m)
        ref = dyn.cycle_mean_load(st, m, 45.0, pf, n=720)[1][1]
        assert trapezoid(tau, t) / st.period == pytest.approx(ref, rel=2e-3)


# --- Fig. 5a-b: peak corrective acceleration -----------------------------------------------

def test_peak_acceleration_of_a_parabola_under_the_stroke_oscillation():
    t = np.arange(-10.0, 40.0, 0.125)
    pitch = 65.0 - 0.05 * (t - 15.3) ** 2 + 0.7 * np.sin(2 * np.pi * t / 4.0 + 0.4)
    beat_t = np.arange(-9.0, 40.0, 4.0)
    front, back = np.arange(len(beat_t)) * 1.0, -np.arange(len(beat_t)) * 0.5
    p = peak_pitch_acceleration(t, window_mean(t, pitch, 4.0), 20.0, beat_t, front, back, 4.0)
    assert p.pitch_acceleration_rad_s2 == pytest.approx(np.radians(-0.1) * 1e6, rel=1e-6)
    assert p.t_ms == pytest.approx(15.3, abs=1e-6)
    k = int(np.flatnonzero(beat_t <= 15.3)[-1])
    assert p.beat == k and p.delta_phi_front_deg == front[k] and p.delta_phi_back_deg == back[k]
    with pytest.raises(ValueError, match="no pitch deflection"):
        peak_pitch_acceleration(t, pitch, 0.0, beat_t, front, back, 4.0)


def test_peak_acceleration_of_the_sample(analysed):
    wb, s = analysed
    peak = s["peak_acceleration"]
    assert 14 < peak["t_ms"] < 21  # the pitch maximum of the sample (about 17.5 ms)
    # corrective (nose down), and as large as the quasi-steady torque of the beats around it
    acc = wb.pitch_acceleration_rad_s2.to_numpy()
    k = peak["beat"]
    assert peak["pitch_acceleration_rad_s2"] < 0
    assert min(acc[k - 1:k + 2]) - 500 < peak["pitch_acceleration_rad_s2"] < \
        max(acc[k - 1:k + 2]) + 500
    assert abs(peak["delta_phi_back_deg"]) < 0.1 < peak["delta_phi_front_deg"]


def test_fig5_statistics_of_known_lines():
    dphi = np.array([-10.0, -4.0, 3.0, 8.0, 15.0])
    table = pd.DataFrame({"movie": list("abcde"), "peak_delta_phi_front_deg": dphi,
                          "peak_delta_phi_back_deg": [0.0, 1.0, 0.0, 1.0, 0.0],
                          "peak_acceleration_rad_s2": -300.0 * dphi + 50.0})
    st = fig5_statistics(table)
    assert st["front"]["r2"] == pytest.approx(1.0) and st["front"]["n"] == 5
    assert st["front"]["slope"] == pytest.approx(-300.0)
    assert st["back"]["r2"] < 0.2
    # the model: a larger front or back stroke angle both pitch the fly down
    assert st["model_slope_front"] < -100 and st["model_slope_back"] < -100


# --- controller models ---------------------------------------------------------------------

def _beats_of_a_law(rng, k_i, k_p, k_d, delay, noise=0.3):
    t = np.arange(-20, 80, 0.125)
    pitch = 45 + 25 * np.exp(-t / 25) * np.sin(2 * np.pi * t / 45) * (t > 0)
    period = 4.0
    dtheta, rate = controller_inputs(t, pitch, period, 45.0)
    accel = window_rate(t, rate, period)
    tb = np.arange(-8, 70, period) + 1.3
    q = tb - delay
    law = (k_i * np.interp(q, t, np.nan_to_num(dtheta)) + k_p * np.interp(q, t, np.nan_to_num(
        rate)) / 1e3 + k_d * np.interp(q, t, np.nan_to_num(accel)) / 1e6)
    return tb, law + rng.normal(0, noise, len(tb)), t, dtheta, rate, accel


@pytest.mark.parametrize("true, gains", [("pi", (0.3, 7.0, 0.0)), ("pd", (0.0, 7.0, 40.0)),
                                         ("p", (0.0, 8.0, 0.0))])
def test_model_comparison_finds_the_law(rng, true, gains):
    tb, y, t, d, r, a = _beats_of_a_law(rng, *gains, delay=6.0)
    cmp = compare_controllers(tb, y, t, d, r, a)
    aic = {f.name: f.aic for f in cmp.fits}
    best = min(aic.values())
    assert aic[true] - best < 2  # the true law is never rejected
    for name in ("p", "i", "pd", "pi"):  # a law lacking a true term is
        lacks = {"p": "id", "i": "pd", "pd": "i", "pi": "d"}[name]
        if any(g != 0 and term in lacks for g, term in zip(gains, "ipd", strict=True)):
            assert aic[name] - best > 10, name
    assert cmp.fit(true).delta_T_ms == pytest.approx(6.0, abs=0.3)
    assert cmp.preferred_reading == "continuous"  # 6 ms is a beat and a half


def test_model_comparison_of_a_once_per_wingbeat_controller(rng):
    # inputs: means over the wingbeat between the two back flips before each front flip
    t = np.arange(-20, 80, 0.125)
    pitch = 45 + 25 * np.exp(-t / 25) * np.sin(2 * np.pi * t / 45) * (t > 0)
    tb = np.arange(-8, 70, 4.0) + 1.3
    back = tb + 2.0
    dtheta, rate = controller_inputs(t, pitch, 4.0, 45.0)
    lo, hi = back - 8.0, back - 4.0  # [back flip of beat k-2, of beat k-1]
    cum = np.concatenate([[0], np.cumsum(0.5 * np.diff(t) * (pitch[1:] + pitch[:-1] - 90))])
    mean = (np.interp(hi, t, cum) - np.interp(lo, t, cum)) / 4.0
    mrate = (np.interp(hi, t, pitch) - np.interp(lo, t, pitch)) / 4e-3
    y = 0.3 * mean + 7.0 * mrate / 1e3 + rng.normal(0, 0.3, len(tb))
    cmp = compare_controllers(tb, y, t, dtheta, rate, window_rate(t, rate, 4.0),
                              raw_delta_pitch_deg=pitch - 45, back_flip_ms=back)
    wb = cmp.fit("pi_wingbeat")
    assert wb.lag_beats == 1 and wb.gains["K_i"] == pytest.approx(0.3, abs=0.03)
    # a continuous delay of one wingbeat reads the same inputs: the two cannot be told apart
    assert cmp.preferred_reading in ("wingbeat", "either")
    assert cmp.fit("pi").delta_T_ms == pytest.approx(4.0, abs=0.3)


def test_model_comparison_on_the_sample(analysed):
    m = analysed[1]["controller_models"]
    assert m["best_aic"] == "pi" and m["best_bic"] == "pi"
    assert m["preferred_reading"] == "continuous"
    pi = m["models"]["pi"]
    assert pi["K_i"] == pytest.approx(0.3, abs=0.05) and pi["K_p_ms"] == pytest.approx(7, abs=0.5)
    assert pi["delta_T_ms"] == pytest.approx(6, abs=0.5)
    assert m["models"]["p"]["aic"] - pi["aic"] > 10 and m["models"]["i"]["aic"] - pi["aic"] > 10


# --- tethered flies under a sinusoidal pitch --------------------------------------------------

def _tethered(forcing, k_p=8.0, delay=6.0, end_ms=1260.0, fps=8000.0):
    cfg = dyn.FlightConfig(controller=dyn.Controller("pi", 0.3, k_p, delay), end_ms=end_ms,
                           fps=fps)
    return dyn.simulate_tethered(cfg, forcing)


def test_a_tethered_fly_answers_its_imposed_pitch():
    f = dyn.PitchForcing((25.0,), (630.0,))
    r = _tethered(f, end_ms=700.0, fps=2000.0)
    t = r.t
    assert np.degrees(r.pitch) == pytest.approx(45 + 25 * np.sin(2 * np.pi * t / 0.63))
    assert not r.x.any() and not r.vz.any()
    # wingbeat means centred 6 ms back barely differ from the values there (630 ms period)
    q = t - 6e-3
    law = 0.3 * f.deflection_deg(q) + 8e-3 * f.rate_deg_s(q)
    np.testing.assert_allclose(r.phi_front - r.stroke.phi_front_deg, law, atol=0.01)
    with pytest.raises(ValueError, match="no torque pulse"):
        dyn.simulate_tethered(dyn.FlightConfig(pulse=dyn.Pulse(1e3)), f)
    with pytest.raises(ValueError, match="one period for every amplitude"):
        dyn.PitchForcing((25.0, 5.0), (630.0,))


def test_fit_sinusoid_recovers_the_papers_gains(rng):
    r = _tethered(dyn.PitchForcing((25.0,), (630.0,)))
    t, pitch = r.t * 1e3, np.degrees(r.pitch)
    wing = r.phi_front + rng.normal(0, 1.0, len(t))  # 1° measurement noise
    fit = fit_sinusoid(t, pitch, wing, delay_ms=6.0)
    assert fit.K_i == pytest.approx(0.3, rel=0.05) and fit.K_p_ms == pytest.approx(8.0, rel=0.05)
    assert fit.r2 > 0.9
    # a single sine: θ̈ = −ω² Δθ, the acceleration term cannot be told from the integral one
    assert not fit.pid_identifiable and fit.p_value is None and "cannot be tested" in fit.verdict
    # the paper's no-delay fit reads the delay into the gains: K_p − K_i ΔT
    fit0 = fit_sinusoid(t, pitch, wing)
    assert fit0.K_p_ms == pytest.approx(8.0 - 0.3 * 6.0, rel=0.05)
    assert fit0.K_i == pytest.approx(0.3, rel=0.05)


def test_the_acceleration_term_is_tested_under_two_frequencies(rng):
    f = dyn.PitchForcing((25.0, 5.0), (630.0, 90.0))
    r = _tethered(f)
    t, pitch = r.t * 1e3, np.degrees(r.pitch)
    wing = r.phi_front + rng.normal(0, 1.0, len(t))
    fit = fit_sinusoid(t, pitch, wing, delay_ms=6.0)
    assert fit.pid_identifiable
    assert fit.K_i == pytest.approx(0.3, rel=0.05) and fit.K_p_ms == pytest.approx(8.0, rel=0.05)
    assert fit.p_value > 0.05 and fit.delta_aic > 0 and "adds nothing" in fit.verdict
    # a fly that does use the acceleration: the term is found, with its gain
    _, accel = pitch_derivatives(t, pitch)
    k_d = 30.0  # ms²
    with_d = wing + k_d * np.interp(t - 6.0, t, accel) / 1e6
    fit_d = fit_sinusoid(t, pitch, with_d, delay_ms=6.0)
    assert fit_d.p_value < 1e-6 and fit_d.K_d_ms2 == pytest.approx(k_d, rel=0.1)
    # an unmodelled delay masquerades as an acceleration term: K_d ≈ −K_p ΔT + K_i ΔT²/2
    fit0 = fit_sinusoid(t, pitch, wing)
    assert fit0.p_value < 1e-6
    assert fit0.K_d_ms2 == pytest.approx(-8.0 * 6.0 + 0.3 * 36 / 2, rel=0.05)


def test_pitch_derivatives_of_a_sine():
    t = np.arange(0, 1000, 0.5)
    w = 2 * np.pi / 630e-3
    x = 25 * np.sin(w * t / 1e3)
    rate, accel = pitch_derivatives(t, x)
    inner = slice(40, -40)
    np.testing.assert_allclose(rate[inner], 25 * w * np.cos(w * t / 1e3)[inner], atol=0.05)
    np.testing.assert_allclose(accel[inner], -w * w * x[inner], atol=2.0)
    uneven = np.unique(np.concatenate([t[::3], t[1::7]]))
    rate_u, accel_u = pitch_derivatives(uneven, 25 * np.sin(w * uneven / 1e3))
    mid = slice(10, -10)
    np.testing.assert_allclose(rate_u[mid], 25 * w * np.cos(w * uneven / 1e3)[mid], atol=0.5)
    assert np.max(np.abs(accel_u[mid] + w * w * 25 * np.sin(w * uneven / 1e3)[mid])) < 30


# --- commands and figures ---------------------------------------------------------------------

def test_simulate_sine_and_fit_sinusoid_commands(tmp_path):
    runner = CliRunner()
    csv = tmp_path / "tethered.csv"
    res = runner.invoke(cli, ["simulate", "--sine-deg", "25", "--sine-period-ms", "630",
                              "--kp-ms", "8", "--fps", "2000", "-o", str(csv)])
    assert res.exit_code == 0, res.output
    assert "tethered" in res.output and csv.is_file()
    out, png = tmp_path / "fit.json", tmp_path / "fit.png"
    res = runner.invoke(cli, ["fit-sinusoid", str(csv), "--delay-ms", "6", "-o", str(out),
                              "--figure", str(png)])
    assert res.exit_code == 0, res.output
    assert "K_i 0.300, K_p 8.00 ms" in res.output and "cannot be tested" in res.output
    saved = json.loads(out.read_text())
    assert saved["K_i"] == pytest.approx(0.3, abs=1e-3) and saved["p_value"] is None
    assert png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("args, message", [
    (["simulate", "--sine-deg", "25", "-o", "x.csv"], "one --sine-period-ms for every"),
    (["simulate", "--sine-deg", "25", "--sine-period-ms", "630", "--pulse", "7000", "-o",
      "x.csv"], "takes no --pulse"),
    (["fit-sinusoid", "missing.csv"], "missing.csv: file not found"),
])
def test_sine_command_errors(tmp_path, args, message, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(cli, args)
    assert res.exit_code != 0 and message in res.output
    assert "Traceback" not in res.output


def test_fit_sinusoid_names_bad_tables(tmp_path):
    runner = CliRunner()
    two = tmp_path / "two.csv"
    t = np.arange(0, 100, 1.0)
    pd.concat([pd.DataFrame({"t_ms": t, "body_pitch_deg": np.sin(t / 10), "phi_front_deg": t,
                             "controller": k}) for k in ("pi", "p")]).to_csv(two, index=False)
    res = runner.invoke(cli, ["fit-sinusoid", str(two)])
    assert res.exit_code == 1 and "several flights (controller pi, p)" in res.output
    res = runner.invoke(cli, ["fit-sinusoid", str(two), "--controller", "p", "--wing-column",
                              "nope"])
    assert res.exit_code == 1 and "no column 'nope'" in res.output
    res = runner.invoke(cli, ["fit-sinusoid", str(two), "--controller", "p"])
    assert res.exit_code == 0, res.output
    bare = tmp_path / "bare.csv"
    pd.DataFrame({"t_ms": t, "body_pitch_deg": t}).to_csv(bare, index=False)
    res = runner.invoke(cli, ["fit-sinusoid", str(bare)])
    assert res.exit_code == 1 and "no wing column" in res.output


@pytest.fixture(scope="module")
def movie_out(tmp_path_factory):
    """Two analysed movie folders (the sample's exact kinematics)."""
    root = tmp_path_factory.mktemp("out")
    for name in ("a", "b"):
        d = root / name
        d.mkdir()
        (d / "kinematics.csv").write_bytes((SAMPLE / "truth.csv").read_bytes())
        analyze_file(d / "kinematics.csv", d, fps=8000.0, onset_frame=80)
    return root


def test_attribute_command(movie_out, tmp_path):
    runner = CliRunner()
    png = tmp_path / "fig4.png"
    res = runner.invoke(cli, ["attribute", str(movie_out / "a"), "--figure", str(png)])
    assert res.exit_code == 0, res.output
    lines = {ln.split()[0]: ln for ln in res.output.splitlines()[2:10]}
    assert lines["stroke"].endswith("100.0 %") and lines["deviation"].endswith("0.0 %")
    assert png.read_bytes()[:4] == b"\x89PNG"
    res = runner.invoke(cli, ["attribute", str(movie_out / "a"), "--baseline-beat", "1",
                              "--corrective-beat", "4"])
    assert res.exit_code == 0 and "beat 1 " in res.output and "beat 4 " in res.output
    res = runner.invoke(cli, ["attribute", str(movie_out / "a" / "kinematics.csv")])
    assert res.exit_code == 1 and "needs --fps and --onset-frame" in res.output
    res = runner.invoke(cli, ["attribute", str(movie_out / "a"), "--corrective-beat", "99"])
    assert res.exit_code == 1 and "corrective beat 99 is not one of" in res.output
    res = runner.invoke(cli, ["attribute", str(tmp_path)])
    assert res.exit_code == 1 and "no kinematics.csv" in res.output


def test_reports_carry_the_new_analyses(movie_out):
    png = write_movie_report(movie_out / "a", pulse_ms=5.0)
    assert png.stat().st_size > 50_000
    write_experiment_report(movie_out)
    stats = json.loads((movie_out / "experiment_summary.json").read_text())
    assert stats["movies"] == 2 and stats["fig5"]["front"]["n"] == 2
    models = {m["model"]: m for m in stats["models"]}
    assert list(models) == ["pi", "p", "i", "pd", "pid", "pi_wingbeat"]
    assert models["pi"]["wins_aic"] == 2 and models["pi"]["K_i_mean"] == pytest.approx(
        0.3, abs=0.05)
    assert models["p"]["K_i_mean"] is None  # a gain the model does not have
    assert stats["readings"]["continuous"] == 2
    table = pd.read_csv(movie_out / "experiment_summary.csv")
    assert list(table.movie) == ["a", "b", "mean", "sd"]
    assert table.loc[0, "best_model_aic"] == "pi"
    assert table.loc[0, "stroke_share_pct"] == pytest.approx(100, abs=1)
    assert table.loc[2, "peak_acceleration_rad_s2"] < 0


# --- across simulated flights (slow: each flight's dynamics take about 2 s) ----------------

def _flight(controller, accel, phase_deg, frames=440, pre_ms=10.0, fps=8000.0):
    """Exact kinematics table (and onset frame) of a simulated pitch perturbation."""
    from pipeline.sim.scenarios import flight_kinematics

    return flight_kinematics(controller, accel, fps=fps, frames=frames, pre_ms=pre_ms,
                             phase_deg=phase_deg)


@pytest.mark.slow
def test_fig5a_across_simulated_flights_follows_the_model(rng):
    rows = []
    for k, accel in enumerate([7e3, -6e3, 4e3, -9e3, 9e3, -3.5e3]):
        table, onset = _flight(dyn.Controller("pi", 0.3, 7.0, 6.0), accel,
                               float(rng.uniform(0, 360)))
        _, s = analyze_table(table, 8000.0, onset)
        p = s["peak_acceleration"]
        rows.append({"movie": str(k), "peak_acceleration_rad_s2": p["pitch_acceleration_rad_s2"],
                     "peak_delta_phi_front_deg": p["delta_phi_front_deg"],
                     "peak_delta_phi_back_deg": p["delta_phi_back_deg"]})
        assert s["controller_models"]["best_bic"] == "pi"
        assert s["attribution"]["combinations"][1]["share_pct"] == pytest.approx(100, abs=1)
    st = fig5_statistics(pd.DataFrame(rows))
    assert st["front"]["r2"] > 0.95
    # the body-still model's slope, within 20 % (the body moves in the flights)
    assert st["front"]["slope"] == pytest.approx(st["model_slope_front"], rel=0.2)


@pytest.mark.slow
def test_model_comparison_of_simulated_p_and_wingbeat_flies():
    table, onset = _flight(dyn.Controller("p", 0.3, 7.0, 6.0), 7e3, 37.0)
    m = analyze_table(table, 8000.0, onset)[1]["controller_models"]
    assert m["best_bic"] == "p" and m["preferred_reading"] == "continuous"
    table, onset = _flight(dyn.Controller("pi", 0.3, 7.0, 6.0, "wingbeat"), 7e3, 37.0)
    m = analyze_table(table, 8000.0, onset)[1]["controller_models"]
    assert m["best_bic"] == "pi" and m["preferred_reading"] in ("wingbeat", "either")
    assert m["models"]["pi_wingbeat"]["lag_beats"] == 1
