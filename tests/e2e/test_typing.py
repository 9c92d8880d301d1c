"""What a user's type checker sees of bcrl: `py.typed` ships, and the lazily loaded API
names have their real types, not Any."""

import sys
from pathlib import Path

import pytest

import bcrl

USER_CODE = """
import bcrl
cfg = bcrl.TrainConfig(env="gymnax:CartPole-v1", order="backward")
reveal_type(bcrl.train(cfg))
reveal_type(bcrl.load)
reveal_type(bcrl.reproduce)
"""


def test_py_typed_ships():
    assert (Path(bcrl.__file__).parent / "py.typed").is_file()


@pytest.mark.slow
def test_a_users_mypy_types_the_lazy_api(tmp_path):
    api = pytest.importorskip("mypy.api")
    user = tmp_path / "user.py"
    user.write_text(USER_CODE)
    out, err, _ = api.run(
        [str(user), "--cache-dir", str(tmp_path / "cache"), "--python-executable", sys.executable]
    )
    revealed = [
        line.split('Revealed type is "')[1].rstrip('"')
        for line in out.splitlines()
        if "Revealed type" in line
    ]
    assert revealed[0] == "bcrl.training.TrainResult", out + err
    assert all(r != "Any" for r in revealed), out
