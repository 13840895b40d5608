"""Parameter profiles (``params/``) and the datasets they name.

A profile is three flat YAML layers, merged shallowly in this order (a later layer wins), the way
papermill merges its ``-f`` files:

1. ``params/base.yaml``: every parameter once, with a comment saying what it means and its unit,
   at the values the notebooks' ``parameters`` cells hold (those of the ``default`` profile);
   ordered by notebook, each key in the section of the first notebook that declares it;
2. ``params/<profile>.yaml``, the profile's delta: only the keys whose value differs from
   ``base.yaml``, each with a comment saying why;
3. ``params/<profile>/<notebook>.yaml``: optional per-notebook overrides (for example
   ``params/ci/00_dataset_overview.yaml``), which may only set keys that notebook declares.

Each notebook receives the keys its ``parameters`` cell declares (:func:`notebook_parameters`).
A delta may only set keys ``base.yaml`` lists, with one exception by design: the profile's own
dataset, :data:`PROFILE_OWN_KEYS` (``dataset_source``, ``dataset_root``, ``synthetic_*``,
``skip_notebooks``), which has no meaningful common value and is set in each delta only
(``base.yaml`` setting one is an error too). So adding a parameter is one line in ``base.yaml``
(plus one in each delta whose value differs) and removing one is deleting its line there: a
delta still setting it is reported with its file and line.

A few keys are read by the runner itself, to make sure the profile's dataset exists before any
notebook runs (:data:`DATASET_KEYS`):

``dataset_source``
    ``external`` (a real download at ``dataset_root`` or ``$DREYEVE_ROOT``; never written),
    ``synthetic`` (the synthetic DR(eye)VE world, generated when missing) or ``fixture`` (the
    tiny test fixture of :mod:`dreyeve.data.fixture`).
``synthetic_runs``, ``synthetic_frames_per_run``, ``synthetic_scale``, ``synthetic_workers``
    the synthetic world's size (``seed`` is the profile's seed).
``skip_notebooks``
    notebooks this profile does not run (e.g. the synthetic world's own notebook on real data).
``dask_scheduler``
    address (``tcp://host:8786``) of an existing dask cluster that every per-run stage runs on
    (its workers see the dataset root and ``data/`` under the same paths); empty: a local
    cluster of one process per core (:mod:`dreyeve.study.parallel`). The runner exports it to
    the notebooks' kernels and to the generator as ``DREYEVE_DASK_SCHEDULER``.

The synthetic world is made by running ``python -m dreyeve.synth`` in a child process: the
study's core never imports the generator.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from .. import paths
from ..data import ROOT_ENV_VAR, parse_runs

DATASET_KEYS: frozenset[str] = frozenset({
    "dataset_source",
    "skip_notebooks",
    "seed",
    "synthetic_runs",
    "synthetic_frames_per_run",
    "synthetic_scale",
    "synthetic_workers",
    "dask_scheduler",
})
DATASET_SOURCES = ("external", "synthetic", "fixture")
#: Stem of the layer every profile starts from (``params/base.yaml``); not a profile itself.
BASE = "base"
#: Keys each profile sets in its own delta and ``base.yaml`` never does: the profile's dataset.
PROFILE_OWN_KEYS: frozenset[str] = frozenset({
    "dataset_source",
    "dataset_root",
    "skip_notebooks",
    "synthetic_runs",
    "synthetic_frames_per_run",
    "synthetic_scale",
    "synthetic_workers",
})


class ProfileError(ValueError):
    """A profile or override file is missing or malformed."""


@dataclass(frozen=True)
class Origin:
    """Where a parameter's value was set: a file and its 1-based line."""

    path: Path
    line: int

    def __str__(self) -> str:
        return f"{self.path}, line {self.line}"


@dataclass(frozen=True)
class Profile:
    """A profile's merged parameters and where each was set.

    Attributes:
        name: the profile (``ci``, ``default``, ``paper``).
        values: key -> value after merging ``base.yaml`` and the delta, plus ``profile``.
        origins: key -> every place that set it, base first (the last one's value wins);
            ``profile`` has none.
    """

    name: str
    values: dict[str, Any]
    origins: dict[str, tuple[Origin, ...]]


def available_profiles(params_dir: Path = paths.PARAMS_DIR) -> list[str]:
    """Names of the profiles in ``params_dir`` (every ``*.yaml`` but ``base.yaml``)."""
    return sorted(p.stem for p in params_dir.glob("*.yaml") if p.stem != BASE)


class _DuplicateKeyError(Exception):
    """A mapping of the YAML text sets one key twice."""

    def __init__(self, key: object, first_line: int, line: int):
        super().__init__(key, first_line, line)
        self.key, self.first_line, self.line = key, first_line, line


