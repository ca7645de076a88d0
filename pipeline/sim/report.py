"""Tables and figures of simulated flights (``hullrec simulate``)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from .dynamics import FlightResult

__all__ = ["correction_metrics", "flight_table", "plot_flights"]


def flight_table(result: FlightResult) -> pd.DataFrame:
    """One row per output sample: time (ms), centre of mass (mm), pitch, control, loads."""
    return pd.DataFrame({
        "t_ms": result.t * 1e3,
        "x_mm": result.x * 1e3,
        "z_mm": result.z * 1e3,
        "vx_mm_s": result.vx * 1e3,
        "vz_mm_s": result.vz * 1e3,
        "body_pitch_deg": np.degrees(result.pitch),
        "body_pitch_rate_deg_s": np.degrees(result.pitch_rate),
        "phi_front_deg": result.phi_front,
        "force_x_uN": result.force[:, 0] * 1e6,
        "force_z_uN": result.force[:, 2] * 1e6,
        "pitch_torque_nNm": result.torque[:, 1] * 1e9,
    })


def correction_metrics(result: FlightResult, band_deg: float = 2.0) -> dict:
    """Maximum deflection, 90 % correction time, final error and altitude change.

    ``correction_time_ms``: first time after the peak at which 90 % of the maximum deflection
    is recovered (None if never). ``final_error_deg``: mean |Δθ| over the last 50 ms.
    ``settled_ms``: time after which |Δθ| stays within ``band_deg`` (None if it never does).
    ``altitude_change_mm``: from the onset to the end.
    """
    t = result.t * 1e3
    d = result.pitch_deviation_deg()
    post = t >= 0
    i = int(np.argmax(np.where(post, np.abs(d), -1)))
    dmax = float(d[i])
    after = post & (t > t[i]) & (np.abs(d) <= 0.1 * abs(dmax))
    t90 = float(t[np.argmax(after)]) if after.any() else None
    outside = post & (np.abs(d) > band_deg)
    last_out = float(t[np.flatnonzero(outside)[-1]]) if outside.any() else 0.0
    settled = last_out if last_out < t[-1] - 50 else None
    z0 = float(np.interp(0.0, t, result.z))
    return {
        "max_deflection_deg": dmax,
        "time_of_max_ms": float(t[i]),
        "correction_time_ms": t90,
        "final_error_deg": float(np.mean(np.abs(d[t >= t[-1] - 50]))),
        "settled_ms": settled,
        "altitude_change_mm": float((result.z[-1] - z0) * 1e3),
    }


def plot_flights(results: dict[str, FlightResult], path, *, band_deg: float = 2.0) -> None:
    """The paper's Fig. 7: body pitch against time for several controllers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"pi": "tab:blue", "p": "tab:green", "i": "tab:orange", "none": "tab:red"}
    fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    groups = [[k for k in results if k in ("pi", "p")], [k for k in results if k not in
                                                          ("pi", "p")]]
    for ax, keys in zip(axes, groups, strict=True):
        for k in keys:
            r = results[k]
            ax.plot(r.t * 1e3, np.degrees(r.pitch), color=colours.get(k), label=k.upper())
        some = next(iter(results.values()))
        ref = some.config.pitch_ref_deg
        p = some.config.pulse
        ax.axhspan(ref - band_deg, ref + band_deg, color="0.85", zorder=0)
        ax.axvspan(p.start_ms, p.start_ms + p.duration_ms, color="gold", alpha=0.4, zorder=0)
        ax.set_ylabel("body pitch (deg)")
        if keys:
            ax.legend(loc="upper right")
    axes[-1].set_xlabel("time (ms)")
    axes[-1].set_xlim(left=-10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
