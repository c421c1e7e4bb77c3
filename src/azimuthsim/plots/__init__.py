"""Figures of slewing runs: the paper's Fig. 5a-j and Fig. 6, and a one-run overview."""

from azimuthsim.plots.paper_figures import (
    FIGURE_NAMES,
    figure_names,
    required_run_keys,
    run_figure,
    write_paper_figures,
    write_run_figure,
)

__all__ = ["FIGURE_NAMES", "figure_names", "required_run_keys", "run_figure",
           "write_paper_figures", "write_run_figure"]
