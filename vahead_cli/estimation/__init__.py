"""Estimation: the thesis method, the robust method, the Slettengren baseline and their filters.

Numerics only: nothing here reads files, imports click or draws.
"""
