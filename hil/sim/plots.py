"""PNG plots of a run: time histories and the body-acceleration PSD, with the float reference."""

from __future__ import annotations

import io
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no display (also inside the VM)
import matplotlib.pyplot as plt  # noqa: E402

from codegen.inputs.vehicle import Vehicle  # noqa: E402
from hil.sim.metrics import body_acc_psd  # noqa: E402

# No creation time or version in the PNG, so identical runs give identical files.
_PNG_META = {"Software": None}
PSD_MAX_HZ = 100.0  # the body and wheel modes and their harmonics lie below this


def _save(fig, path: Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, metadata=_PNG_META)
    plt.close(fig)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(buf.getvalue())
    os.replace(tmp, path)
    return path


def write_plots(out_dir: Path, t, zr, run, reference, vehicle: Vehicle, title: str,
                label: str, limits: dict | None = None) -> list[Path]:
    """Write ``time.png`` (road, body acc., deflections, tyre load, force) and ``psd.png``.

    ``run`` and ``reference`` are :class:`hil.sim.run.Trace` (``reference`` may be None); ``label``
    names the run in the legends. Limits are
    drawn as dashed lines: ±S_max, ±(ms + mu) g, ±F_max, the car's own (``limits``, as in
    metrics.json, when the bench car is not ``vehicle``).
    """
    out_dir = Path(out_dir)
    limits = limits or {"susp_defl": vehicle.s_max, "tire_load": vehicle.static_load,
                        "force": vehicle.f_max}
    rows = [
        ("road height (mm)", None, 1e3, None),
        ("body acc. (m/s²)", "body_acc", 1.0, None),
        ("susp. defl. (mm)", "susp_defl", 1e3, limits["susp_defl"]),
        ("tyre load (kN)", "tire_load", 1e-3, limits["tire_load"]),
        ("force (kN)", "force", 1e-3, limits["force"]),
    ]
    fig, axes = plt.subplots(len(rows), 1, sharex=True, figsize=(9, 10))
    for ax, (ylabel, key, gain, limit) in zip(axes, rows, strict=True):
        if key is None:
            ax.plot(t, zr * gain, color="tab:brown", lw=0.8)
        else:
            ax.plot(t, getattr(run, key) * gain, lw=0.8, label=label)
            if reference is not None:
                ax.plot(t, getattr(reference, key) * gain, lw=0.8, ls="--", label="float design")
            if limit is not None:
                for sign in (-1, 1):
                    ax.axhline(sign * limit * gain, color="tab:red", lw=0.6, ls=":")
        ax.set_ylabel(ylabel)
        ax.grid(True, lw=0.3)
    axes[1].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title(title)
    fig.tight_layout()
    paths = [_save(fig, out_dir / "time.png")]

    fig, ax = plt.subplots(figsize=(8, 5))
    dt = vehicle.dt
    band = (0.2, min(PSD_MAX_HZ, 0.5 / dt))
    top = 0.0
    for trace, style, name in ((run, "-", label), (reference, "--", "float design")):
        if trace is None:
            continue
        f, p = body_acc_psd(trace.body_acc, dt)
        shown = (f >= band[0]) & (f <= band[1])
        ax.loglog(f[shown], p[shown], lw=0.9, ls=style, label=name)
        top = max(top, float(p[shown].max()))
    ax.set_xlim(*band)
    if top > 0:  # six decades below the peak are enough to read the shape
        ax.set_ylim(top * 1e-6, top * 3)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("body acc. PSD ((m/s²)²/Hz)")
    ax.set_title(f"{title}: body acceleration PSD (Welch)")
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(_save(fig, out_dir / "psd.png"))
    return paths

