"""YAML presets for the layer and the training recipe, validated with errors that name the offending key.

A configuration is a mapping (a YAML file, or a ``dict``) with up to three sections:

* ``layer`` — the keyword arguments of :class:`~illuminv_torch.layer.IlluminationInvariant`, flat: the angle
  keys ``window``, ``soft_angle`` and ``prior`` become its :class:`~illuminv_torch.angle.AngleSearch` (``window``,
  ``soft``, ``prior``) and ``estimator`` its :class:`~illuminv_torch.angle.Histogram`. ``lam`` may be
  a number or a rule, ``{rule: resolution_aware, width: W}`` (optional ``reference_width``,
  ``reference_lambda``), resolved by :func:`~illuminv_torch.wiener.cutoff.resolution_aware_lambda`.
* ``training`` — the recipe of :mod:`illuminv_torch.training.train` (see :data:`TRAINING_DEFAULTS`).
* ``setups`` — the list of compared models (see :func:`setup_entries`).

Presets ship inside the package and are loaded by name from any folder (:func:`available_presets`):
``paper``, ``resolution_aware``, ``robot_tracking`` and ``train``, e.g.
``IlluminationInvariant.from_config("robot_tracking")`` or ``illuminv transform --config robot_tracking``. A path
to a YAML file works as well. The YAML files themselves are the repository's top-level ``configs/*.yaml``;
``illuminv_torch/configs/`` holds symbolic links to them, which a wheel build replaces by the files' contents,
so an installed package carries the presets and the repository keeps one copy of each.
:func:`layer_kwargs` turns a loaded ``layer`` section into the layer's keyword arguments
(:meth:`~illuminv_torch.layer.IlluminationInvariant.from_config` builds the layer from them); the command line
reports a :class:`ConfigError` as a usage error.

Example:
    >>> layer_kwargs({"lam": 0.5, "fixed_angle": 40.0})["wiener"].lam
    0.5
"""

from __future__ import annotations

import copy
import difflib
import importlib.resources
import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from ._learnable import LEARNABLE
from .angle.prior import DEFAULT_PRIOR, AnglePrior
from .angle.settings import AngleSearch, Histogram
from .fusion.settings import FusionSettings
from .wiener.settings import WienerSettings

__all__ = [
    "PRESETS",
    "SECTIONS",
    "SETTINGS_KEYS",
    "TRAINING_DEFAULTS",
    "ConfigError",
    "available_presets",
    "layer_kwargs",
    "load_config",
    "nest_settings",
    "setup_entries",
    "training_options",
]

SECTIONS: tuple[str, ...] = ("layer", "training", "setups")
"""The top-level keys of a configuration."""


class ConfigError(ValueError):
    """A configuration that cannot be used: unknown key, wrong type or value out of range."""


