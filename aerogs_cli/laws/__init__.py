"""The control laws, one module per controller: each registers its builder into
:data:`aerogs_cli.core.registry.CONTROLLERS` with
:func:`aerogs_cli.laws.registry.register_controller` when imported, and every module of
this package is imported with it (:func:`discover_controllers`).

Adding a controller is one module here (its law, a class with the
:class:`~aerogs_cli.design.online.ControlLaw` methods, and its decorated builder) plus its
test.  :mod:`.base` (the laws' shared pieces), :mod:`.factory` (the builders' shared
pieces) and :mod:`.registry` register nothing.
"""

from ..core.registry import discover

__all__ = ["discover_controllers"]

#: The modules of this package that are not controllers.
NOT_PLUGINS = ("base", "factory", "registry")


def discover_controllers() -> list[str]:
    """Import every module of this package not imported yet (each registers its
    controller); returns the modules imported, in name order."""
    return discover(__name__, __path__, skip=NOT_PLUGINS)


discover_controllers()
