"""The conclusions of the linear-models report, computed from its numbers.

Each function takes the numbers a sentence rests on and returns the
sentence; ``reporting/linear.py`` only places them. The tests plant numbers
and check that each sentence flips.

Examples
--------
>>> slow_poles_headline({"pid": 3e-13, "proposed": 1.2e-7})
'The slowest closed-loop poles hardly depend on N.'
>>> slow_poles_headline({"pid": 3e-13, "proposed": 2e-3})
'The slowest closed-loop poles move with N.'
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["SLOW_POLE_RTOL", "SECOND_ORDER_FROM", "slow_poles_headline", "order_words", "pid_modal_headline",
           "fd_pole_orders_sentence"]

#: A relative move of the slowest pole between the first two FD levels below this "hardly depends on N".
SLOW_POLE_RTOL = 1e-4

#: An observed order at least this counts as second order (below it: first order or slower).
SECOND_ORDER_FROM = 1.5


def slow_poles_headline(changes: dict) -> str:
    """The headline on the slowest poles: whether each loop's moves by less than :data:`SLOW_POLE_RTOL`.

    Parameters
    ----------
    changes : dict
        ``{case: relative move of its slowest pole between the first two FD levels}``.

    Returns
    -------
    str
        "The slowest closed-loop poles hardly depend on N." or "... move with N."
    """
    if all(math.isfinite(c) and c < SLOW_POLE_RTOL for c in changes.values()):
        return "The slowest closed-loop poles hardly depend on N."
    return "The slowest closed-loop poles move with N."


def _finite(orders) -> list[float]:
    return [float(o) for o in np.ravel(orders) if np.isfinite(o)]


def order_words(orders) -> str:
    """Observed orders in words.

    Parameters
    ----------
    orders : array_like
        Observed orders (NaN: not resolved, left out).

    Returns
    -------
    str
        ``"at second order"`` (all within 1.75 to 2.25), ``"at first order"``
        (0.75 to 1.25), ``"at order p to q"`` otherwise, or ``"at no resolved order"``.

    Examples
    --------
    >>> order_words([1.98, 1.97]), order_words([0.99, 1.02, 1.15]), order_words([1.2, 1.9])
    ('at second order', 'at first order', 'at order 1.2 to 1.9')
    """
    values = _finite(orders)
    if not values:
        return "at no resolved order"
    if all(1.75 <= v <= 2.25 for v in values):
        return "at second order"
    if all(0.75 <= v <= 1.25 for v in values):
        return "at first order"
    return f"at order {min(values):.2g} to {max(values):.2g}"


def pid_modal_headline(modal_link_orders) -> str:
    """The headline of the PID paragraph: whether the modal family's link-dominated poles converge at first order.

    Parameters
    ----------
    modal_link_orders : array_like
        Observed orders in n of the modal model's link-dominated PID poles.

    Returns
    -------
    str
        "Except under PID ..." when every resolved order is below :data:`SECOND_ORDER_FROM`,
        else "Under PID ... as well."
    """
    values = _finite(modal_link_orders)
    if values and max(values) < SECOND_ORDER_FROM:
        return "Except under PID with the boundary law (38)."
    return "Under PID with the boundary law (38) as well."


def _poles_text(poles) -> str:
    return ", ".join(f"{p.real:.4g}" if abs(p.imag) < 1e-12 else f"{p.real:.4g}{p.imag:+.4g}j" for p in poles)


def fd_pole_orders_sentence(groups: dict, first_size: int) -> str:
    """What the FD model's PID poles converge at, by kind (link, mixed, rigid), and the error it implies.

    Parameters
    ----------
    groups : dict
        ``{kind: PoleGroup}`` of :func:`vfm_analysis.linear.poles.pole_groups`
        with their orders (rounded as printed).
    first_size : int
        The coarsest N (the paper's grid).

    Returns
    -------
    str
        A sentence starting "Its link-dominated poles converge ..." and
        ending with the order of the error of the link-dominated poles.
    """
    link = groups.get("link")
    parts = []
    if link is not None:
        parts.append(f"the FD model's link-dominated poles ({_poles_text(link.poles)}) converge "
                     f"{order_words(link.orders)} (observed {', '.join(_order_list(link.orders))})")
    mixed = groups.get("mixed")
    if mixed is not None:
        parts.append(f"the poles shared by link and rigid states ({_poles_text(mixed.poles)}, link share "
                     f"{', '.join(f'{s:.2f}' for s in mixed.shares)}) {order_words(mixed.orders)} "
                     f"(observed {', '.join(_order_list(mixed.orders))})")
    slow = [(kind, p, o, g) for kind, g in groups.items() for p, o in zip(g.poles, g.orders)
            if np.isfinite(o) and o < SECOND_ORDER_FROM]
    if slow:
        kinds = {kind for kind, *_ in slow}
        largest = max(float(np.nanmax(np.where(g.resolved, g.changes, np.nan)[:, list(g.poles).index(p)]))
                      for _, p, _, g in slow)
        where = ("the rigid-body and integrator states" if kinds == {"rigid"} else
                 "the link" if kinds == {"link"} else "both the link and the rigid-body states")
        parts.append(f"first order shows only in {_poles_text([p for _, p, _, _ in slow])} (dominated by "
                     f"{where}), whose changes stay below {_ceil_1(largest)} from N = {first_size} on")
    else:
        parts.append("no resolved pole converges at first order")
    link_orders = _finite(link.orders) if link is not None else []
    if link_orders and min(link_orders) >= SECOND_ORDER_FROM:
        tail = "so the linear PID model at the paper's N carries an O(1/N^2) error in its link-dominated poles"
    elif link_orders:
        tail = "so the linear PID model at the paper's N carries an O(1/N) error in its link-dominated poles"
    else:
        tail = "so the order of the error of its link-dominated poles is not resolved"
    text = "; ".join(parts) + ": " + tail + "."
    return text[0].upper() + text[1:]


def _order_list(orders) -> list[str]:
    return [f"{o:.2f}" if np.isfinite(o) else "not resolved" for o in orders]


def _ceil_1(value: float) -> str:
    """``value`` rounded up to one significant digit (a bound that the printed number does not understate)."""
    exponent = math.floor(math.log10(value))
    mantissa = math.ceil(round(value / 10.0**exponent, 9))
    if mantissa == 10:
        mantissa, exponent = 1, exponent + 1
    return f"{mantissa}e{exponent:+03d}"