def _unknown(key: str, allowed: Mapping[str, object] | tuple[str, ...], where: str) -> ConfigError:
    close = difflib.get_close_matches(key, list(allowed), n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return ConfigError(f"unknown key {key!r} in {where}{hint}; allowed keys: {', '.join(sorted(allowed))}")


def _not_a_mapping(section: str, value: object) -> ConfigError:
    """The error for a top-level section (``training``) that is not a mapping: one wording for every check."""
    return ConfigError(f"section {section!r} must be a mapping, got {type(value).__name__}")


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _number(lo: float | None = None, hi: float | None = None, lo_open: bool = True, integer: bool = False):
    def check(key: str, value: object) -> object:
        if integer and not (isinstance(value, int) and not isinstance(value, bool)):
            raise ConfigError(f"{key} must be an integer, got {value!r}")
        if not _is_number(value):
            raise ConfigError(f"{key} must be a finite number, got {value!r}")
        if lo is not None and (value <= lo if lo_open else value < lo):
            raise ConfigError(f"{key} must be {'>' if lo_open else '>='} {lo}, got {value!r}")
        if hi is not None and value > hi:
            raise ConfigError(f"{key} must be <= {hi}, got {value!r}")
        return int(value) if integer else float(value)

    return check


def _choice(*options: str):
    def check(key: str, value: object) -> object:
        if value not in options:
            raise ConfigError(f"{key} must be one of {', '.join(map(repr, options))}, got {value!r}")
        return value

    return check


def _boolean(key: str, value: object) -> bool:
    if not isinstance(value, bool):
        raise ConfigError(f"{key} must be true or false, got {value!r}")
    return value


def _optional(check):
    """``check``, or ``None`` kept as it is (the setting's own default)."""

    def optional(key: str, value: object) -> object:
        return None if value is None else check(key, value)

    return optional


def _angle(key: str, value: object) -> float | None:
    if value is None:
        return None
    if not _is_number(value):
        raise ConfigError(f"{key} must be a finite number of degrees or null (search it), got {value!r}")
    return float(value)


_PRIOR_KEYS = ("angle", "strength")


def _prior(key: str, value: object) -> AnglePrior | None:
    """``null`` (no prior), ``srgb`` (:data:`~illuminv_torch.angle.DEFAULT_PRIOR`) or ``{angle:, strength:}``
    (either key may be left out: the default's value)."""
    if value is None:
        return None
    if value == "srgb":
        return DEFAULT_PRIOR
    if not isinstance(value, Mapping):
        raise ConfigError(f"{key} must be null, 'srgb' or a mapping with angle and strength, got {value!r}")
    for name in value:
        if name not in _PRIOR_KEYS:
            raise _unknown(str(name), _PRIOR_KEYS, key)
    angle = _number()(f"{key}.angle", value.get("angle", DEFAULT_PRIOR.angle))
    strength = _number(0, lo_open=False)(f"{key}.strength", value.get("strength", DEFAULT_PRIOR.strength))
    return AnglePrior(float(angle), float(strength))  # type: ignore[arg-type]


def _fusion_weights(key: str, value: object) -> tuple[float, float]:
    if not (isinstance(value, (list, tuple)) and len(value) == 2 and all(_is_number(v) for v in value)):
        raise ConfigError(f"{key} must be a list of two numbers, got {value!r}")
    if min(value) < 0:
        raise ConfigError(f"{key} must be two numbers >= 0, got {value!r}")
    return float(value[0]), float(value[1])


def _learnable(key: str, value: object) -> bool | list[str]:
    if isinstance(value, bool):
        return value
    if not (isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value)):
        raise ConfigError(f"{key} must be true, false or a list of names from {sorted(LEARNABLE)}, got {value!r}")
    for name in value:
        if name not in LEARNABLE:
            raise _unknown(name, tuple(LEARNABLE), key)
    return list(value)


_LAM_RULE_KEYS: dict[str, Callable[[str, object], object]] = {
    "rule": _choice("resolution_aware"),
    "width": _number(0, integer=True),
    "reference_width": _number(0, integer=True),
    "reference_lambda": _number(0),
}


def _lam(key: str, value: object) -> float | dict[str, int | float]:
    """A number, or the checked arguments of a rule (resolved by :func:`layer_kwargs`, which knows gamma)."""
    if not isinstance(value, Mapping):
        return _number(0)(key, value)
    for name in value:
        if name not in _LAM_RULE_KEYS:
            raise _unknown(str(name), _LAM_RULE_KEYS, key)
    for name in ("rule", "width"):
        if name not in value:
            raise ConfigError(f"{key}.{name} is required for a lambda rule")
    _LAM_RULE_KEYS["rule"](f"{key}.rule", value["rule"])
    return {name: _LAM_RULE_KEYS[name](f"{key}.{name}", v) for name, v in value.items() if name != "rule"}


#: Every key of the ``layer`` section and how it is checked (the constraints of ``IlluminationInvariant``,
#: plus ``eps < 1`` and ``window <= 90`` degrees).
LAYER_KEYS: dict[str, Callable[[str, object], object]] = {
    "lam": _lam,
    "cutoff": _number(0),
    "gamma": _number(0),
    "eps": _number(0, 1),
    "linearize": _boolean,
    "solver": _choice("auto", "tridiagonal", "spectral"),
    "chromaticity": _choice("band_ratio", "geometric_mean"),
    "fixed_angle": _angle,
    "tracking": _choice("off", "streams", "sequence"),
    "window": _number(0, 90),
    "soft_angle": _boolean,
    "estimator": _choice("fixed", "finlayson"),
    "prior": _prior,
    "mask_sigma": _number(0),
    "fusion_weights": _fusion_weights,
    "normalize": _boolean,
    "shadow_compensation": _optional(_number(0, 1, lo_open=False)),
    "output": _choice("fused", "nu", "shadow_free", "all"),
    "learnable": _learnable,
}

