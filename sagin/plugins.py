"""Extensions outside the package: modules that register algorithms, variants and arms.

A plugin is a module that calls :func:`policies.factory.register_algorithm`,
:func:`sagin.variants.register_variant` and :func:`sagin.experiments.registry.register_arm`
when imported (``examples/maskable_ppo.py`` is one). The command lines load the plugins
named by

* the environment variable ``SAGIN_PLUGINS``: comma-separated module names, e.g.
  ``SAGIN_PLUGINS=examples.maskable_ppo python train.py --algo maskable-ppo-csi``;
* the ``sagin.plugins`` entry-point group of installed packages (``[project.entry-points.
  "sagin.plugins"] mine = "mypkg.sagin_plugin"``).

Each module is imported once per process; a plugin that fails to import stops the command
with its name (a silently missing arm would look like a result).
"""

from __future__ import annotations

import importlib
import os
from importlib.metadata import entry_points

__all__ = ["ENV_VAR", "GROUP", "PluginError", "load_plugins"]

ENV_VAR = "SAGIN_PLUGINS"
GROUP = "sagin.plugins"
_loaded: set[str] = set()


class PluginError(RuntimeError):
    """A named plugin could not be loaded."""


def load_plugins() -> list[str]:
    """Import every plugin named by :data:`ENV_VAR` and the :data:`GROUP` entry points (each
    once); returns the names loaded by this call.

    :raises PluginError: a plugin fails to import, naming it and where it was named.
    """
    named = [(n.strip(), ENV_VAR) for n in os.environ.get(ENV_VAR, "").split(",") if n.strip()]
    named += [(ep.value, f"entry point {ep.name!r}") for ep in entry_points(group=GROUP)]
    new = []
    for module, origin in named:
        if module in _loaded:
            continue
        try:
            importlib.import_module(module)
        except Exception as exc:
            raise PluginError(f"plugin {module!r} ({origin}) failed to load: {exc}") from exc
        _loaded.add(module)
        new.append(module)
    return new
