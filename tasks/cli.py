"""The former home of the ``bench show`` command, which is now :mod:`morphbench.show`.

``bench show`` reads run stores and builds protocols, which the tasks may not import (imports
point sim <- tasks <- protocols, harness), so it moved up a layer. Code written against the old
location still works: a name looked up here (``register_commands``, ``play``, ...) is taken from
:mod:`morphbench.show` on first use. Nothing in morphbench imports this module.
"""

from importlib import import_module
from typing import Any


def __getattr__(name: str) -> Any:
    """A name of :mod:`morphbench.show`, looked up there."""
    return getattr(import_module("morphbench.show"), name)
