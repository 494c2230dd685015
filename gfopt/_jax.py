"""gfopt's settings for JAX, applied when JAX is imported rather than when gfopt is.

gfopt computes in float64 and makes :class:`gfopt.layout.Layout` a JAX pytree.
Importing JAX takes about a second, which commands that never use it (``gfopt
--help``, ``show``, ``catalogue``) should not pay; so no gfopt module imports
JAX at module level except the JAX-facing ones (search, simulate), and
:func:`configure_when_imported` applies the settings at the moment JAX is first
imported, by gfopt or by the user's own code, or at once if it already is.
"""

from __future__ import annotations

import sys
from types import ModuleType

__all__ = ["configure", "configure_when_imported"]

_configured = False


def configure(jax: ModuleType) -> None:
    """Turn on float64 and register the Layout pytree (once)."""
    global _configured
    if _configured:
        return
    _configured = True
    jax.config.update("jax_enable_x64", True)
    from gfopt.layout import _register_pytree

    _register_pytree(jax.tree_util)


# The finder and the loader follow importlib's protocols without subclassing
# importlib.abc, whose import alone costs a few per cent of `gfopt --help`.
class _ConfiguringLoader:
    """Runs the real loader of ``jax``, then :func:`configure` on the module."""

    def __init__(self, loader) -> None:
        self._loader = loader

    def create_module(self, spec):
        return self._loader.create_module(spec)

    def exec_module(self, module: ModuleType) -> None:
        # Give the module its own loader back before its code runs: nothing
        # after this import sees the wrapper.
        module.__loader__ = module.__spec__.loader = self._loader
        self._loader.exec_module(module)
        configure(module)


class _JaxImportHook:
    """Finds ``jax`` with the other finders and wraps its loader; removes itself then."""

    def find_spec(self, fullname, path, target=None):
        if fullname != "jax":
            return None
        others = [f for f in sys.meta_path if f is not self and hasattr(f, "find_spec")]
        for finder in others:
            spec = finder.find_spec(fullname, path, target)
            if spec is not None:
                break
        else:
            return None
        if spec.loader is not None and hasattr(spec.loader, "exec_module"):
            spec.loader = _ConfiguringLoader(spec.loader)
            if self in sys.meta_path:
                sys.meta_path.remove(self)
        return spec


def configure_when_imported() -> None:
    """Configure JAX now if it is imported, else as soon as anything imports it."""
    jax = sys.modules.get("jax")
    if jax is not None:
        configure(jax)
    elif not any(isinstance(f, _JaxImportHook) for f in sys.meta_path):
        sys.meta_path.insert(0, _JaxImportHook())
