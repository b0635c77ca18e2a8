"""``new_plugin``: write a plugin package skeleton that works and passes its group's checker (``viewil plugins new``).

The package, ``DIR/NAME/``::

    pyproject.toml          the entry point NAME under viewil.GROUP, and pytest settings
    README.md
    MODULE/__init__.py      MODULE is NAME with "-" as "_"
    MODULE/plugin.py        the plugin class and its Params model (``view_core.testing.templates``)
    tests/test_MODULE.py    the group's conformance checker and a parameter test

NAME must be a lowercase slug ("every-third"); the class is its CamelCase ("EveryThird"). Nothing is overwritten.
"""

from __future__ import annotations

import difflib
import importlib.util
import keyword
import re
from pathlib import Path
from string import Template

from view_core.errors import ConfigError
from view_core.interfaces import GROUPS
from view_core.registry import family_of
from view_core.testing import templates

__all__ = ["new_plugin", "plugin_names", "SLUG"]

#: a package-friendly plugin name: lowercase letters and digits in words joined by single hyphens
SLUG = re.compile(r"[a-z][a-z0-9]*(?:-[a-z0-9]+)*")
_MAX_LEN = 50
#: names the templates import or define: a class called one of these would shadow it
_RESERVED = {
    "Any",
    "Box",
    "Camera",
    "ClassVar",
    "ExplorationProblem",
    "Feedback",
    "Field",
    "HandDetection",
    "ModelFileError",
    "NotFittedError",
    "ObjectDetection",
    "Params",
    "Path",
    "Phase",
    "Plan",
    "Registry",
    "RobotNotConnectedError",
    "RolloutResult",
    "Scene",
    "Seed",
    "ShapeError",
    "Trajectory",
    *(cls.__name__ for cls in GROUPS.values()),
}
_CHECKERS = {
    "compressors": "check_compressor",
    "samplers": "check_sampler",
    "optimizers": "check_optimizer",
    "explorers": "check_explorer",
    "robots": "check_robot",
    "hand_detectors": "check_hand_detector",
    "object_detectors": "check_object_detector",
    "residuals": "check_residual",
}


def _family(group: str) -> str:
    family = family_of(group)
    if family not in GROUPS:
        close = difflib.get_close_matches(family, GROUPS, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ConfigError(f"unknown plugin group {group!r}{hint} available: {', '.join(GROUPS)}", key="group")
    return family


def plugin_names(name: str) -> tuple[str, str]:
    """(module, class) for plugin ``name``; ConfigError when it is not a usable slug."""
    if not (SLUG.fullmatch(name) and len(name) <= _MAX_LEN):
        raise ConfigError(
            f"plugin name {name!r} is not a package-friendly slug: use lowercase letters, digits and single hyphens, "
            f"starting with a letter, at most {_MAX_LEN} characters (e.g. 'every-third')",
            key="name",
        )
    module = name.replace("-", "_")
    if keyword.iskeyword(module):
        raise ConfigError(f"plugin name {name!r} would make the package {module!r}, a Python keyword", key="name")
    base = "".join(part.capitalize() for part in name.split("-"))
    return module, base + "Plugin" if base in _RESERVED else base


def new_plugin(group: str, name: str, out: str | Path = ".") -> Path:
    """Write plugin ``name`` of ``group`` into ``out/name`` and return that directory.

    Raises ConfigError for an unknown group, a name that is not a slug or whose package already exists on the
    import path (it would shadow that module), and a target directory that already exists.
    """
    family = _family(group)
    module, cls = plugin_names(name)
    if importlib.util.find_spec(module) is not None:
        raise ConfigError(
            f"plugin name {name!r}: a module {module!r} is already importable here, and the new package would shadow "
            "it; choose another name",
            key="name",
        )
    root = Path(out) / name
    if root.exists():
        raise ConfigError(f"{root} already exists; refusing to overwrite it (choose another --out or name)", key="out")
    template = templates.TEMPLATES[family]
    values = {
        "Class": cls,
        "module": module,
        "name": name,
        "group": family,
        "dist": f"viewil-{name}",
        "checker": _CHECKERS[family],
        "summary": template.summary,
        "bad_param": template.bad_param,
    }
    files = {
        "pyproject.toml": templates.PYPROJECT,
        "README.md": templates.README,
        f"{module}/__init__.py": templates.INIT,
        f"{module}/plugin.py": template.source,
        f"tests/test_{module}.py": templates.TEST,
    }
    rendered = {path: Template(text).substitute(values) for path, text in files.items()}
    root.mkdir(parents=True)
    for path, text in rendered.items():
        target = root / path
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(text)
    return root
