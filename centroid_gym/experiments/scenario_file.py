"""Scenario files: a transfer scenario as a small TOML file, read, checked and written.

A file holds everything a :class:`~centroid_gym.experiments.scenarios.Scenario` holds, one key per
field, under the field's own name (``n_episodes`` is the paper's ``N``, ``horizon`` its
``H``), with the two environments as tables::

    format = 1
    name = "my-lake"
    title = "FrozenLake 8x8, my map: slippery (1/3) to success rate 0.6"
    model = "opt"
    gamma = 0.95
    target_gammas = [0.95]
    n_episodes = 100
    horizon = 100
    grid = [8, 8]
    directions = "frozenlake"

    [source]
    id = "FrozenLake-v1"
    [source.kwargs]
    desc = ["SFFFFFFF", ...]

    [target]
    id = "FrozenLake-v1"
    [target.kwargs]
    desc = ["SFFFFFFF", ...]
    success_rate = 0.6

:func:`load_scenario` reads one and checks it: every field against its expected form,
unknown fields refused, then (``check_envs``) the environments made and compared (the
same ``Discrete`` state and action spaces, a start state, grid and directions that fit,
a dataset of the right shape). Every error is one line, a :class:`ScenarioFileError`
naming the file, the field as a dotted path (``source.kwargs``, ``target_gammas[1]``) and
what was expected. :func:`dump_scenario` and :func:`scenario_to_toml` write a scenario
back (``load(dump(s)) == s`` for every built-in one); :func:`scenario_to_dict` and
:func:`scenario_from_dict` give the same content as a JSON-able dict (what a benchmark
job carries to its worker).

The reference of the format, field by field, is :data:`FIELDS` and the documentation
page "Your own transfer benchmark".
"""

from __future__ import annotations

import difflib
import json
import math
import os
import re
import tomllib
from collections.abc import Mapping
from dataclasses import fields as dataclass_fields
from pathlib import Path
from typing import Any

from centroid_gym._grid import CLIFFWALKING_DIRECTIONS, FROZENLAKE_DIRECTIONS, GRID_DIRECTIONS
from centroid_gym._io import atomic_open
from centroid_gym.behavior import MODELS
from centroid_gym.experiments.methods import METHODS
from centroid_gym.experiments.scenarios import (
    DYNAMICS_SHIFT,
    MINARI_PREFIX,
    MINIGRID_WRAPPER,
    EnvConfig,
    Scenario,
    load_expert_dataset,
)

__all__ = [
    "DIRECTION_PRESETS",
    "ENV_FIELDS",
    "FIELDS",
    "FORMAT_VERSION",
    "SHIFT_FIELDS",
    "ScenarioFileError",
    "check_scenario_envs",
    "dump_scenario",
    "load_scenario",
    "scenario_from_dict",
    "scenario_from_toml",
    "scenario_to_dict",
    "scenario_to_toml",
]

#: The version of the file format this module reads and writes (the ``format`` key).
FORMAT_VERSION = 1

#: Named action layouts for ``directions`` (``(d_row, d_col)`` of each action).
DIRECTION_PRESETS: Mapping[str, tuple[tuple[int, int], ...]] = {
    "grid": GRID_DIRECTIONS,
    "frozenlake": FROZENLAKE_DIRECTIONS,
    "cliffwalking": CLIFFWALKING_DIRECTIONS,
}

