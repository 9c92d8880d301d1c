"""Start-up stays light: `bcrl --help` and `import bcrl` load no JAX; the names still work."""

import subprocess
import sys

from bcrl import config
from bcrl.core import networks


def test_import_bcrl_and_the_cli_load_no_jax():
    code = "import sys, bcrl, bcrl.cli; bcrl.cli.build_parser(); print('jax' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_lazy_names_are_the_functions_even_after_submodule_imports():
    import bcrl.api
    import bcrl.io.agent
    import bcrl.training

    # bcrl.train is training.train with a progress bar where someone watches
    assert bcrl.train is bcrl.api.train and callable(bcrl.train)
    assert bcrl.load is bcrl.io.agent.load and bcrl.TrainResult is bcrl.training.TrainResult


def test_the_activation_names_are_the_networks_activations():
    assert set(config.ACTIVATIONS) == set(networks.ACTIVATIONS)


def test_resolving_a_gymnax_env_skips_gymnax_render_imports_and_they_still_work():
    """gymnax's Pong, Catch and MetaMaze import pyplot and seaborn at the top, for rendering
    only (~3 s of start-up); resolving an env must not load them, yet they work when used."""
    code = (
        "import sys\n"
        "from bcrl.envs import resolve\n"
        "resolve('gymnax:CartPole-v1')\n"
        "print('seaborn' in sys.modules, 'matplotlib.pyplot' in sys.modules)\n"
        "from gymnax.environments.misc import pong\n"
        "print(callable(pong.plt.figure), len(pong.sns.color_palette()) > 0)\n"
        "import matplotlib.pyplot, seaborn\n"
        "print(type(matplotlib.pyplot).__name__, type(seaborn).__name__)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split("\n")[:3] == ["False False", "True True", "module module"]