class _UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a key repeated in one mapping (where the plain loader
    keeps the last value). Keys brought in by a ``<<`` merge may still be overridden."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        first_lines: dict[Any, int] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                hash(key)
            except TypeError:
                continue  # refused below as "not a Python identifier"
            line = key_node.start_mark.line + 1
            if key in first_lines:
                raise _DuplicateKeyError(key, first_lines[key], line)
            first_lines[key] = line
        return super().construct_mapping(node, deep=deep)


def _read_flat_yaml(path: Path) -> tuple[dict[str, Any], dict[str, int]]:
    """The mapping of a params file, and the 1-based line of each key.

    Raises:
        ProfileError: for invalid YAML, a key set twice, a key that is not a Python identifier,
            or a nested mapping.
    """
    loader = _UniqueKeyLoader(path.read_text(encoding="utf-8"))
    try:
        node = loader.get_single_node()
        content = loader.construct_document(node) if node is not None else None
    except _DuplicateKeyError as exc:
        raise ProfileError(f"{path}, line {exc.line}: parameter {exc.key!r} is set twice (first "
                           f"on line {exc.first_line}); remove one of them") from None
    except yaml.YAMLError as exc:
        raise ProfileError(f"{path}: not valid YAML: {exc}") from exc
    finally:
        loader.dispose()
    if content is None:
        return {}, {}
    if not isinstance(content, dict):
        raise ProfileError(f"{path}: expected a mapping of parameter names to values")
    lines = {key_node.value: key_node.start_mark.line + 1 for key_node, _ in reversed(node.value)
             if isinstance(key_node, yaml.ScalarNode)}
    for key, value in content.items():
        where = f"{path}, line {lines[key]}" if key in lines else str(path)
        if not isinstance(key, str) or not key.isidentifier():
            raise ProfileError(f"{where}: parameter name {key!r} is not a Python identifier")
        if isinstance(value, dict):
            raise ProfileError(
                f"{where}: parameter {key!r} is a nested mapping; profiles are flat (papermill "
                f"merges parameters shallowly)")
    return content, lines


def _load_flat_yaml(path: Path) -> dict[str, Any]:
    """The mapping of a params file (:func:`_read_flat_yaml` without the lines)."""
    return _read_flat_yaml(path)[0]


def read_profile(profile: str, params_dir: Path = paths.PARAMS_DIR) -> Profile:
    """``params/base.yaml`` merged with the delta ``params/<profile>.yaml``, with where each
    value was set.

    Raises:
        ProfileError: naming the file (and line): no such profile or no base; a delta key
            ``base.yaml`` does not list (other than :data:`PROFILE_OWN_KEYS`); ``base.yaml``
            setting a :data:`PROFILE_OWN_KEYS` key or ``profile``; a delta's ``profile`` other than
            its name; an unknown ``dataset_source``; and what :func:`_read_flat_yaml` refuses.
    """
    base_path = params_dir / f"{BASE}.yaml"
    path = params_dir / f"{profile}.yaml"
    if profile == BASE:
        raise ProfileError(f"{path}: the base every profile starts from, not a profile "
                           f"(available: {', '.join(available_profiles(params_dir))})")
    if not path.is_file():
        raise ProfileError(
            f"{path}: no such profile (available: {', '.join(available_profiles(params_dir))})")
    if not base_path.is_file():
        raise ProfileError(f"{base_path}: missing; a profile is base.yaml, then its delta "
                           f"{path.name} (see dreyeve.study.profiles)")
    base, base_lines = _read_flat_yaml(base_path)
    misplaced = sorted((PROFILE_OWN_KEYS | {"profile"}) & set(base), key=base_lines.__getitem__)
    if misplaced:
        key = misplaced[0]
        raise ProfileError(
            f"{base_path}, line {base_lines[key]}: {key!r} is each profile's own "
            f"(profiles.PROFILE_OWN_KEYS): set it in every params/<profile>.yaml, not in base.yaml")
    delta, delta_lines = _read_flat_yaml(path)
    for key in delta:
        if key not in base and key not in PROFILE_OWN_KEYS and key != "profile":
            raise ProfileError(
                f"{path}, line {delta_lines[key]}: parameter {key!r} is not in {base_path}; "
                f"a delta only changes base.yaml's values: add it there first (in the section "
                f"of the first notebook that declares it, saying what it means), or remove it")
    if "profile" in delta and delta["profile"] != profile:
        raise ProfileError(f"{path}, line {delta_lines['profile']}: sets "
                           f"profile={delta['profile']!r} but is profile {profile!r}")
    origins: dict[str, tuple[Origin, ...]] = {}
    for layer, lines, layer_path in ((base, base_lines, base_path), (delta, delta_lines, path)):
        for key in layer:
            origins[key] = (*origins.get(key, ()), Origin(layer_path, lines[key]))
    origins.pop("profile", None)
    values = {**base, **delta, "profile": profile}
    source = values.get("dataset_source", "external")
    if source not in DATASET_SOURCES:
        where = delta_lines.get("dataset_source")
        raise ProfileError(f"{path}{f', line {where}' if where else ''}: dataset_source "
                           f"{source!r} is not one of {', '.join(DATASET_SOURCES)}")
    return Profile(profile, values, origins)


