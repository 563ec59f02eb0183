"""YAML presets: they load into the intended layers, and bad keys or values fail with messages naming the key."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from illuminv_torch.angle import AngleSearch
from illuminv_torch.config import (
    PRESETS,
    ConfigError,
    available_presets,
    layer_kwargs,
    load_config,
    setup_entries,
    training_options,
)
from illuminv_torch.fusion import FusionSettings
from illuminv_torch.layer import IlluminationInvariant, layer_from_config
from illuminv_torch.wiener import WienerSettings
from illuminv_torch.wiener.cutoff import resolution_aware_lambda

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def test_paper_preset_is_the_papers_layer():
    layer = layer_from_config(CONFIGS / "paper.yaml")
    x = torch.rand(2, 3, 24, 32)
    # lambda in pixels, eq. 14 (standardised terms), the paper's plain entropy search (no sRGB angle prior)
    reference = IlluminationInvariant(
        wiener=WienerSettings(lam=0.5), search=AngleSearch(prior=None), fusion=FusionSettings(normalize=True)
    )
    assert layer.value("lam") == 0.5 and layer.value("gamma") == 2.0 and layer.fixed_angle is None
    assert layer.angle.search.prior is None
    assert not layer.fusion.settings.trust and layer.fusion.settings.normalize is True
    torch.testing.assert_close(layer(x), reference(x))
    assert not torch.allclose(layer(x), IlluminationInvariant()(x), atol=1e-2)  # not the default layer


def test_resolution_aware_preset_uses_the_lambda_rule():
    layer = layer_from_config(CONFIGS / "resolution_aware.yaml")
    assert layer.value("lam") == pytest.approx(resolution_aware_lambda(112, 320, 0.5, 2.0))
    assert layer.value("lam") == pytest.approx(0.5 * (320 / 112) ** 2)


def test_lambda_rule_follows_gamma():
    kwargs = layer_kwargs({"lam": {"rule": "resolution_aware", "width": 640}, "gamma": 1.0})
    assert kwargs["wiener"].lam == pytest.approx(0.5 * 320 / 640)


def test_robot_tracking_preset_asks_for_stream_tracking():
    kwargs = layer_kwargs(load_config(CONFIGS / "robot_tracking.yaml")["layer"])
    assert kwargs["tracking"] == "streams" and kwargs["search"].window == 5.0 and kwargs["fixed_angle"] is None


def test_train_preset_is_valid_and_learnable():
    config = load_config(CONFIGS / "train.yaml")
    options = training_options(config)
    setups = setup_entries(config)
    layer = layer_from_config(CONFIGS / "train.yaml")
    assert set(layer.learnable) == {"lam", "gamma", "mask_sigma", "fusion_weights"}
    assert {n for n, _ in layer.named_parameters()} == {
        "reflectance.raw_lam",
        "reflectance.raw_gamma",
        "fusion.raw_mask_sigma",
        "fusion.raw_fusion_weights",
    }
    assert options["train_frames"] == [0, 100] and options["eval_frames"] == [100, 200]
    by_name = {s["name"]: s for s in setups}
    assert by_name["cnn_paper"]["layer"]["wiener"].lam == 0.5 and "learnable" not in by_name["cnn_paper"]["layer"]
    assert by_name["cnn_learnable"]["layer"]["learnable"] == ["lam", "gamma", "mask_sigma", "fusion_weights"]
    assert by_name["effnet_rgb_offshelf"]["train"] is False


def test_a_preset_sets_the_scale_free_cutoff():
    layer = layer_from_config({"layer": {"cutoff": 4.0}})
    assert layer.value("cutoff") == pytest.approx(4.0) and layer.value("lam") is None
    with pytest.raises(ConfigError, match="layer.cutoff must be > 0, got 0"):
        layer_from_config({"layer": {"cutoff": 0}})


def test_bare_layer_mapping_and_fixed_angle():
    layer = layer_from_config({"lam": 1.5, "fixed_angle": 30.0, "learnable": ["lam"]})
    assert float(layer.value("lam").detach()) == pytest.approx(1.5) and layer.fixed_angle == 30.0


def test_flat_angle_keys_build_the_search_and_histogram_settings():
    from illuminv_torch.angle import DEFAULT_PRIOR, Histogram

    kwargs = layer_kwargs({"window": 5.0, "soft_angle": True, "prior": None, "estimator": "finlayson"})
    assert kwargs == {
        "search": AngleSearch(window=5.0, soft=True, prior=None),
        "histogram": Histogram(estimator="finlayson"),
    }
    layer = layer_from_config("robot_tracking")
    assert layer.angle.search == AngleSearch(window=5.0, prior=DEFAULT_PRIOR) and layer.angle.histogram == Histogram()
    assert layer.tracker is not None and layer.tracker.search.window == 5.0
    assert "search" not in layer_kwargs({"lam": 0.5}) and "histogram" not in layer_kwargs({"lam": 0.5})  # defaults


@pytest.mark.parametrize(
    ("layer", "message"),
    [
        ({"lamda": 0.5}, "unknown key 'lamda' in layer (did you mean 'lam'?)"),
        ({"lam": -1}, "layer.lam must be > 0, got -1"),
        ({"gamma": "two"}, "layer.gamma must be a finite number, got 'two'"),
        ({"eps": 2.0}, "layer.eps must be <= 1, got 2.0"),
        ({"window": 120}, "layer.window must be <= 90, got 120"),
        ({"tracking": "stream"}, "layer.tracking must be one of 'off', 'streams', 'sequence', got 'stream'"),
        ({"fusion_weights": [1.0, -1.0]}, "layer.fusion_weights must be two numbers >= 0"),
        ({"fusion_weights": [1.0]}, "layer.fusion_weights must be a list of two numbers"),
        ({"learnable": ["lam", "sigma"]}, "unknown key 'sigma' in layer.learnable"),
        ({"fixed_angle": float("nan")}, "layer.fixed_angle must be a finite number of degrees or null"),
        ({"normalize": "yes"}, "layer.normalize must be true or false, got 'yes'"),
        ({"lam": {"rule": "resolution_aware"}}, "layer.lam.width is required for a lambda rule"),
        ({"lam": {"rule": "halve", "width": 3}}, "layer.lam.rule must be one of 'resolution_aware'"),
        ({"lam": {"rule": "resolution_aware", "width": 0}}, "layer.lam.width must be > 0, got 0"),
    ],
)
def test_bad_layer_values_name_the_key(layer, message):
    with pytest.raises(ConfigError) as error:
        layer_from_config({"layer": layer})
    assert message in str(error.value)


@pytest.mark.parametrize(
    ("config", "message"),
    [
        (
            {"layer": {}, "trainng": {}},
            "unknown key 'trainng' in the config (top level) (did you mean 'training'?)",
        ),
        ({"training": {"stpes": 3}}, "unknown key 'stpes' in training (did you mean 'steps'?)"),
        ({"training": {"lr": 0}}, "training.lr must be > 0, got 0"),
        ({"training": {"steps": 2.5}}, "training.steps must be an integer, got 2.5"),
        ({"training": {"size": [96]}}, "training.size must be a list of two integers"),
        (
            {"training": {"eval_frames": [200, 100]}},
            "training.eval_frames must be [start, stop] with start < stop",
        ),
        ({"training": {"places_per_batch": {"tilde": 0}}}, "training.places_per_batch.tilde must be > 0, got 0"),
        ({"training": {"data": "imagenet"}}, "training.data must be one of 'real', 'synthetic'"),
        ({"training": {"train_traverses": ["day_left"]}}, "training.train_traverses needs at least two different"),
        ({"training": {"train_traverses": ["day_left", "dusk"]}}, "must name Gardens Point traverses"),
    ],
)
def test_bad_training_values_name_the_key(config, message):
    with pytest.raises(ConfigError) as error:
        training_options(load_config(config))
    assert message in str(error.value)


@pytest.mark.parametrize(
    ("setups", "message"),
    [
        (
            [{"name": "a", "backbone": "resnet"}],
            "setups[0].backbone must be one of 'small_cnn', 'efficientnet_lite0', 'zncc'",
        ),
        ([{"name": "a"}, {"name": "a"}], "setups[1].name 'a' is used twice"),
        ([{"name": "a", "frontend": "rgb"}], "setups[0].frontend 'rgb' needs backbone 'efficientnet_lite0'"),
        ([{"name": "a", "backbone": "zncc", "train": True}], "setups[0].train must be false for backbone 'zncc'"),
        ([{"name": "a", "frontend": "grey", "layer": {}}], "setups[0].layer is only used with frontend 'layer'"),
        ([{"name": "a", "layer": {"gama": 2}}], "unknown key 'gama' in setups[0].layer (did you mean 'gamma'?)"),
        ([{"name": "a", "optimizer": "sgd"}], "unknown key 'optimizer' in setups[0]"),
        ([], "setups must be a non-empty list"),
    ],
)
def test_bad_setups_name_the_key(setups, message):
    with pytest.raises(ConfigError) as error:
        setup_entries(load_config({"layer": {}, "setups": setups}))
    assert message in str(error.value)


def test_setup_layer_file_is_resolved_next_to_the_config(tmp_path):
    (tmp_path / "mine.yaml").write_text("layer:\n  lam: 3.0\n")
    (tmp_path / "train.yaml").write_text("setups:\n  - {name: a, layer: mine.yaml}\n")
    (entry,) = setup_entries(load_config(tmp_path / "train.yaml"))
    assert entry["layer"] == {"wiener": WienerSettings(lam=3.0)}


def test_file_errors(tmp_path):
    with pytest.raises(ConfigError, match="config file not found"):
        load_config(tmp_path / "missing.yaml")
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="must hold a mapping, got list"):
        load_config(tmp_path / "list.yaml")
    (tmp_path / "bad.yaml").write_text("layer: {lam: [\n")
    with pytest.raises(ConfigError, match="is not valid YAML"):
        load_config(tmp_path / "bad.yaml")


@pytest.mark.parametrize(
    "data,message",
    [
        ({"training": 5}, "section 'training' must be a mapping, got int"),
        ({"training": [1, 2]}, "section 'training' must be a mapping, got list"),
    ],
)
def test_sections_of_the_wrong_type_are_rejected(data, message):
    with pytest.raises(ConfigError, match=message):
        load_config(data)


# ---------------------------------------------------------------- presets by name, from any folder


def test_presets_load_by_name_from_any_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no configs/ folder here
    assert available_presets() == ["paper", "resolution_aware", "robot_tracking", "train"]
    robot = IlluminationInvariant.from_config("robot_tracking")
    assert robot.tracker is not None and robot.tracker.search.window == 5.0  # the preset's +-5 degree window
    by_path = layer_from_config(CONFIGS / "robot_tracking.yaml")
    assert repr(robot) == repr(by_path)
    # the shipped preset is the same text as the repository's configs/ file
    for name in available_presets():
        assert (PRESETS / f"{name}.yaml").read_text() == (CONFIGS / f"{name}.yaml").read_text()


def test_a_file_wins_over_a_preset_of_the_same_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "paper").write_text("layer:\n  lam: 3.0\n")
    assert layer_from_config("paper").value("lam") == 3.0


def test_a_missing_config_lists_the_presets(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(
        ConfigError,
        match=r"^config file not found: paper.yaml. Did you mean the preset 'paper'\? Presets ship inside the "
        r"package \(.*configs\) and are loaded by name from any folder: paper, resolution_aware, "
        r"robot_tracking, train \(e.g. --config paper\)$",
    ):
        load_config("paper.yaml")
    with pytest.raises(ConfigError, match=r"^config file not found: nope. Presets ship inside the package"):
        load_config("nope")


# ---------------------------------------------------------------- error cases, one class per function


class TestLayerFromConfig:
    def test_error_messages(self) -> None:
        with pytest.raises(ConfigError, match=r"learnable must be true, false or a list of names from"):
            layer_from_config({"layer": {"learnable": 3}})
        with pytest.raises(ConfigError, match=r"layer must be a mapping of layer settings, got 5"):
            layer_from_config({"layer": 5})
        with pytest.raises(
            ConfigError,
            match=r"unknown key 'lamda' in layer \(did you mean 'lam'\?\); allowed keys: chromaticity, cutoff, eps, ",
        ):
            layer_from_config({"layer": {"lamda": 0.5}})


class TestTrainingOptions:
    def test_error_messages(self) -> None:
        with pytest.raises(
            ConfigError,
            match=r"training.train_traverses must name Gardens Point traverses \(day_left, day_right, night_right\), "
            r"got 'dusk'",
        ):
            training_options(load_config({"training": {"train_traverses": ["day_left", "dusk"]}}))
        with pytest.raises(
            ConfigError,
            match=r"training.train_traverses needs at least two different traverses \(positives of each place\), "
            r"got \['day_left', 'day_left'\]",
        ):
            training_options(load_config({"training": {"train_traverses": ["day_left", "day_left"]}}))
        with pytest.raises(
            ConfigError, match="training.places_per_batch must map each data source to a number of places, got 3"
        ):
            training_options(load_config({"training": {"places_per_batch": 3}}))
        # load_config rejects it first; training_options (given an unchecked mapping) words it the same way
        with pytest.raises(ConfigError, match="section 'training' must be a mapping, got int"):
            training_options({"training": 5})
        with pytest.raises(ConfigError, match="section 'training' must be a mapping, got int"):
            training_options({"training": 0})  # falsy, but not "absent"
