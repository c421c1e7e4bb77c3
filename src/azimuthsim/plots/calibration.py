"""The residual plot of a fit to a measured log (``azimuthsim calibrate --data``): per channel,
the measured series against the fitted model (the setpoint beside the azimuth) and the residual
with its +-scale band, in the log's own units."""

from __future__ import annotations

from azimuthsim.analysis.log_fit import POOR_FIT_NRMS, LogFitResult
from azimuthsim.plots.common import figure_bytes, new_figure

ROW_HEIGHT_IN = 2.4


def log_fit_figure(result: LogFitResult, title: str, fmt: str = "png") -> bytes:
    """The PNG of the residual plot: one row per channel, measured vs model on the left, the
    residual (model - measured) with the band of +-1 and +-3 scales on the right."""
    n = len(result.channels)
    fig = new_figure((11.0, ROW_HEIGHT_IN * n + 0.6))
    axes = fig.subplots(n, 2, sharex=True, squeeze=False)
    t = result.log.elapsed_s
    for row, fit in enumerate(result.channels):
        ch = fit.channel
        left, right = axes[row]
        label = f"{ch.quantity.label} [{ch.unit_label}]"
        left.plot(t, ch.to_log_unit(ch.values), color="0.55", lw=0.8, label="measured")
        left.plot(t, ch.to_log_unit(fit.model_si), color="tab:blue", lw=1.2, label="model (fit)")
        if row == 0:
            left.plot(t, ch.to_log_unit(result.log.setpoint.values), color="tab:green",
                      lw=0.9, ls="--", label="setpoint")
        left.set_ylabel(label)
        left.legend(loc="best", fontsize="small")
        left.grid(True, alpha=0.3)
        scale = float(ch.to_log_unit(fit.scale_si))
        right.axhspan(-POOR_FIT_NRMS * scale, POOR_FIT_NRMS * scale, color="tab:orange",
                      alpha=0.12, lw=0, label=f"\N{PLUS-MINUS SIGN}{POOR_FIT_NRMS:g} scales")
        right.axhspan(-scale, scale, color="tab:green", alpha=0.18, lw=0,
                      label="\N{PLUS-MINUS SIGN}1 scale")
        right.plot(t, ch.to_log_unit(fit.residual_si), color="tab:red", lw=0.7)
        right.set_ylabel(f"residual [{ch.unit_label}]")
        right.set_title(f"{ch.column}: RMS {float(ch.to_log_unit(fit.rms_si)):.3g} "
                        f"{ch.unit_label}, normalised {fit.nrms:.2f}", fontsize="small")
        right.legend(loc="upper right", fontsize="x-small")
        right.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time from the log's first row [s]")
    fig.suptitle(title, fontsize="medium")
    return figure_bytes(fig, fmt)
