"""How much does the oscillator's period scatter with the valve's manufacturing scatter? Monte Carlo
over the snap and reset pressures (normal, 0.5 kPa), the open conductance (log-normal, 20 %) and a
closed-valve leak (uniform) of the Fig. 7 oscillator (bundled sweep ``sensitivity``: 200 samples,
seeded), on Dask.

Writes ``sweep_sensitivity.nc`` and ``sweep_sensitivity.png`` (period histogram and the period
against each drawn value), in the current folder or --out DIR, and prints the period's mean,
spread and each parameter's share of its variance (linear regression on the draws).

    python experiments/sweep_sensitivity.py [--out DIR] [--workers N | --scheduler tcp://host:8786]
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cosim import sweep
from cosim.io.files import atomic_write

DRAWN = (("snap_pressure", "snap pressure [kPa]", 1e-3), ("reset_pressure", "reset pressure [kPa]", 1e-3),
         ("open_conductance", "open conductance [1e-10 m³/(s·Pa)]", 1e10),
         ("closed_conductance", "closed leak [1e-12 m³/(s·Pa)]", 1e12))


def main(argv=None):
    sw, done, out = sweep.run_bundled_script(__doc__, "sensitivity", "sweep_sensitivity", "samples", argv)
    ds = done.dataset
    ok = (ds["status"].values == 0) & np.isfinite(ds["period"].values)
    period = ds["period"].values[ok]
    print(f"period: mean {period.mean():.4f} s, std {period.std(ddof=1):.4f} s "
          f"(CV {100 * period.std(ddof=1) / period.mean():.1f} %), 5-95 % {np.percentile(period, 5):.3f}-"
          f"{np.percentile(period, 95):.3f} s")
    shares = variance_shares(ds, ok)
    print(f"first-order shares (linear regression on the standardised draws; sum {100 * sum(s for _, s, _ in shares):.0f} %,"
          f" above 100 % by the draws' sample correlations and the curvature):")
    for name, share, slope in shares:
        print(f"  {name:<20} dT/dx = {slope:+.4g} s per SI unit; explains {100 * share:5.1f} % of the period's variance")
    png = plot(ds, ok, out / "sweep_sensitivity.png")
    print(f"wrote {out / 'sweep_sensitivity.nc'} and {png}")
    return ds


def variance_shares(ds, ok):
    """Linear regression of the period on the drawn values: each parameter's slope and the share
    slope² var(x) / var(T) of the period's variance it explains (independent draws)."""
    x = np.column_stack([ds[name].values[ok] for name, _, _ in DRAWN])
    y = ds["period"].values[ok]
    sd = x.std(axis=0, ddof=1)
    a = np.column_stack([np.ones(len(y)), (x - x.mean(axis=0)) / sd])   # standardised: SI scales differ by 1e16
    coef, *_ = np.linalg.lstsq(a, y, rcond=None)
    var = y.var(ddof=1)
    return [(name, coef[k + 1] ** 2 / var, coef[k + 1] / sd[k]) for k, (name, _, _) in enumerate(DRAWN)]


def plot(ds, ok, path: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    period = ds["period"].values[ok]
    fig, axes = plt.subplots(1, 1 + len(DRAWN), figsize=(3.6 * (1 + len(DRAWN)), 3.4), constrained_layout=True)
    axes[0].hist(period, bins=25, color="tab:blue", alpha=0.8)
    axes[0].axvline(period.mean(), color="k", lw=1)
    axes[0].set_xlabel("period [s]")
    axes[0].set_ylabel("samples")
    axes[0].set_title(f"{ok.sum()} samples: {period.mean():.3f} ± {period.std(ddof=1):.3f} s")
    for ax, (name, label, scale) in zip(axes[1:], DRAWN):
        ax.scatter(ds[name].values[ok] * scale, period, s=6, alpha=0.7)
        ax.set_xlabel(label)
        ax.set_ylabel("period [s]")
    fig.suptitle("Fig. 7 oscillator: period scatter from the valve's thresholds and conductances (Monte Carlo)")
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=130))
    plt.close(fig)
    return path


if __name__ == "__main__":
    main()
