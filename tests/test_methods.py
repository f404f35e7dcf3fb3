"""The METHODS registry: one estimator per name, ``vahead`` an alias of ``robust``."""

from __future__ import annotations

import pytest

from vahead_cli.errors import VaheadError
from vahead_cli.estimation.methods import ALIASES, METHOD_NAMES, METHODS, get_estimator, method_name
from vahead_cli.estimation.robust import estimate_track_robust
from vahead_cli.estimation.slettengren import estimate_track_slettengren
from vahead_cli.estimation.thesis import estimate_track


def test_each_name_means_one_method() -> None:
    assert {
        "thesis": estimate_track,
        "robust": estimate_track_robust,
        "slettengren": estimate_track_slettengren,
    } == METHODS
    assert get_estimator("vahead") is get_estimator("robust") is estimate_track_robust
    assert method_name("vahead") == "robust" and method_name("thesis") == "thesis"
    assert set(ALIASES.values()) <= set(METHODS)
    assert tuple(METHODS) == METHOD_NAMES  # the CLI's names (light module) are the registry's


def test_an_unknown_method_is_refused_naming_the_valid_ones() -> None:
    with pytest.raises(
        VaheadError, match=r"unknown method 'fast'; available: robust, thesis, slettengren"
    ):
        get_estimator("fast")