#: The ``training`` section: every key with its default (see :mod:`illuminv_torch.training.train`).
TRAINING_DEFAULTS: dict[str, Any] = {
    "data": "real",
    "data_root": "../shared/data",
    "size": [96, 160],
    "pad": 8,
    "train_frames": [0, 100],
    "train_traverses": ["day_left", "day_right"],
    "eval_frames": [100, 200],
    "eval_reference": "day_right",
    "eval_query": "night_right",
    "eval_pairs": None,
    "tilde_cameras": ["chamonix", "courbevoie", "frankfurt"],
    "tilde_tiles": [2, 2],
    "tilde_train_frames": "all",
    "eval_nordland": False,
    "nordland_half": "second",
    "nordland_step": 2,
    "eval_tilde": False,
    "synthetic_places": 24,
    "synthetic_images_per_place": 4,
    "angle": "camera",
    "angle_frames": 16,
    "steps": 300,
    "places_per_batch": {"gardens_point": 12, "tilde": 4},
    "images_per_place": 2,
    "negative_ignore": 2,
    "grey_prob": 0.0,
    "lr": 1e-3,
    "layer_lr": 1e-2,
    "backbone_lr": 0.0,
    "weight_decay": 1e-4,
    "embedding_dim": 128,
    "loss_alpha": 2.0,
    "loss_beta": 50.0,
    "loss_lambda": 0.5,
    "loss_margin": 0.1,
    "seed": 0,
    "threads": 0,
    "tolerance": 2,
    "log_every": 25,
    "output": "runs/train_results.json",
}


def _pair(lo: int, integer: bool = True, ordered: bool = False):
    def check(key: str, value: object) -> list[int]:
        if not (isinstance(value, (list, tuple)) and len(value) == 2):
            raise ConfigError(f"{key} must be a list of two integers, got {value!r}")
        out = [_number(lo, lo_open=False, integer=integer)(f"{key}[{i}]", v) for i, v in enumerate(value)]
        if ordered and not out[0] < out[1]:
            raise ConfigError(f"{key} must be [start, stop] with start < stop, got {value!r}")
        return out

    return check


def _names(key: str, value: object) -> list[str]:
    if not (isinstance(value, (list, tuple)) and value and all(isinstance(v, str) for v in value)):
        raise ConfigError(f"{key} must be a non-empty list of names, got {value!r}")
    return list(value)


def _traverses(key: str, value: object) -> list[str]:
    names = _names(key, value)
    for name in names:
        if name not in ("day_left", "day_right", "night_right"):
            raise ConfigError(
                f"{key} must name Gardens Point traverses (day_left, day_right, night_right), got {name!r}"
            )
    if len(set(names)) < 2:
        raise ConfigError(f"{key} needs at least two different traverses (positives of each place), got {value!r}")
    return names


def _eval_pairs(key: str, value: object) -> list[list[str]] | None:
    """``null`` or a non-empty list of ``[reference, query]`` pairs of different Gardens Point traverses."""
    if value is None:
        return None
    if not (isinstance(value, (list, tuple)) and value):
        raise ConfigError(f"{key} must be null or a non-empty list of [reference, query] pairs, got {value!r}")
    out = []
    for i, pair in enumerate(value):
        if not (isinstance(pair, (list, tuple)) and len(pair) == 2):
            raise ConfigError(f"{key}[{i}] must be a [reference, query] pair of traverses, got {pair!r}")
        out.append(_traverses(f"{key}[{i}]", pair))
    return out


def _places(key: str, value: object) -> dict[str, int]:
    if not (isinstance(value, Mapping) and value):
        raise ConfigError(f"{key} must map each data source to a number of places, got {value!r}")
    return {str(k): _number(0, integer=True)(f"{key}.{k}", v) for k, v in value.items()}


def _string(key: str, value: object) -> str:
    if not isinstance(value, str) or not value:
        raise ConfigError(f"{key} must be a non-empty string, got {value!r}")
    return value