#: Top-level fields: ``name -> what is expected`` (the documentation of the format).
FIELDS: Mapping[str, str] = {
    "format": f"optional, the format version: {FORMAT_VERSION}",
    "name": "required, the scenario's name: letters, digits, '.', '_' or '-' (used in file names)",
    "title": "optional, one line for tables and figures (default: the name)",
    "note": "optional, what to expect, said in advance",
    "source": "required table, the source environment M (see the environment fields)",
    "target": "required table, the target environment M' (see the environment fields)",
    "model": f"required, the expert's model of behaviour: one of {', '.join(MODELS)}",
    "temperature": "optional number > 0, lambda (mce) or beta (birl); default 1.0",
    "gamma": "required number in [0, 1), the discount of M",
    "target_gammas": "optional non-empty array of numbers in [0, 1), the discounts of M' (default [gamma])",
    "n_episodes": "required integer >= 1, N, the number of demonstrations",
    "horizon": "required integer >= 1, H, their length",
    "target_start": "optional integer >= 0, the start state of M' (default: the target's own start)",
    "budget": "optional number >= 0, the budget on the target's cost (0 with forbidden cells: a hard "
    "constraint); omitted: no constraint",
    "target_mix": "optional number in [0, 1]: M' has the dynamics (1 - w) P_M + w P_target",
    "grid": "optional [rows, cols] for the policy panels (rows * cols = number of states)",
    "directions": "optional, the move of each action in the panels: 'grid', 'frozenlake', "
    "'cliffwalking' or an array of [d_row, d_col] pairs (default 'grid')",
    "methods": "optional array of method names to run (default: all of them)",
    "expert_dataset": "optional, a recorded dataset as the expert instead of a planned one: a file "
    "written by Demonstrations.save or `centroid-gym collect` (relative to the scenario file) or "
    f"'{MINARI_PREFIX}ID' for a local Minari dataset",
}

#: Fields of the ``source`` and ``target`` tables.
ENV_FIELDS: Mapping[str, str] = {
    "id": "required, a registered Gymnasium id (FrozenLake-v1, centroid_gym/GridWorld-v0, ...)",
    "kwargs": "optional table, the keyword options of gymnasium.make",
    "minigrid": "optional bool, wrap a MiniGrid environment in centroid_envs.MiniGridTabular",
    "layout_seed": "optional integer >= 0, with minigrid: the seed fixing a random layout",
    "shift": "optional table, centroid_envs.DynamicsShift around the environment (shifted dynamics)",
}

#: Fields of a ``shift`` table (the options of ``centroid_envs.DynamicsShift``).
SHIFT_FIELDS: Mapping[str, str] = {
    "action_permutation": "optional array, the action run below for each action taken (a permutation)",
    "slip": "optional number in [0, 1], the probability of running a uniformly random action",
    "initial": "optional, a new start: a state index or an array of start probabilities",
}

_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


class ScenarioFileError(ValueError):
    """A scenario file that cannot be used: one line, ``FILE: FIELD: what was expected``."""


def _given(x: Any) -> str:
    """``x`` as an error message shows it: its TOML-ish value and its type."""
    kind = {bool: "bool", int: "integer", float: "number", str: "string", list: "array", dict: "table",
            tuple: "array"}.get(type(x), type(x).__name__)
    text = json.dumps(x) if isinstance(x, str | bool | int | float) else repr(x)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{text} ({kind})"


