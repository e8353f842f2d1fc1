"""TMMOE and the LSTM baseline: shapes, gates, parameter counts, training, saving."""

from __future__ import annotations

import keras
import numpy as np
import pytest
from layer_testing import assert_round_trip, run_layer_test

from replication import config
from replication.errors import InputError
from replication.models import (
    HISTORY_KEYS, TASKS, ExpertMixture, StackExperts, build_lstm, build_tmmoe,
    make_trainer, tcn_dilations, tcn_receptive_field,
)

TINY = dict(num_experts=3, expert_units=8, tcn_filters=8, tower_units=8)
SHORT = 10  # steps: two TCN blocks ([2, 4]), cheap to trace


def toy_data(n: int, timesteps: int, features: int, label: str = "toy"):
    gen = config.rng("test_models", label)
    x = gen.normal(size=(n, timesteps, features)).astype("float32")
    y = {
        "intent": gen.integers(0, 3, size=n).astype("int64"),
        "lon": gen.normal(size=(n, config.HORIZON_STEPS)).astype("float32"),
        "lat": gen.normal(size=(n, config.HORIZON_STEPS)).astype("float32"),
    }
    return x, y


# --- shared layer: dilations from the input length -----------------------------

@pytest.mark.parametrize("timesteps, expected", [
    (30, [2, 4, 8, 16]),      # receptive field 61 >= 30; [2, 4, 8] gives 29 < 30
    (60, [2, 4, 8, 16]),      # 61 >= 60
    (90, [2, 4, 8, 16, 32]),  # 125 >= 90; [2 .. 16] gives 61 < 90
])
def test_dilations_cover_the_input_length(timesteps, expected):
    dilations = tcn_dilations(timesteps)
    assert dilations == expected
    # keras-tcn: 1 + 2 (k - 1) nb_stacks sum(dilations), k = 2, one stack
    assert tcn_receptive_field(dilations) == 1 + 2 * sum(expected) >= timesteps
    assert tcn_receptive_field(dilations[:-1]) < timesteps or len(dilations) == 1
    model = build_tmmoe((timesteps, 3), **TINY)
    assert model.get_layer("shared_tcn").receptive_field == tcn_receptive_field(dilations)


# --- shapes ---------------------------------------------------------------------

@pytest.mark.parametrize("duration_s", config.INPUT_LENGTHS_S)
def test_output_shapes_for_each_input_length(duration_s):
    timesteps = duration_s * config.STEP_HZ
    x, _ = toy_data(2, timesteps, 5)
    for model in (build_tmmoe((timesteps, 5)), build_lstm((timesteps, 5))):
        out = model(x)
        assert set(out) == set(TASKS)
        assert tuple(out["intent"].shape) == (2, len(config.INTENT_CLASSES))
        assert tuple(out["lon"].shape) == (2, config.HORIZON_STEPS)
        assert tuple(out["lat"].shape) == (2, config.HORIZON_STEPS)
        np.testing.assert_allclose(keras.ops.convert_to_numpy(out["intent"]).sum(axis=1), 1.0, atol=1e-6)


def test_layer_names_say_what_each_part_is():
    names = {layer.name for layer in build_tmmoe((30, 4)).layers}
    expected = {"window", "shared_tcn", "experts"} | {f"expert_{i:02d}" for i in range(12)}
    for task in TASKS:
        expected |= {f"gate_lstm_{task}", f"gate_{task}", f"mix_{task}", f"tower_{task}", f"head_{task}"}
    assert names == expected


# --- gates and mixing (eq. 3) -------------------------------------------------------

def test_gate_weights_are_positive_and_sum_to_one():
    model = build_tmmoe((SHORT, 4), **TINY)
    x, _ = toy_data(16, SHORT, 4)
    gates = model.gate_weights(x)
    assert set(gates) == set(TASKS)
    for g in gates.values():
        assert g.shape == (16, TINY["num_experts"])
        assert np.all(g > 0)
        np.testing.assert_allclose(g.sum(axis=1), 1.0, atol=1e-6)


def test_mixture_is_the_gate_weighted_sum_of_experts(tmp_path):
    gen = config.rng("test_models", "mixture")
    experts = gen.normal(size=(4, 5, 7)).astype("float32")
    gate = gen.dirichlet(np.ones(5), size=4).astype("float32")
    run_layer_test(ExpertMixture, {}, [experts, gate], expected_output_shape=(4, 7),
                   tmp_path=tmp_path, expect_trainable_weights=False)
    mixed = keras.ops.convert_to_numpy(ExpertMixture()([experts, gate]))
    # eq. 3: f^k = sum_i g^k_i f_i
    np.testing.assert_allclose(mixed, np.einsum("bn,bnd->bd", gate, experts), rtol=1e-5, atol=1e-6)


