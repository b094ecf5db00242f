"""
Refuse parameters a node does not declare (rclpy silently ignores them).

After declaring its parameters a node calls :func:`check_overrides`: names rclpy itself
understands pass, a name that only comes from a ``/**`` section of a params file gets a
warning, any other unknown name is refused naming the closest known parameter
(docs/operations.md, *Parameters that do not exist*). Where a name came from is read off the
command line (:class:`ParamSources`); overrides given to the node's constructor count as
explicit.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
import difflib
from pathlib import Path
from typing import Any

from imu_planar_odom.core.config import REMOVED

#: Parameters every rclpy node understands.
RCLPY_NAMES = frozenset({'use_sim_time', 'start_type_description_service'})
#: Prefixes of parameters rclpy understands.
RCLPY_PREFIXES = ('qos_overrides.',)


def _flatten(values: Any, prefix: str = '') -> list[str]:
    """Return the parameter names of a ``ros__parameters`` mapping (nested keys dotted)."""
    if not isinstance(values, dict):
        return [prefix] if prefix else []
    names = []
    for key, value in values.items():
        name = f'{prefix}.{key}' if prefix else str(key)
        names += _flatten(value, name) if isinstance(value, dict) else [name]
    return names


def _names_this_node(section: str, node_name: str) -> bool:
    """Whether a params-file section (``/tracker``, ``tracker``, ``/**/tracker``) is ours."""
    s = section.strip()
    return s.lstrip('/') == node_name or s.endswith(f'/{node_name}') or s == f'**/{node_name}'


@dataclass(frozen=True)
class ParamSources:
    """
    Where overrides came from, read off a command line.

    :param files: the ``--params-file`` paths, in order.
    :param explicit: names given with ``-p NAME:=VALUE``.
    """

    files: tuple[str, ...] = ()
    explicit: frozenset[str] = field(default_factory=frozenset)

    @classmethod
    def from_argv(cls, argv: Sequence[str]) -> ParamSources:
        """Return the params files and ``-p`` names inside the ``--ros-args`` of ``argv``."""
        files: list[str] = []
        explicit: set[str] = set()
        in_ros = False
        args = list(argv)
        i = 0
        while i < len(args):
            a = args[i]
            if a == '--ros-args':
                in_ros = True
            elif a == '--':
                in_ros = False
            elif in_ros and a == '--params-file' and i + 1 < len(args):
                files.append(args[i + 1])
                i += 1
            elif in_ros and a in ('-p', '--param') and i + 1 < len(args):
                name = args[i + 1].split(':=', 1)[0]
                explicit.add(name.split(':', 1)[-1])  # 'node:name' rule: the name
                i += 1
            i += 1
        return cls(tuple(files), frozenset(explicit))

    def shared_only(self, node_name: str) -> set[str]:
        """Return names set only in ``/**`` sections (not for this node, not by ``-p``)."""
        import yaml
        wildcard: set[str] = set()
        ours: set[str] = set()
        for path in self.files:
            try:
                doc = yaml.safe_load(Path(path).read_text(encoding='utf-8'))
            except (OSError, UnicodeDecodeError, yaml.YAMLError):
                continue  # rcl has already refused a file it cannot read
            if not isinstance(doc, dict):
                continue
            for section, body in doc.items():
                params = body.get('ros__parameters') if isinstance(body, dict) else None
                names = set(_flatten(params)) if isinstance(params, dict) else set()
                if str(section).strip() in ('/**', '**'):
                    wildcard |= names
                elif _names_this_node(str(section), node_name):
                    ours |= names
        return wildcard - ours - set(self.explicit)


def closest(name: str, known: Iterable[str]) -> str:
    """Return the known name closest to ``name`` (by difflib's ratio)."""
    known = sorted(known)
    match = difflib.get_close_matches(name, known, n=1, cutoff=0.0)
    return match[0] if match else known[0]


def check_overrides(overrides: Iterable[str], declared: Iterable[str], node_name: str,
                    sources: ParamSources | None = None) -> tuple[str | None, list[str]]:
    """
    Sort the override names a node did not declare into a refusal and warnings.

    :param overrides: the names rclpy holds overrides for (``Node._parameter_overrides``).
    :param declared: the names the node declared.
    :param sources: where the overrides came from (None: every override is explicit).
    :returns: (one line refusing the first unknown explicit name, or None; a warning line per
        name that only a ``/**`` section set).
    """
    declared = set(declared)
    unknown = sorted(n for n in overrides if n not in declared and n not in RCLPY_NAMES
                     and not n.startswith(RCLPY_PREFIXES))
    shared = sources.shared_only(node_name) if sources is not None else set()
    warnings = [f'parameter {n!r} from a /** section of a params file is not one of '
                f"{node_name}'s (meant for another node?); ignored" for n in unknown
                if n in shared]
    refused = [n for n in unknown if n not in shared]
    if not refused:
        return None, warnings
    first = refused[0]
    if first in REMOVED:
        return f'parameter {first!r} was removed: {REMOVED[first]}', warnings
    more = f' (and {len(refused) - 1} more: {", ".join(refused[1:])})' if len(refused) > 1 else ''
    return (f'unknown parameter {first!r} for {node_name}: did you mean '
            f'{closest(first, declared)!r}?{more} (`{node_name} --help` lists them)'), warnings