TRAINING_KEYS: dict[str, Callable[[str, object], object]] = {
    "data": _choice("real", "synthetic"),
    "data_root": _string,
    "size": _pair(8),
    "pad": _number(0, 64, lo_open=False, integer=True),
    "train_frames": _pair(0, ordered=True),
    "train_traverses": _traverses,
    "eval_frames": _pair(0, ordered=True),
    "eval_reference": _choice("day_left", "day_right", "night_right"),
    "eval_query": _choice("day_left", "day_right", "night_right"),
    "eval_pairs": _eval_pairs,
    "tilde_cameras": _names,
    "tilde_tiles": _pair(1),
    "tilde_train_frames": _choice("all", "odd", "even"),
    "eval_nordland": _boolean,
    "nordland_half": _choice("first", "second"),
    "nordland_step": _number(0, integer=True),
    "eval_tilde": _boolean,
    "synthetic_places": _number(3, integer=True, lo_open=False),
    "synthetic_images_per_place": _number(2, integer=True, lo_open=False),
    "angle": _choice("camera", "layer"),
    "angle_frames": _number(0, integer=True),
    "steps": _number(0, integer=True, lo_open=False),
    "places_per_batch": _places,
    "images_per_place": _number(2, integer=True, lo_open=False),
    "negative_ignore": _number(0, integer=True, lo_open=False),
    "grey_prob": _number(0, 1, lo_open=False),
    "lr": _number(0, 1),
    "layer_lr": _number(0, 1, lo_open=False),
    "backbone_lr": _number(0, 1, lo_open=False),
    "weight_decay": _number(0, 1, lo_open=False),
    "embedding_dim": _number(0, integer=True),
    "loss_alpha": _number(0),
    "loss_beta": _number(0),
    "loss_lambda": _number(-1, 1, lo_open=False),
    "loss_margin": _number(0, 2, lo_open=False),
    "seed": _number(0, integer=True, lo_open=False),
    "threads": _number(0, integer=True, lo_open=False),
    "tolerance": _number(0, integer=True, lo_open=False),
    "log_every": _number(0, integer=True),
    "output": _string,
}

SETUP_KEYS: tuple[str, ...] = ("name", "backbone", "frontend", "layer", "train", "steps")
BACKBONES: tuple[str, ...] = ("small_cnn", "efficientnet_lite0", "zncc")
#: The setup front ends: the names of :data:`illuminv_torch.frontend.FRONTENDS` (kept here without importing
#: torch, for the command line's help; a test checks that the two agree).
FRONTENDS: tuple[str, ...] = (
    "rgb", "grey", "clahe", "clahe_kornia", "ciconv_w", "paper", "default", "learnable", "layer",
)  # fmt: skip


PRESETS = importlib.resources.files(__package__) / "configs"
"""The folder of the shipped presets (``<name>.yaml``), inside the installed package."""


def available_presets() -> list[str]:
    """The names of the presets shipped with the package, sorted (``["paper", "resolution_aware", ...]``)."""
    return sorted(p.name[: -len(".yaml")] for p in PRESETS.iterdir() if p.name.endswith(".yaml"))


def _config_path(source: str | Path) -> Path:
    """The file behind ``source``: an existing path, else a preset name (no folder, no suffix)."""
    path = Path(source)
    if path.is_file():
        return path
    names = available_presets()
    if str(source) in names:
        return Path(str(PRESETS / f"{source}.yaml"))
    hint = f"Did you mean the preset {path.stem!r}? " if path.stem in names and str(path) != path.stem else ""
    raise ConfigError(
        f"config file not found: {path}. {hint}Presets ship inside the package ({PRESETS}) and are "
        f"loaded by name from any folder: {', '.join(names)} (e.g. --config {names[0]})"
    )


def load_config(source: str | Path | Mapping[str, Any]) -> dict[str, Any]:
    """Read a configuration (preset name, YAML file or mapping) and check its top-level keys.

    Args:
        source: a preset name (:func:`available_presets`, e.g. ``"robot_tracking"``), a YAML file path, or an
            already parsed mapping. An existing file wins over a preset of the same name. A mapping without any
            of the :data:`SECTIONS` keys is taken as a bare ``layer`` section.

    Returns:
        A deep copy with the sections present; ``"_base"`` holds the folder that relative paths inside it
        (a setup's ``layer: other.yaml``) are resolved against (the file's folder, or the working directory).

    Raises:
        ConfigError: a missing file that is no preset name (the message lists the presets), an unparsable
            file, a non-mapping document, an unknown top-level key, or a
            ``training`` section that is not a mapping (``layer`` and ``setups`` are checked where they are used).
    """
    if isinstance(source, Mapping):
        data, base = copy.deepcopy(dict(source)), Path.cwd()
    else:
        import yaml  # only here: the core (the layer, a mapping config) imports without PyYAML

        path = _config_path(source)
        try:
            data = yaml.safe_load(path.read_text())
        except yaml.YAMLError as error:
            raise ConfigError(f"config file {path} is not valid YAML: {error}") from None
        base = path.resolve().parent
        if data is None:
            data = {}
        if not isinstance(data, Mapping):
            raise ConfigError(f"config file {path} must hold a mapping, got {type(data).__name__}")
        data = dict(data)
    data.pop("_base", None)
    if data and not any(key in SECTIONS for key in data):
        data = {"layer": data}
    for key in data:
        if key not in SECTIONS:
            raise _unknown(str(key), SECTIONS, "the config (top level)")
    if data.get("training") is not None and not isinstance(data["training"], Mapping):
        raise _not_a_mapping("training", data["training"])
    data["_base"] = base
    return data