def test_mixture_rejects_mismatched_expert_count():
    with pytest.raises(ValueError, match="3 experts but the gate has 4"):
        ExpertMixture()([np.zeros((2, 3, 5), "float32"), np.zeros((2, 4), "float32")])


def test_stack_experts(tmp_path):
    gen = config.rng("test_models", "stack")
    parts = [gen.normal(size=(3, 6)).astype("float32") for _ in range(4)]
    run_layer_test(StackExperts, {}, parts, expected_output_shape=(3, 4, 6),
                   tmp_path=tmp_path, expect_trainable_weights=False)
    stacked = keras.ops.convert_to_numpy(StackExperts()(parts))
    for i, part in enumerate(parts):
        np.testing.assert_array_equal(stacked[:, i], part)


# --- parameter counts derived by hand -------------------------------------------------

def lstm_params(inputs: int, units: int) -> int:
    # four gates, each W (inputs x units), U (units x units), b (units)
    return 4 * (units * (inputs + units) + units)


def dense_params(inputs: int, outputs: int) -> int:
    return inputs * outputs + outputs


def tcn_params(features: int, filters: int, kernel: int, blocks: int) -> tuple[int, int]:
    """(trainable, non-trainable) of keras-tcn with batch norm, one stack, no skip weights."""
    trainable, frozen, channels = 0, 0, features
    for _ in range(blocks):
        trainable += kernel * channels * filters + filters   # conv1D_0
        trainable += kernel * filters * filters + filters    # conv1D_1
        trainable += 2 * (2 * filters)                       # two BN: gamma, beta
        frozen += 2 * (2 * filters)                          # two BN: moving mean, variance
        if channels != filters:
            trainable += channels * filters + filters        # 1x1 matching conv
        channels = filters
    return trainable, frozen


def heads_params(inputs: int, tower: int) -> int:
    return 3 * dense_params(inputs, tower) + dense_params(tower, 3) + 2 * dense_params(tower, 30)


@pytest.mark.parametrize("timesteps, features", [(60, 40), (30, 7)])
def test_tmmoe_parameter_count_by_hand(timesteps, features):
    n_blocks = len(tcn_dilations(timesteps))
    tcn_trainable, tcn_frozen = tcn_params(features, 64, 2, n_blocks)
    expected = (
        tcn_trainable
        + 12 * lstm_params(64, 64)          # experts
        + 3 * lstm_params(64, 12)           # gates: LSTM(12) over the TCN output, one per task
        + heads_params(64, 64)              # towers and heads
    )
    model = build_tmmoe((timesteps, features))
    trainable = sum(int(np.prod(w.shape)) for w in model.trainable_weights)
    frozen = sum(int(np.prod(w.shape)) for w in model.non_trainable_weights)
    assert trainable == expected
    assert frozen == tcn_frozen
    assert model.count_params() == expected + tcn_frozen


def test_lstm_parameter_count_by_hand():
    model = build_lstm((60, 40))
    assert model.count_params() == lstm_params(40, 64) + heads_params(64, 64)
    assert not model.non_trainable_weights


# --- training -----------------------------------------------------------------------

def test_trainer_logs_the_contract_keys_and_shares_weights():
    model = build_lstm((SHORT, 4), encoder_units=8, tower_units=8)
    trainer = make_trainer(model)
    x, y = toy_data(32, SHORT, 4)
    before = keras.ops.convert_to_numpy(model.get_layer("head_lon").kernel).copy()
    history = trainer.fit(x, y, batch_size=16, epochs=2, validation_data=(x, y), verbose=0)
    assert set(history.history) == set(HISTORY_KEYS) | {f"val_{k}" for k in HISTORY_KEYS}
    assert all(len(v) == 2 for v in history.history.values())
    after = keras.ops.convert_to_numpy(model.get_layer("head_lon").kernel)
    assert not np.array_equal(before, after), "training the trainer must train the model"
    # the validation sigma is the value at the end of the epoch
    assert history.history["val_sigma_lon"][-1] == pytest.approx(trainer.sigmas()["lon"], rel=1e-6)
    # predict is unchanged by the wrapper: a window in, the three outputs out
    assert set(model.predict(x, verbose=0)) == set(TASKS)


@pytest.fixture(scope="module", params=["tmmoe", "lstm"])
def trained(request):
    """A toy model of each kind trained 15 epochs (its losses before and after), shared by the
    training and the saving test: one graph trace per model kind instead of two."""
    builder = request.param
    config.set_global_seed(config.derive_seed("test_models", "reduce", builder))
    x, y = toy_data(32, SHORT, 4, label="reduce")
    model = build_tmmoe((SHORT, 4), **TINY) if builder == "tmmoe" else build_lstm((SHORT, 4), encoder_units=8, tower_units=8)
    trainer = make_trainer(model, learning_rate=1e-2)
    start = trainer.evaluate(x, y, batch_size=32, verbose=0, return_dict=True)["loss"]
    trainer.fit(x, y, batch_size=32, epochs=15, verbose=0)  # moves weights and BN statistics
    end = trainer.evaluate(x, y, batch_size=32, verbose=0, return_dict=True)["loss"]
    return {"model": model, "x": x, "start": start, "end": end}


