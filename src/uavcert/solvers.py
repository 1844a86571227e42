"""The names of the SDP solvers uavcert can use (no pydrake, so options are checked without it)."""

from __future__ import annotations

__all__ = ["SOLVERS"]

SOLVERS = ("clarabel", "drake-clarabel", "scs", "csdp", "mosek")
"""Solver names accepted by :func:`uavcert._sos.make_solver` (``None`` means ``"clarabel"``).

``"clarabel"`` solves through the ``clarabel`` package with its faer factorisation
(:mod:`uavcert._clarabel`, several times faster on SOS programs) where that package is
installed and the program translates, else through Drake's bundled Clarabel;
``"drake-clarabel"`` always uses Drake's.
"""
