"""Display units: one small module that report, plotting and the CLI share."""

from __future__ import annotations

import subprocess
import sys

import pytest

from cardiotone.units import display_unit


@pytest.mark.parametrize(
    "name, unit, factor",
    [
        ("T_sym", "ms", 1e3),
        ("mean_rr", "ms", 1e3),
        ("lam_vag", "spikes/s", 1.0),
        ("parasym", "spikes/s", 1.0),
        ("P_int", "fraction", 1.0),
        ("mean_hr", "beats/min", 1.0),
        ("kappa_sym", "", 1.0),
    ],
)
def test_display_units(name, unit, factor):
    assert display_unit(name) == (unit, factor)


def test_plotting_does_not_import_report():
    """The figures take their units from cardiotone.units: no plotting <-> report cycle."""
    code = (
        "import sys; from cardiotone import plotting; "
        "plotting.png_bytes(plotting.trace_plot({'T_sym': [[0.5, 0.6]]})); "
        "print('cardiotone.report' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