@pytest.mark.slow
def test_a_few_steps_reduce_the_loss(trained):
    assert trained["end"] < trained["start"] - 0.1, (trained["start"], trained["end"])


def test_same_seed_same_initial_weights():
    weights = []
    for _ in range(2):
        config.set_global_seed(config.derive_seed("test_models", "determinism"))
        weights.append([keras.ops.convert_to_numpy(w) for w in build_tmmoe((SHORT, 4), **TINY).weights])
    for a, b in zip(*weights):
        np.testing.assert_array_equal(a, b)


# --- saving ---------------------------------------------------------------------------

@pytest.mark.slow
def test_trained_model_round_trips_through_keras_file(trained, tmp_path):
    model = trained["model"]
    loaded = assert_round_trip(model, trained["x"], tmp_path)
    if model.name == "tmmoe":
        assert loaded.dilations == model.dilations


def test_trainer_round_trips_with_its_sigmas(tmp_path):
    x, y = toy_data(16, SHORT, 4, label="trainer")
    trainer = make_trainer(build_lstm((SHORT, 4), encoder_units=8, tower_units=8), learning_rate=0.05)
    trainer.fit(x, y, batch_size=8, epochs=2, verbose=0)
    path = tmp_path / "trainer.keras"
    trainer.save(path)
    loaded = keras.saving.load_model(path)
    assert loaded.sigmas() == pytest.approx(trainer.sigmas(), rel=1e-7)
    assert trainer.sigmas() != pytest.approx({t: 1.0 for t in TASKS}, rel=1e-4)
    for a, b in zip(loaded.predictor.predict(x, verbose=0).values(), trainer.predictor.predict(x, verbose=0).values()):
        np.testing.assert_array_equal(a, b)


# --- bad input ---------------------------------------------------------------------------

def test_bad_input_shape_is_an_input_error():
    with pytest.raises(InputError, match="input_shape"):
        build_tmmoe((30,))
    with pytest.raises(InputError, match="non-positive"):
        build_lstm((0, 4))


def test_targets_must_be_the_task_dict():
    trainer = make_trainer(build_lstm((SHORT, 4), encoder_units=4, tower_units=4))
    x, y = toy_data(8, SHORT, 4)
    with pytest.raises(InputError, match="keys"):
        trainer.fit(x, {"intent": y["intent"], "lon": y["lon"], "lateral": y["lat"]}, verbose=0)


def test_docstring_examples_run():
    import doctest

    from replication.models import experts, loss, lstm, mixing, tmmoe

    for module in (experts, mixing, tmmoe, lstm, loss):
        result = doctest.testmod(module, extraglobs={"keras": keras}, optionflags=doctest.ELLIPSIS)
        assert result.attempted > 0 and result.failed == 0, (module.__name__, result)


@pytest.mark.parametrize("name", sorted(__import__("replication.profiles", fromlist=["DIAGNOSES"]).DIAGNOSES))
def test_every_diagnosis_variant_builds_and_trains_a_step_at_toy_size(name, tmp_path):
    """Each diagnosis profile's network and trainer (docs/diagnosis.md), at toy widths, one step of fit."""
    import dataclasses

    from replication import profiles
    from replication.experiments import run

    prof = profiles.DIAGNOSES[name]
    toy = dict(prof.tmmoe_kwargs)
    toy.update(expert_units=4, tcn_filters=4, tower_units=4, num_experts=toy.get("num_experts", 2))
    prof = dataclasses.replace(prof, tmmoe_kwargs=tuple(toy.items()))
    x = np.random.default_rng(0).normal(size=(8, 30, 5)).astype("float32")
    y = {"intent": np.arange(8) % 3, "lon": np.ones((8, 30), "float32"), "lat": np.zeros((8, 30), "float32")}
    net, trainer = run.build(prof, "tmmoe", x[:1])
    assert net.num_experts == toy["num_experts"] and net.shared_layer == dict(prof.tmmoe_kwargs).get("shared_layer", "tcn")
    assert ("shared_tcn" in [layer.name for layer in net.layers]) == (net.shared_layer == "tcn")
    assert trainer.log_sigma_scale == prof.log_sigma_scale
    assert trainer.uncertainty.trainable_sigmas == dict(prof.loss_kwargs).get("trainable_sigmas", True)
    trainer.fit(x, y, epochs=1, batch_size=8, verbose=0)
    out = net(x)
    assert {k: tuple(v.shape) for k, v in out.items()} == {"intent": (8, 3), "lon": (8, 30), "lat": (8, 30)}
    assert prof.diagnosis and "paper" not in profiles.DIAGNOSES[name].name
