"""Algorithm names are declared once (`bcrl.registry`, #45 item 4): config's tuples, the class
behind each name, `--algo`'s help and the guide's table come from it."""

import re
from pathlib import Path

import pytest

from bcrl import TrainConfig, config, registry
from bcrl.algos import algorithm_class
from bcrl.analysis import compare

GUIDE = Path(__file__).resolve().parents[2] / "docs" / "guide" / "algorithms.md"


def test_config_and_the_classes_come_from_the_registry():
    assert config.ALGOS == tuple(registry.ALGORITHMS)
    assert config.FUSED == ("reinforce", "reinforce-baseline", "a2c")
    assert config.REPLAY == ("dqn", "dqn-ebu", "sac")
    assert config.VALUE_BASED == config.DQNS == ("dqn", "dqn-ebu")
    for name, info in registry.ALGORITHMS.items():
        cls = algorithm_class(name)
        assert f"{cls.__module__}:{cls.__name__}" == info.cls
    # the order-free control of DQN-EBU is uniform DQN, read from the registry
    ebu = TrainConfig(env="gymnax:CartPole-v1", algo="dqn-ebu", order="backward")
    assert compare.order_pair(ebu, ebu.replace(algo="dqn", order="forward"))
    assert not compare.order_pair(ebu, ebu.replace(algo="sac", order="forward"))


def test_a_new_algorithm_is_one_entry_and_shows_in_the_help_and_the_docs_table(monkeypatch):
    dummy = registry.AlgoInfo("dummy-pg", "bcrl.algos.reinforce:Reinforce", "a dummy", fused=True)
    monkeypatch.setitem(registry.ALGORITHMS, "dummy-pg", dummy)
    assert "dummy-pg" in TrainConfig.help("algo").split(" | ")
    assert "| `dummy-pg` | a dummy |  |  | yes |" in registry.docs_table()
    assert registry.names(fused=True)[-1] == "dummy-pg"


def test_the_guides_table_is_the_registrys():
    table = "\n".join(registry.docs_table())
    assert table in GUIDE.read_text(), "regenerate it from bcrl.registry.docs_table()"
    assert re.search(r"\| `sac` \|", table)


def test_a_new_order_kind_is_one_entry_in_parsing_its_message_and_the_help(monkeypatch):
    from bcrl.core import order

    monkeypatch.setitem(order.KINDS, "spiral", order.OrderKind("spiral", counted=True))
    assert "spiral:K" in TrainConfig.help("order")
    assert order.Order.parse("spiral:7") == order.Order("spiral", 7)
    with pytest.raises(ValueError, match="spiral:K"):
        order.Order.parse("sideways")
    # the one rule a kind's flag drives outside ordered_steps: SAC's uniform replay
    assert order.Order.parse("random").shuffles and not order.Order.parse("anneal:5").shuffles
