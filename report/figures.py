"""The report's PNG figures: labelled axes with units, legends, limits dashed.

Deterministic: no creation time or software version in the files (as ``hil.sim.plots``), fixed
size and resolution, written whole (``codegen.files.write_bytes_atomic``).
"""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from codegen.files import write_bytes_atomic  # noqa: E402
from hil.sim.metrics import body_acc_psd  # noqa: E402

_PNG_META = {"Software": None}
STYLE = {"passive": ("tab:gray", "-"), "c1": ("tab:blue", "-"), "c2": ("tab:orange", "--"),
         "lqg": ("tab:green", ":")}


def save(fig, path: Path) -> Path:
    """Write ``fig`` as PNG without metadata that changes between runs; close it."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, metadata=_PNG_META)
    plt.close(fig)
    return write_bytes_atomic(path, buf.getvalue())


def road_profiles(path: Path, profiles: list[tuple[np.ndarray, np.ndarray, str]]) -> Path:
    """Figs. 5–7: the road height the wheel meets on the speed bumps I–III."""
    fig, axes = plt.subplots(len(profiles), 1, figsize=(8, 2.4 * len(profiles)), sharex=True)
    for ax, (t, zr, title) in zip(np.atleast_1d(axes), profiles, strict=True):
        ax.plot(t, 1e3 * zr, color="tab:brown", lw=0.9, label="road height z_r")
        ax.set_ylabel("z_r (mm)")
        ax.set_title(title, fontsize=9)
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=8, loc="upper right")
    np.atleast_1d(axes)[-1].set_xlabel("time (s)")
    fig.tight_layout()
    return save(fig, path)


def time_responses(path: Path, run, labels: dict[str, str], limits: dict[str, float],
                   window: float | None = None) -> Path:
    """Figs. 8–10 / 11–13: body acc., suspension deflection and dynamic tyre load in time."""
    rows = (("body_acc", "body acc. (m/s²)", 1.0, None),
            ("susp_defl", "susp. deflection (mm)", 1e3, limits["susp_defl"]),
            ("tire_load", "dyn. tyre load (kN)", 1e-3, limits["tire_load"]))
    shown = run.t <= window if window else np.ones(run.t.size, bool)
    fig, axes = plt.subplots(len(rows), 1, figsize=(9, 8), sharex=True)
    for ax, (key, ylabel, gain, limit) in zip(axes, rows, strict=True):
        for name, trace in run.traces.items():
            color, ls = STYLE.get(name, (None, "-"))
            ax.plot(run.t[shown], gain * getattr(trace, key)[shown], color=color, ls=ls, lw=0.8,
                    label=labels[name])
        if limit is not None:
            for sign in (-1, 1):
                ax.axhline(sign * gain * limit, color="tab:red", lw=0.6, ls="-.",
                           label="limit" if sign > 0 else None)
        ax.set_ylabel(ylabel)
        ax.grid(True, lw=0.3)
    axes[0].legend(fontsize=8, loc="upper right", ncol=3)
    axes[1].legend(fontsize=8, loc="upper right")
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title(run.title)
    fig.tight_layout()
    return save(fig, path)


def psds(path: Path, runs: dict[str, object], labels: dict[str, str], dt: float,
         title: str) -> Path:
    """Figs. 14–15: body-acceleration PSD (Welch) per controller, one panel per car."""
    fig, axes = plt.subplots(1, len(runs), figsize=(5 * len(runs), 4.2), sharey=True)
    for ax, (model, run) in zip(np.atleast_1d(axes), runs.items(), strict=True):
        for name, trace in run.traces.items():
            color, ls = STYLE.get(name, (None, "-"))
            f, p = body_acc_psd(trace.body_acc, dt)
            band = (f >= 0.25) & (f <= 30.0)
            ax.semilogy(f[band], p[band], color=color, ls=ls, lw=0.9, label=labels[name])
        ax.set_xlabel("frequency (Hz)")
        ax.set_title(model, fontsize=9)
        ax.grid(True, which="both", lw=0.3)
        ax.legend(fontsize=8)
    np.atleast_1d(axes)[0].set_ylabel("body acc. PSD ((m/s²)²/Hz)")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save(fig, path)


def road_responses(path: Path, freq_hz: np.ndarray, responses: dict[str, dict],
                   labels: dict[str, str]) -> Path:
    """Fig. 16: |road height → deflection| and |road height → body acc.| over 0–25 Hz."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for name, resp in responses.items():
        color, ls = STYLE.get(name, (None, "-"))
        axes[0].plot(freq_hz, resp["susp_defl"], color=color, ls=ls, lw=1.0, label=labels[name])
        axes[1].plot(freq_hz, resp["body_acc"], color=color, ls=ls, lw=1.0, label=labels[name])
    axes[0].set_ylabel("|susp. deflection / road height| (m/m)")
    axes[1].set_ylabel("|body acc. / road height| ((m/s²)/m)")
    for ax in axes:
        ax.set_xlabel("frequency (Hz)")
        ax.set_xlim(0, float(freq_hz[-1]))
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("amplitude–frequency response of the sampled loop, road height input",
                 fontsize=10)
    fig.tight_layout()
    return save(fig, path)


