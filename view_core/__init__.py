"""viewil core: the data model, plugin interfaces and registry, and the orchestration around them.

The core imports no plugin and no heavy or hardware library; implementations are picked by name
(see ``view_core.registry.Registry``).
"""

from view_core.errors import *  # noqa: F403
from view_core.interfaces import *  # noqa: F403
from view_core.model import *  # noqa: F403
from view_core.registry import Registry as Registry

__version__ = "0.1.0"
