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

NOT_FOLLOWED = (
    "jax jaxlib flax optax numpy pandas matplotlib scipy gymnax gymnasium pyarrow chex "
    "tensorboardX ray tqdm wandb optuna imageio cloudpickle"
).split()


def test_py_typed_ships():
    assert (Path(bcrl.__file__).parent / "py.typed").is_file()


@pytest.mark.slow
def test_a_users_mypy_types_the_lazy_api(tmp_path):
    api = pytest.importorskip("mypy.api")
    user = tmp_path / "user.py"
    user.write_text(USER_CODE)
    # bcrl is analysed from its own annotations; the libraries below it are not followed (a
    # third of the time): what these names are does not depend on them
    config = tmp_path / "mypy.ini"
    config.write_text(
        f"[mypy]\n[mypy-{','.join(f'{m}.*' for m in NOT_FOLLOWED)}]\nfollow_imports = skip\n"
    )
    out, err, _ = api.run(
        [str(user), "--config-file", str(config), "--cache-dir", str(tmp_path / "cache"),
         "--python-executable", sys.executable]
    )  # fmt: skip
    revealed = [
        line.split('Revealed type is "')[1].rstrip('"')
        for line in out.splitlines()
        if "Revealed type" in line
    ]
    assert revealed[0] == "bcrl.training.TrainResult", out + err
    assert all(r != "Any" for r in revealed), out
