"""The standard figures of the lab (no numerics of their own).

Every function draws on Matplotlib axes it is given (``ax`` or a sequence of axes) and returns
the artists it made, so a caller can update them in place (the slider explorer in
:mod:`labkit.widgets` does) or restyle them. Nothing here computes a result: the numbers come
from :mod:`labkit.fitting`, :mod:`labkit.design` and :mod:`labkit.simulate`, and a figure only
shows them. Nothing here calls ``pyplot``: build figures with ``matplotlib.figure.Figure`` or
``plt.subplots`` in the notebook, so one module never changes another's backend (GUIDE.md
section 3).

Units on every axis label: rad, rad/s, s, V, 1/s.
"""

from __future__ import annotations

__all__: list[str] = []