def layer_kwargs(section: Mapping[str, Any] | None, where: str = "layer") -> dict[str, Any]:
    """Validate a ``layer`` section into :class:`~illuminv_torch.layer.IlluminationInvariant` keyword arguments.

    Args:
        section: the mapping of layer keys (``None`` or empty: the layer's defaults, the paper's settings).
        where: the section's name in error messages.

    Returns:
        The keyword arguments, with a ``lam`` rule resolved to a number and the flat keys gathered into the
        settings objects: the Wiener keys (``lam``, ``cutoff``, ``gamma``, ``eps``, ``linearize``, ``solver``) into
        ``wiener`` (:class:`~illuminv_torch.wiener.WienerSettings`), the angle keys into ``search`` and
        ``histogram``, the fusion keys into ``fusion`` (see the module docstring).

    Raises:
        ConfigError: a key is unknown, or a value has the wrong type or is out of range; the message names
            the key (``layer.lam must be > 0, got -1``).
    """
    if section is None:
        return {}
    if not isinstance(section, Mapping):
        raise ConfigError(f"{where} must be a mapping of layer settings, got {section!r}")
    out: dict[str, Any] = {}
    for key, value in section.items():
        if key not in LAYER_KEYS:
            raise _unknown(str(key), LAYER_KEYS, where)
        out[key] = LAYER_KEYS[key](f"{where}.{key}", value)
    if isinstance(out.get("lam"), dict):
        from .wiener.cutoff import resolution_aware_lambda

        out["lam"] = resolution_aware_lambda(**out["lam"], gamma=out.get("gamma", 2.0))
    return nest_settings(out)


#: The layer's settings objects (its parameter, the class) and the flat keys (YAML, representation specs) that
#: fill their fields (flat key: field name).
SETTINGS_KEYS: dict[str, tuple[type, dict[str, str]]] = {
    "wiener": (
        WienerSettings,
        {key: key for key in ("lam", "cutoff", "gamma", "eps", "linearize", "solver")},
    ),
    "search": (AngleSearch, {"window": "window", "soft_angle": "soft", "prior": "prior"}),
    "histogram": (Histogram, {"estimator": "estimator"}),
    "fusion": (
        FusionSettings,
        {
            "mask_sigma": "mask_sigma",
            "fusion_weights": "weights",
            "normalize": "normalize",
            "shadow_compensation": "shadow_compensation",
        },
    ),
}