def pareto(path: Path, panels: list[dict], labels: dict[str, str]) -> Path:
    """The trade-off: RMS body acc. against RMS tyre load and against RMS stroke.

    Each panel: ``xlabel``, ``bound`` [(x, y)], ``family`` [(x, y, feasible)], ``front``
    [(x, y)], ``designs`` {name: (x, y)}, ``limit`` (x of the 3σ limit).
    """
    fig, axes = plt.subplots(1, len(panels), figsize=(6 * len(panels), 4.8), sharey=True)
    for ax, p in zip(np.atleast_1d(axes), panels, strict=True):
        fam = np.array([(x, y) for x, y, ok in p["family"] if ok] or np.zeros((0, 2)))
        bad = np.array([(x, y) for x, y, ok in p["family"] if not ok] or np.zeros((0, 2)))
        if bad.size:
            ax.scatter(bad[:, 0], bad[:, 1], s=6, color="lightgray",
                       label="weight grid, breaks a limit")
        if fam.size:
            ax.scatter(fam[:, 0], fam[:, 1], s=8, color="tab:cyan",
                       label="weight grid, meets the limits")
        if p["front"]:
            fx, fy = zip(*p["front"], strict=True)
            ax.plot(fx, fy, color="tab:blue", lw=1.0, label="weight grid: Pareto front")
        if p["bound"]:
            bx, by = zip(*p["bound"], strict=True)
            ax.plot(bx, by, color="black", lw=1.4, label="lower bound, any controller")
        ax.axvline(p["limit"], color="tab:red", ls="-.", lw=0.8, label="3σ limit")
        for name, (x, y) in p["designs"].items():
            color, _ = STYLE.get(name, (None, "-"))
            ax.plot([x], [y], marker="o", ms=7, color=color, ls="none", label=labels[name],
                    markeredgecolor="black")
        ax.set_xlabel(p["xlabel"])
        # up to 1.6 x the 3σ limit: the family's far corners (weights that ignore a limit) would
        # squeeze the region the designs live in
        ax.set_xlim(0, 1.6 * p["limit"])
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=7)
    ax0 = np.atleast_1d(axes)[0]
    ax0.set_ylabel("RMS body acc. (m/s²)")
    # the worst design (passive) with room above it; the bound rises steeply at small caps
    ax0.set_ylim(0, 1.6 * max(y for p in panels for (_, y) in p["designs"].values()))
    fig.suptitle("class B, 30 m/s: comfort against road holding and stroke (linear model)",
                 fontsize=10)
    fig.tight_layout()
    return save(fig, path)
