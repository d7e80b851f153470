"""Controllers added as plugins: every module of this package is imported by
:mod:`aerogs_cli.laws.registry` when the registry is first imported, and registers its
controller there with :func:`aerogs_cli.laws.registry.register_controller`.

Adding a controller is one module here (its law, a class with the
:class:`~aerogs_cli.laws.base.ControlLaw` methods, and its decorated builder)
plus its test.  Keep the module's top level light (import numpy, the config types and the
registry; import the heavy parts inside the builder), since the config imports the
registry to check ``simulate.controller`` names.  The built-in controllers are registered
in :mod:`aerogs_cli.laws.registry` itself.
"""