def nest_settings(kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """Layer keyword arguments with the flat keys of :data:`SETTINGS_KEYS` gathered into the settings objects.

    Args:
        kwargs: keyword arguments of :class:`~illuminv_torch.layer.IlluminationInvariant` in which the stages'
            settings may be given flat, as YAML presets and representation specs give them.

    Returns:
        A new dict: the other keys as given, and ``wiener``, ``search``, ``histogram``, ``fusion`` built from
        the flat keys given for them (a bad value raises the settings class's ``ValueError``/``TypeError``);
        a settings object none of whose keys is given is left to the layer's default.

    Example:
        >>> nest_settings({"lam": 0.5, "mask_sigma": 0.2, "output": "nu"})["fusion"].mask_sigma
        0.2
    """
    out = dict(kwargs)
    for parameter, (settings, keys) in SETTINGS_KEYS.items():
        fields = {field: out.pop(key) for key, field in keys.items() if key in out}
        if fields:
            out[parameter] = settings(**fields)
    return out


def training_options(config: Mapping[str, Any]) -> dict[str, Any]:
    """The ``training`` section of a loaded configuration, validated and completed with the defaults.

    Args:
        config: a configuration from :func:`load_config`.

    Returns:
        Every key of :data:`TRAINING_DEFAULTS`.

    Raises:
        ConfigError: unknown key or bad value (the message names ``training.<key>``).
    """
    section = config.get("training")
    if section is None:
        section = {}
    if not isinstance(section, Mapping):
        raise _not_a_mapping("training", section)
    out = copy.deepcopy(TRAINING_DEFAULTS)
    for key, value in section.items():
        if key not in TRAINING_KEYS:
            raise _unknown(str(key), TRAINING_KEYS, "training")
        out[key] = TRAINING_KEYS[key](f"training.{key}", value)
    if out["eval_tilde"] and out["tilde_train_frames"] == "all":
        raise ConfigError(
            "training.eval_tilde needs training.tilde_train_frames: odd or even (TILDE is evaluated on the "
            "other frames, which training must not see)"
        )
    return out


def setup_entries(config: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The compared setups of a loaded configuration, validated, with each layer resolved to keyword arguments.

    Each entry has ``name`` (unique), ``backbone`` (``small_cnn``, ``efficientnet_lite0`` or ``zncc``: the
    evaluation code's ZNCC of thumbnails, nothing learned), ``frontend`` (a name of :data:`FRONTENDS`, see
    :class:`~illuminv_torch.frontend.Frontend`; ``rgb`` only for ``efficientnet_lite0``), ``train`` (default
    ``true``; ``false`` evaluates the model as built, e.g. an off-the-shelf pretrained backbone) and, for ``frontend: layer``, ``layer``: a YAML path (relative
    to the configuration's folder) or an inline layer section; it defaults to the configuration's own
    ``layer`` section; ``steps`` (optional) replaces ``training.steps`` for this setup.

    Args:
        config: a configuration from :func:`load_config`.

    Returns:
        Entries with ``layer`` replaced by validated keyword arguments (``None`` for other frontends).

    Raises:
        ConfigError: no setups, an unknown key or value, a duplicated name, or an invalid combination.
    """
    setups = config.get("setups")
    if not (isinstance(setups, list) and setups):
        raise ConfigError("setups must be a non-empty list of setups")
    seen: set[str] = set()
    out = []
    for i, entry in enumerate(setups):
        where = f"setups[{i}]"
        if not isinstance(entry, Mapping):
            raise ConfigError(f"{where} must be a mapping, got {entry!r}")
        for key in entry:
            if key not in SETUP_KEYS:
                raise _unknown(str(key), SETUP_KEYS, where)
        name = _string(f"{where}.name", entry.get("name"))
        if name in seen:
            raise ConfigError(f"{where}.name {name!r} is used twice")
        seen.add(name)
        backbone = _choice(*BACKBONES)(f"{where}.backbone", entry.get("backbone", "small_cnn"))
        frontend = _choice(*FRONTENDS)(f"{where}.frontend", entry.get("frontend", "layer"))
        train = _boolean(f"{where}.train", entry.get("train", backbone != "zncc"))
        if frontend == "rgb" and backbone != "efficientnet_lite0":
            raise ConfigError(
                f"{where}.frontend 'rgb' needs backbone 'efficientnet_lite0' (the others take one channel)"
            )
        if backbone == "zncc" and train:
            raise ConfigError(f"{where}.train must be false for backbone 'zncc' (nothing to learn)")
        steps = entry.get("steps")
        if steps is not None:
            steps = _number(0, integer=True, lo_open=False)(f"{where}.steps", steps)
        layer = None
        if frontend == "layer":
            spec = entry.get("layer", config.get("layer"))
            if isinstance(spec, str):
                path = Path(spec) if Path(spec).is_absolute() else Path(config["_base"]) / spec
                layer = layer_kwargs(load_config(path).get("layer"), f"{where}.layer ({path.name})")
            else:
                layer = layer_kwargs(spec, f"{where}.layer")
        elif "layer" in entry:
            raise ConfigError(f"{where}.layer is only used with frontend 'layer', not {frontend!r}")
        out.append(
            {
                "name": name,
                "backbone": backbone,
                "frontend": frontend,
                "train": train,
                "layer": layer,
                "steps": steps,
            }
        )
    return out
