"""The packages' lazily loaded names (gfopt._lazy): each one is the object its home module
defines, unknown names fail as on any module, and what was loaded is kept."""

from __future__ import annotations

import importlib

import pytest

import gfopt
import gfopt.search
import gfopt.simulate

PACKAGES = {
    "gfopt": gfopt._EXPORTS,
    "gfopt.search": gfopt.search._WHERE,
    "gfopt.simulate": gfopt.simulate._EXPORTS,
}


@pytest.mark.parametrize("package", sorted(PACKAGES))
def test_every_lazy_name_is_the_object_its_module_defines(package):
    module = importlib.import_module(package)
    for name, home in PACKAGES[package].items():
        defined = vars(importlib.import_module(home))
        assert name in defined, (name, home)
        assert getattr(module, name) is defined[name], (name, home)
        assert name in vars(module)  # kept: the next read is a plain attribute read
        assert name in dir(module)


@pytest.mark.parametrize("package", sorted(PACKAGES))
def test_an_unknown_name_is_an_attribute_error_naming_the_package(package):
    module = importlib.import_module(package)
    with pytest.raises(
        AttributeError, match=rf"^module '{package}' has no attribute 'no_such_name'$"
    ):
        module.no_such_name  # noqa: B018
    assert not hasattr(module, "_no_such_private_name")


def test_gfopt_finds_its_submodules_and_lists_them():
    for name in gfopt._SUBMODULES:
        assert name in dir(gfopt)
        assert getattr(gfopt, name) is importlib.import_module(f"gfopt.{name}")
    # Private names are never tried as sub-modules.
    with pytest.raises(AttributeError, match="has no attribute '_lazy_nothing'"):
        gfopt._lazy_nothing  # noqa: B018
