"""Display units of posterior quantities, shared by the report, the figures and the CLI.

Quantities are stored in SI units (rates in 1/s, times in s); they are shown with thresholds
and mean RR in milliseconds.
"""

from __future__ import annotations

__all__ = ["display_unit"]


def display_unit(name: str) -> tuple[str, float]:
    """Display unit and factor of a posterior variable (rates spikes/s, times ms).

    Parameters
    ----------
    name : str
        A parameter or derived quantity (``"T_sym"``, ``"lam_vag"``, ``"P_sym"``, ``"mean_hr"``).

    Returns
    -------
    unit : str
        The unit shown (``""`` for a dimensionless quantity).
    factor : float
        What the stored value is multiplied by to be shown in ``unit``.
    """
    if name.startswith("T_") or name in {"mean_rr", "mean_wait", "theta0"}:
        return "ms", 1e3
    if name.startswith("b_"):
        return "1/s per s of RR", 1.0
    if name.startswith("lam_") or name in {"sym", "parasym"}:
        return "spikes/s", 1.0
    if name.startswith("P_"):
        return "fraction", 1.0
    if name == "mean_hr":
        return "beats/min", 1.0
    return "", 1.0
