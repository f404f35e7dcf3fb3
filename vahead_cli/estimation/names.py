"""The names of the estimation methods, importable without the methods themselves.

The command line builds its options from these names before any numerics are loaded;
:data:`vahead_cli.estimation.methods.METHODS` maps the same names to the estimators.
"""

from __future__ import annotations

from typing import Final

from vahead_cli.errors import VaheadError

#: The methods of ``--method``, the default first: the robust method, Felixson 2014 exactly,
#: and the fixed-limit baseline of Slettengren 2006 (thesis section 6.2.1).
METHOD_NAMES: Final = ("robust", "thesis", "slettengren")
#: Former names and the method each means now.
ALIASES: Final = {"vahead": "robust"}


def method_name(name: str) -> str:
    """The method ``name`` stands for (an alias resolved: ``vahead`` → ``robust``).

    Raises
    ------
    VaheadError
        ``name`` is no method; the message lists the valid names.
    """
    resolved = ALIASES.get(name, name)
    if resolved not in METHOD_NAMES:
        raise VaheadError(
            f"unknown method {name!r}; available: {', '.join(METHOD_NAMES)} (vahead = robust)"
        )
    return resolved