def load_profile(profile: str, params_dir: Path = paths.PARAMS_DIR) -> dict[str, Any]:
    """The flat parameter mapping of a profile: ``base.yaml``, then ``<profile>.yaml``
    (:func:`read_profile`), plus ``profile``."""
    return dict(read_profile(profile, params_dir).values)


def load_overrides(profile: str, notebook: str,
                   params_dir: Path = paths.PARAMS_DIR) -> tuple[Path | None, dict[str, Any]]:
    """Per-notebook overrides ``params/<profile>/<notebook>.yaml`` (empty when absent)."""
    path = params_dir / profile / f"{notebook}.yaml"
    if not path.is_file():
        return None, {}
    return path, _load_flat_yaml(path)


def notebook_parameters(profile: Profile, notebook: str, declared: Collection[str],
                        params_dir: Path = paths.PARAMS_DIR) -> dict[str, Any]:
    """What one notebook receives: the profile's values, then its overrides
    ``params/<profile>/<notebook>.yaml``, restricted to the names it ``declared``, in the
    order it declares them.

    Raises:
        ProfileError: naming the override file, when it sets a key the notebook does not declare.
    """
    override_path, overrides = load_overrides(profile.name, notebook, params_dir)
    undeclared = sorted(set(overrides) - set(declared))
    if undeclared:
        raise ProfileError(
            f"{override_path}: notebook {notebook} does not declare parameter(s) "
            f"{', '.join(undeclared)} (it declares: {', '.join(sorted(declared))})")
    merged = {**profile.values, **overrides}
    return {key: merged[key] for key in declared if key in merged}


def dataset_root(params: dict[str, Any]) -> Path:
    """Absolute dataset root of a profile (``dataset_root``, else ``$DREYEVE_ROOT``)."""
    from ..data import resolve_root

    return resolve_root(params.get("dataset_root") or None)


def ensure_dataset(params: dict[str, Any], *, progress: bool = True) -> Path:
    """Make sure the profile's dataset exists; generate it when the profile says how.

    Returns:
        The dataset root.
    """
    source = params.get("dataset_source", "external")
    if source == "external":
        from ..data import open_dataset

        try:
            return open_dataset(dataset_root(params)).root
        except FileNotFoundError as exc:
            raise ProfileError(
                f"{exc}\nThis profile reads a real DR(eye)VE download: set dataset_root in "
                f"params/{params['profile']}.yaml or export {ROOT_ENV_VAR}=/path/to/DREYEVE_DATA"
            ) from exc
    root = dataset_root(params)
    if source == "fixture":
        from ..data import fixture

        if not fixture.is_complete(root):
            fixture.write_fixture(root)
    elif source == "synthetic":
        generate_synthetic(root, params, progress=progress)
    return root


def generate_synthetic(root: Path, params: dict[str, Any], *, progress: bool = True) -> None:
    """Make (or complete) the profile's synthetic world at ``root`` with ``python -m
    dreyeve.synth``. A world of ours under ``data/`` made with other settings or an older
    generator is a stale derived product and is made again; anything outside ``data/`` is the
    user's and is never deleted.

    Raises:
        ProfileError: when the generator fails (its message is passed on).
    """
    workers = params.get("synthetic_workers") or 0
    command = [sys.executable, "-m", "dreyeve.synth", "--root", str(root),
               "--runs", ",".join(str(r) for r in parse_runs(params.get("synthetic_runs", "all"))),
               "--frames", str(int(params["synthetic_frames_per_run"])),
               "--scale", repr(float(params["synthetic_scale"])),
               "--seed", str(int(params.get("seed", 0))), "--workers", str(int(workers))]
    if root.resolve().is_relative_to(paths.DATA_DIR.resolve()):
        command.append("--replace-stale")
    if not progress:
        command.append("--no-progress")
    result = subprocess.run(command)
    if result.returncode != 0:
        raise ProfileError(f"generating the synthetic world at {root} failed (exit "
                           f"{result.returncode}); the generator's message is printed above:\n"
                           f"  {' '.join(command)}")