class _Checker:
    """Field checks that raise one-line :class:`ScenarioFileError` naming ``origin``."""

    def __init__(self, origin: str) -> None:
        self.origin = origin

    def fail(self, field: str | None, message: str) -> ScenarioFileError:
        where = f"{self.origin}: {field}: " if field else f"{self.origin}: "
        return ScenarioFileError(where + " ".join(message.split()))

    def expect(self, field: str, what: str, value: Any) -> ScenarioFileError:
        return self.fail(field, f"expected {what}, got {_given(value)}")

    def table(self, value: Any, field: str) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            raise self.expect(field, "a table", value)
        return value

    def known(self, data: Mapping[str, Any], allowed: Mapping[str, str], prefix: str = "") -> None:
        for key in data:
            if key not in allowed:
                close = difflib.get_close_matches(str(key), list(allowed), n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                raise self.fail(
                    None, f"unknown field {prefix + str(key)!r}{hint}; the fields are {', '.join(allowed)}"
                )

    def required(self, data: Mapping[str, Any], key: str, prefix: str = "") -> Any:
        if key not in data:
            raise self.fail(f"{prefix}{key}", f"missing; expected {FIELDS.get(key) or ENV_FIELDS[key]}")
        return data[key]

    def string(self, value: Any, field: str, *, pattern: re.Pattern[str] | None = None, what: str = "a string"
               ) -> str:
        if not isinstance(value, str) or (pattern is not None and not pattern.fullmatch(value)):
            raise self.expect(field, what, value)
        return value

    def integer(self, value: Any, field: str, *, minimum: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            raise self.expect(field, f"an integer >= {minimum}", value)
        return int(value)

    def number(self, value: Any, field: str, *, lo: float, hi: float, hi_open: bool, what: str) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float) or math.isnan(value):
            raise self.expect(field, what, value)
        if value < lo or value > hi or (hi_open and value >= hi):
            raise self.expect(field, what, value)
        return float(value)

    def gamma(self, value: Any, field: str) -> float:
        return self.number(value, field, lo=0.0, hi=1.0, hi_open=True, what="a number in [0, 1)")

    def array(self, value: Any, field: str, what: str) -> list[Any]:
        if not isinstance(value, list | tuple):
            raise self.expect(field, what, value)
        return list(value)


def _freeze(value: Any) -> Any:
    """TOML/JSON values as a scenario holds them: arrays as tuples (nested), tables as dicts."""
    if isinstance(value, list | tuple):
        return tuple(_freeze(v) for v in value)
    if isinstance(value, Mapping):
        return {str(k): _freeze(v) for k, v in value.items()}
    return value


def _env(c: _Checker, value: Any, field: str) -> EnvConfig:
    data = c.table(value, field)
    c.known(data, ENV_FIELDS, prefix=f"{field}.")
    env_id = c.string(c.required(data, "id", prefix=f"{field}."), f"{field}.id",
                      what="a registered Gymnasium id (a non-empty string)")
    if not env_id:
        raise c.expect(f"{field}.id", "a registered Gymnasium id (a non-empty string)", env_id)
    kwargs = c.table(data.get("kwargs", {}), f"{field}.kwargs")
    for key in kwargs:
        if not isinstance(key, str) or not key.isidentifier():
            raise c.expect(f"{field}.kwargs", "keyword names (identifiers)", key)
    minigrid = data.get("minigrid", False)
    if not isinstance(minigrid, bool):
        raise c.expect(f"{field}.minigrid", "true or false", minigrid)
    seed = data.get("layout_seed")
    if seed is not None:
        seed = c.integer(seed, f"{field}.layout_seed", minimum=0)
        if not minigrid:
            raise c.fail(f"{field}.layout_seed", "fixes the layout of a MiniGrid environment: it needs "
                         "minigrid = true")
    shift = data.get("shift")
    if shift is not None:
        shift = dict(c.table(shift, f"{field}.shift"))
        c.known(shift, SHIFT_FIELDS, prefix=f"{field}.shift.")
        if "action_permutation" in shift:
            perm = c.array(shift["action_permutation"], f"{field}.shift.action_permutation",
                           "an array of action indices (a permutation)")
            for i, a in enumerate(perm):
                c.integer(a, f"{field}.shift.action_permutation[{i}]", minimum=0)
        if "slip" in shift:
            shift["slip"] = c.number(shift["slip"], f"{field}.shift.slip", lo=0.0, hi=1.0, hi_open=False,
                                     what="a number in [0, 1]")
        if "initial" in shift:
            start = shift["initial"]
            if isinstance(start, list | tuple):
                for i, p in enumerate(start):
                    c.number(p, f"{field}.shift.initial[{i}]", lo=0.0, hi=1.0, hi_open=False,
                             what="a probability in [0, 1]")
            else:
                c.integer(start, f"{field}.shift.initial", minimum=0)
        shift = _freeze(shift)
    return EnvConfig(env_id, _freeze(kwargs), minigrid, seed, shift)


def _directions(c: _Checker, value: Any) -> tuple[tuple[int, int], ...]:
    what = f"one of {', '.join(map(repr, DIRECTION_PRESETS))} or an array of [d_row, d_col] integer pairs"
    if isinstance(value, str):
        if value not in DIRECTION_PRESETS:
            raise c.expect("directions", what, value)
        return DIRECTION_PRESETS[value]
    pairs = c.array(value, "directions", what)
    if not pairs:
        raise c.expect("directions", what, value)
    out = []
    for i, pair in enumerate(pairs):
        if (
            not isinstance(pair, list | tuple)
            or len(pair) != 2
            or any(isinstance(x, bool) or not isinstance(x, int) for x in pair)
        ):
            raise c.expect(f"directions[{i}]", "a [d_row, d_col] pair of integers", pair)
        out.append((int(pair[0]), int(pair[1])))
    return tuple(out)


def _methods(c: _Checker, value: Any) -> tuple[str, ...]:
    what = f"an array of method names from {', '.join(METHODS)}"
    names = c.array(value, "methods", what)
    if not names:
        raise c.expect("methods", what, value)
    for i, m in enumerate(names):
        if not isinstance(m, str) or m not in METHODS:
            raise c.expect(f"methods[{i}]", f"a method name from {', '.join(METHODS)}", m)
    if len(set(names)) != len(names):
        raise c.expect("methods", "each method once", value)
    return tuple(names)


def _dataset_ref(c: _Checker, value: Any, base_dir: Path | None) -> str:
    what = f"a dataset file path or '{MINARI_PREFIX}ID'"
    text = c.string(value, "expert_dataset", what=what)
    if not text:
        raise c.expect("expert_dataset", what, value)
    if text.startswith(MINARI_PREFIX):
        if not text[len(MINARI_PREFIX):]:
            raise c.expect("expert_dataset", what, value)
        return text
    path = Path(text).expanduser()
    if not path.is_absolute() and base_dir is not None:
        path = base_dir / path
    if not path.is_file():
        raise c.fail("expert_dataset", f"no such dataset file {text!r} (looked for {str(path)!r})")
    return str(path.resolve())


def scenario_from_dict(
    data: Mapping[str, Any],
    *,
    origin: str = "<scenario>",
    base_dir: str | os.PathLike[str] | None = None,
    check_envs: bool = False,
) -> Scenario:
    """The scenario a parsed file (or :func:`scenario_to_dict`) describes, checked field by
    field (see :data:`FIELDS`).

    Args:
        data: the file's content as a mapping (TOML tables as dicts, arrays as lists).
        origin: what the errors name as the file.
        base_dir: the folder a relative ``expert_dataset`` path is resolved against
            (default: the current folder).
        check_envs: also make both environments and check that they fit together and
            with the other fields (see :func:`check_scenario_envs`).

    Raises:
        ScenarioFileError: one line naming ``origin``, the field and what was expected.
    """
    c = _Checker(origin)
    data = c.table(data, "the file")
    c.known(data, FIELDS)
    version = data.get("format", FORMAT_VERSION)
    if isinstance(version, bool) or version != FORMAT_VERSION:
        raise c.expect("format", f"{FORMAT_VERSION} (the version this library reads)", version)
    name = c.string(c.required(data, "name"), "name", pattern=_NAME,
                    what="letters, digits, '.', '_' or '-' (at most 100, starting with a letter or digit)")
    kw: dict[str, Any] = {"name": name}
    kw["title"] = c.string(data.get("title", name), "title", what="a one-line string")
    if "\n" in kw["title"]:
        raise c.expect("title", "a one-line string", kw["title"])
    kw["note"] = c.string(data.get("note", ""), "note")
    kw["source"] = _env(c, c.required(data, "source"), "source")
    kw["target"] = _env(c, c.required(data, "target"), "target")
    model = c.required(data, "model")
    if not isinstance(model, str) or model not in MODELS:
        raise c.expect("model", f"one of {', '.join(map(repr, MODELS))}", model)
    kw["model"] = model
    kw["temperature"] = c.number(data.get("temperature", 1.0), "temperature", lo=0.0, hi=math.inf,
                                 hi_open=True, what="a number > 0")
    if kw["temperature"] <= 0:
        raise c.expect("temperature", "a number > 0", data.get("temperature"))
    kw["gamma"] = c.gamma(c.required(data, "gamma"), "gamma")
    gammas = c.array(data.get("target_gammas", [kw["gamma"]]), "target_gammas",
                     "a non-empty array of numbers in [0, 1)")
    if not gammas:
        raise c.expect("target_gammas", "a non-empty array of numbers in [0, 1)", gammas)
    kw["target_gammas"] = tuple(c.gamma(g, f"target_gammas[{i}]") for i, g in enumerate(gammas))
    if len(set(kw["target_gammas"])) != len(gammas):
        raise c.expect("target_gammas", "distinct discounts", gammas)
    kw["n_episodes"] = c.integer(c.required(data, "n_episodes"), "n_episodes", minimum=1)
    kw["horizon"] = c.integer(c.required(data, "horizon"), "horizon", minimum=1)
    if "target_start" in data:
        kw["target_start"] = c.integer(data["target_start"], "target_start", minimum=0)
    if "budget" in data:
        kw["budget"] = c.number(data["budget"], "budget", lo=0.0, hi=math.inf, hi_open=True,
                                what="a finite number >= 0")
    if "target_mix" in data:
        kw["target_mix"] = c.number(data["target_mix"], "target_mix", lo=0.0, hi=1.0, hi_open=False,
                                    what="a number in [0, 1]")
    if "grid" in data:
        grid = c.array(data["grid"], "grid", "[rows, cols], two integers >= 1")
        if len(grid) != 2:
            raise c.expect("grid", "[rows, cols], two integers >= 1", data["grid"])
        kw["grid"] = tuple(c.integer(g, f"grid[{i}]", minimum=1) for i, g in enumerate(grid))
    if "directions" in data:
        kw["directions"] = _directions(c, data["directions"])
    if "methods" in data:
        kw["methods"] = _methods(c, data["methods"])
    if "expert_dataset" in data:
        kw["expert_dataset"] = _dataset_ref(c, data["expert_dataset"], None if base_dir is None
                                            else Path(base_dir))
    if "expert_dataset" in kw:
        for i, m in enumerate(kw.get("methods", ())):
            if "expert" in METHODS[m].needs:
                raise c.fail(f"methods[{i}]", f"{m!r} needs the expert's policy, which an expert from a "
                             "dataset does not have: leave it out")
    try:
        scenario = Scenario(**kw)
    except (TypeError, ValueError) as exc:  # the checks above should leave nothing here
        raise c.fail(None, str(exc)) from None
    if check_envs:
        check_scenario_envs(scenario, origin=origin)
    return scenario


def scenario_from_toml(
    text: str,
    *,
    origin: str = "<string>",
    base_dir: str | os.PathLike[str] | None = None,
    check_envs: bool = False,
) -> Scenario:
    """The scenario of the TOML ``text`` (see :func:`scenario_from_dict`)."""
    c = _Checker(origin)
    if not isinstance(text, str):
        raise TypeError(f"text must be a str, got {type(text).__name__}")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise c.fail(None, f"not a valid TOML file: {exc}") from None
    return scenario_from_dict(data, origin=origin, base_dir=base_dir, check_envs=check_envs)


def load_scenario(path: str | os.PathLike[str], *, check_envs: bool = True) -> Scenario:
    """The scenario of the file at ``path``, checked (with ``check_envs``, the environments
    too: see :func:`check_scenario_envs`). A relative ``expert_dataset`` is read from the
    file's folder.

    Raises:
        ScenarioFileError: one line naming the file, the field and what was expected
            (a missing or unreadable file included).
    """
    if not isinstance(path, str | os.PathLike):
        raise TypeError(f"path must be a file path (str or os.PathLike), got {type(path).__name__}")
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ScenarioFileError(f"{path}: cannot read the scenario file: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ScenarioFileError(f"{path}: not a scenario file: not UTF-8 text") from None
    return scenario_from_toml(text, origin=str(path), base_dir=p.resolve().parent, check_envs=check_envs)


# -- checks that need the environments -----------------------------------------------------
def check_scenario_envs(scenario: Scenario, *, origin: str = "<scenario>") -> None:
    """Make both environments of ``scenario`` and check what a run would otherwise find late:
    ids that are registered, options the environments accept, ``Discrete`` state and
    action spaces of the same sizes, a MiniGrid environment wrapped, ``target_start``,
    ``grid`` and ``directions`` that fit them, and an ``expert_dataset`` that loads with
    the source's number of states and actions and at least ``n_episodes`` episodes.

    Raises:
        ScenarioFileError: one line naming ``origin`` and the field.
    """
    c = _Checker(origin)
    sizes = {}
    for field in ("source", "target"):
        sizes[field] = _env_sizes(c, getattr(scenario, field), field)
    if sizes["source"] != sizes["target"]:
        (S, A), (S2, A2) = sizes["source"], sizes["target"]
        raise c.fail("target", f"has {S2} states and {A2} actions where the source has {S} and {A}: a "
                     "reward of one cannot be used in the other")
    S, A = sizes["source"]
    if scenario.target_start is not None and scenario.target_start >= S:
        raise c.expect("target_start", f"a state in [0, {S})", scenario.target_start)
    if scenario.grid is not None and scenario.grid[0] * scenario.grid[1] != S:
        raise c.expect("grid", f"[rows, cols] with rows * cols = {S} (the number of states)",
                       list(scenario.grid))
    if scenario.grid is not None and len(scenario.directions) != A:  # drawn only with a grid
        n = len(scenario.directions)
        raise c.fail("directions", f"expected one [d_row, d_col] per action ({A}), got {n}")
    ref = scenario.expert_dataset
    if ref is not None:
        try:
            demos = load_expert_dataset(ref)
        except Exception as exc:
            text = str(exc).strip().splitlines()
            raise c.fail("expert_dataset", f"cannot read {ref!r}: {text[0] if text else type(exc).__name__}"
                         ) from None
        if (demos.n_states, demos.n_actions) != (S, A):
            raise c.fail("expert_dataset", f"{ref!r} has {demos.n_states} states and {demos.n_actions} "
                         f"actions where the source has {S} and {A}")
        if len(demos) < scenario.n_episodes:
            raise c.fail("n_episodes", f"expected at most the {len(demos)} episodes of the expert dataset, "
                         f"got {scenario.n_episodes}")


def _env_sizes(c: _Checker, config: EnvConfig, field: str) -> tuple[int, int]:
    import warnings

    import gymnasium as gym
    import minigrid  # noqa: F401  (registers the MiniGrid ids; the centroid_gym/ ones are the library's)
    from gymnasium import spaces
    from gymnasium.envs.registration import load_env_creator

    try:
        gym.spec(config.id)
    except gym.error.Error as exc:
        raise c.fail(f"{field}.id", f"{config.id!r} is not a registered Gymnasium id ({exc})") from None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            env = gym.make(config.id, **dict(config.kwargs))
    except Exception as exc:
        text = str(exc).strip().splitlines()
        raise c.fail(f"{field}.kwargs", f"cannot make {config.id!r} with these options: "
                     f"{text[0] if text else type(exc).__name__}") from None
    try:
        from minigrid.minigrid_env import MiniGridEnv

        is_minigrid = isinstance(env.unwrapped, MiniGridEnv)
        if is_minigrid != config.minigrid:
            why = (
                f"{config.id!r} is a MiniGrid environment: set minigrid = true"
                if is_minigrid
                else f"minigrid = true needs a MiniGrid environment, got {config.id!r}"
            )
            raise c.fail(f"{field}.minigrid", why)
        if config.minigrid:
            try:
                env = load_env_creator(MINIGRID_WRAPPER)(env, seed=config.layout_seed)
            except ValueError as exc:
                raise c.fail(f"{field}.layout_seed", str(exc).replace("pass seed= to", "set layout_seed in")
                             ) from None
        if config.shift is not None:
            try:
                env = load_env_creator(DYNAMICS_SHIFT)(env, **dict(config.shift))
            except (TypeError, ValueError) as exc:
                text = str(exc).strip().splitlines()
                raise c.fail(f"{field}.shift", text[0] if text else type(exc).__name__) from None
        obs, act = env.observation_space, env.action_space
        if not isinstance(obs, spaces.Discrete) or not isinstance(act, spaces.Discrete):
            raise c.fail(f"{field}.id", f"{config.id!r} is not tabular: its spaces are {obs} and {act}, "
                         "not Discrete")
        return int(obs.n), int(act.n)
    finally:
        env.close()


# -- writing -------------------------------------------------------------------------------
def scenario_to_dict(scenario: Scenario) -> dict[str, Any]:
    """``scenario`` as the JSON-able content of its file (:func:`scenario_from_dict` reads
    it back to an equal scenario). Fields at ``None`` are left out."""
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    out: dict[str, Any] = {"format": FORMAT_VERSION}
    for f in dataclass_fields(Scenario):
        value = getattr(scenario, f.name)
        if value is None:
            continue
        if f.name in ("source", "target"):
            env: dict[str, Any] = {"id": value.id}
            if value.kwargs:
                env["kwargs"] = _plain(dict(value.kwargs), f"{f.name}.kwargs")
            if value.minigrid:
                env["minigrid"] = True
            if value.layout_seed is not None:
                env["layout_seed"] = value.layout_seed
            if value.shift is not None:
                env["shift"] = _plain(dict(value.shift), f"{f.name}.shift")
            value = env
        elif f.name == "directions":
            preset = next((k for k, v in DIRECTION_PRESETS.items() if tuple(map(tuple, v)) == value), None)
            value = preset if preset is not None else [list(p) for p in value]
        else:
            value = _plain(value, f.name)
        out[f.name] = value
    return out


def _plain(value: Any, field: str) -> Any:
    """``value`` as TOML can hold it: tuples as lists, mappings as dicts; ``None`` refused."""
    import numpy as np

    if isinstance(value, np.generic):
        value = value.item()
    if value is None:
        raise ValueError(f"{field}: None cannot be written to a scenario file (TOML has no null): "
                         "leave it out")
    if isinstance(value, bool | int | float | str):
        return value
    if isinstance(value, list | tuple | np.ndarray):
        return [_plain(v, f"{field}[{i}]") for i, v in enumerate(list(value))]
    if isinstance(value, Mapping):
        return {str(k): _plain(v, f"{field}.{k}") for k, v in value.items()}
    raise TypeError(f"{field}: a {type(value).__name__} cannot be written to a scenario file")


def _key(k: str) -> str:
    return k if _BARE_KEY.fullmatch(k) else _string(k)


def _string(s: str) -> str:
    # A TOML basic string: JSON's escapes are TOML's, plus DEL, which TOML wants escaped.
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007f")


def _value(v: Any, indent: str = "") -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, list):
        items = [_value(x, indent + "  ") for x in v]
        flat = "[" + ", ".join(items) + "]"
        if len(flat) <= 88 - len(indent) or not any(isinstance(x, list) for x in v):
            return flat
        return "[\n" + "".join(f"{indent}  {item},\n" for item in items) + indent + "]"
    if isinstance(v, dict):  # a table inside an array or an inline value
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


#: Comments written above the keys that a user most often changes.
_OPTIONAL_HINTS = {
    "target_start": "target_start = 0        # start state of M' (default: the target's own start)",
    "budget": "budget = 0.0            # budget on the target's cost; 0 with forbidden cells",
    "target_mix": "target_mix = 0.5        # M' dynamics: (1 - w) P_M + w P_target",
    "grid": "grid = [4, 4]           # (rows, cols) for the policy panels",
    "methods": 'methods = ["centroid-opt", "mimic", "bc", "best-case", "oracle"]   # default: all',
    "expert_dataset": 'expert_dataset = "demos.npz"   # a recorded expert (or "minari:ID")',
}


def scenario_to_toml(scenario: Scenario) -> str:
    """``scenario`` as the text of a scenario file; :func:`scenario_from_toml` reads it back
    to an equal scenario. Optional fields left at ``None`` appear as commented examples."""
    data = scenario_to_dict(scenario)
    lines = [
        "# A centroid-gym transfer scenario (format 1). Run it with",
        f"#   centroid-gym bench transfer --scenario-file {scenario.name}.toml --out results/",
        "# Every field is documented on the page 'Your own transfer benchmark'.",
    ]
    tables = {k: data.pop(k) for k in ("source", "target")}
    for key in FIELDS:
        if key in data:
            lines.append(f"{_key(key)} = {_value(data[key])}")
        elif key in _OPTIONAL_HINTS:
            lines.append("# " + _OPTIONAL_HINTS[key])
    for name, env in tables.items():
        lines += ["", f"[{name}]"]
        subtables = {k: env.pop(k) for k in ("kwargs", "shift") if k in env}
        lines += [f"{_key(k)} = {_value(v)}" for k, v in env.items()]
        for sub, table in subtables.items():
            if table:
                lines += ["", f"[{name}.{sub}]"]
                lines += [f"{_key(k)} = {_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def dump_scenario(scenario: Scenario, path: str | os.PathLike[str]) -> None:
    """Write ``scenario`` as a scenario file at ``path`` (atomically)."""
    text = scenario_to_toml(scenario)
    with atomic_open(path, "w") as fh:
        fh.write(text)

