"""The precision tables of ``ddr-experiment precision``: the theory's orders and the text tables.

:data:`EXPECTED_ORDERS` are the precision orders the thesis derives (tables 3.1 and 4.1): the
maximum error after convergence is O(tau^order) in the sample step tau. The law groups by
relative degree come from the contract's law registry (:data:`components.contract.LAWS`).
"""

from __future__ import annotations

from components.contract import LAWS

__all__ = ["EXPECTED_ORDERS", "RD1", "RD2", "format_estimation", "format_tables"]

#: Laws of relative degree 1 (thesis ch. 3) and 2 (ch. 4), in the registry's order.
RD1 = tuple(name for name, law in LAWS.items() if law.relative_degree == 1)
RD2 = tuple(name for name, law in LAWS.items() if law.relative_degree == 2)

#: Theoretical precision orders (tables 3.1 and 4.1); None = disturbance-limited.
EXPECTED_ORDERS = {
    "sta": {"e1": 2.0},
    "sgn": {"e1": 1.0},
    "lin": {"e1": None},
    "cta": {"e1": 3.0, "e2": 2.0},
    "twa": {"e1": 2.0, "e2": 1.0},
    "ber": {"e1": None, "e2": None},
}


def format_tables(summary: dict) -> str:
    """Tables 3.1 and 4.1 of the thesis from a precision summary."""
    taus = sorted({r["tau"] for r in summary["runs"]}, reverse=True)
    cell = {(r["law"], r["tau"]): r for r in summary["runs"]}
    lines = []
    for title, laws, keys in (
        ("Table 3.1: relative degree 1, max |e1| [m]", RD1, ("e1",)),
        ("Table 4.1: relative degree 2, max |e1| [m], |e2| [m/s]", RD2, ("e1", "e2")),
    ):
        present = [law for law in laws if law in summary["orders"]]
        if not present:
            continue
        lines.append(title)
        head = "law  err " + "".join(f"{'tau=' + format(t, 'g'):>14}" for t in taus)
        lines.append(head + f"{'order':>9}{'theory':>9}")
        for law in present:
            for key in keys:
                vals = "".join(
                    f"{cell[(law, t)][key + '_max']:>14.3e}" if (law, t) in cell else f"{'-':>14}"
                    for t in taus
                )
                order = summary["orders"][law].get(key)
                expected = EXPECTED_ORDERS.get(law, {}).get(key)
                o = "n/a" if order is None else f"{order:.2f}"
                ex = "bounded" if expected is None else f"{expected:g}"
                lines.append(f"{law:<4} {key:<3} {vals}{o:>9}{ex:>9}")
        lines.append("")
    return "\n".join(lines)


def format_estimation(summary: dict) -> str:
    """Table 4.1's orders with the exact p' against those with the estimated one."""
    est, exact = summary["orders"], summary["orders_exact"]
    lines = [
        f"Table 4.1 orders, exact p' against p' from {summary['estimator']}",
        f"law  err {'exact':>9}{summary['estimator']:>9}{'theory':>9}",
    ]
    for law, orders in exact.items():
        for key, value in orders.items():
            got = est[law].get(key)
            theory = EXPECTED_ORDERS.get(law, {}).get(key)
            cells = ["n/a" if v is None else f"{v:.2f}" for v in (value, got)]
            th = "bounded" if theory is None else f"{theory:g}"
            lines.append(f"{law:<4} {key:<3} {cells[0]:>9}{cells[1]:>9}{th:>9}")
    return "\n".join(lines) + "\n"
