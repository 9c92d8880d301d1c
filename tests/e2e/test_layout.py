"""The layout shows the layers: each module imports only from its own layer or those below,
and the modules that moved keep their old import paths (same module objects, with a
DeprecationWarning)."""

import ast
import importlib
import sys
import warnings
from pathlib import Path

import pytest

import bcrl

SRC = Path(bcrl.__file__).parent

# lower number = lower layer; the most specific prefix wins
RANK = {
    "bcrl.errors": 0,
    "bcrl.cache": 0,  # where rebuildable files go (standard library only)
    "bcrl.core": 1,
    "bcrl.stats": 1,  # pure statistics: used by tuning and plots as well as reports
    "bcrl.registry": 1,  # the algorithms' names and flags: pure data, read by config and up
    "bcrl": 2,  # the package's __init__: the config and the lazy API names
    "bcrl.config": 2,
    "bcrl.envs": 3,
    "bcrl.algos": 4,
    "bcrl.metrics": 4,
    "bcrl.io": 5,
    "bcrl.periodic_eval": 6,
    "bcrl.episodes": 6,  # the training loop's two backends
    "bcrl.training": 6,
    "bcrl.callbacks": 6,  # what the training loop tells a user's callbacks
    "bcrl.train_folder": 6,  # bcrl.train's bar and loggers, a train folder's checks and resume
    "bcrl.tools": 7,
    "bcrl.experiments": 7,
    "bcrl.analysis": 8,
    "bcrl.workflows": 9,  # plan -> runner -> report in one call (bcrl.compare)
    "bcrl.api": 9,  # the Python API of reproduce/report/sweep: above the reports
    "bcrl.cli": 10,
    "bcrl.__main__": 11,
}


def rank(module: str) -> int:
    best = max((p for p in RANK if module == p or module.startswith(p + ".")), key=len)
    return RANK[best]


def _modules():
    for path in sorted(SRC.rglob("*.py")):
        parts = path.relative_to(SRC).with_suffix("").parts
        name = ".".join(("bcrl", *parts)).removesuffix(".__init__")
        yield name, ast.parse(path.read_text())


def _runtime_nodes(tree):
    """Every node but those under `if TYPE_CHECKING:`, which never import at run time."""
    todo = [tree]
    while todo:
        node = todo.pop()
        yield node
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and ast.unparse(child.test) == "TYPE_CHECKING":
                todo.extend(child.orelse)
            else:
                todo.append(child)


def _imports(tree):
    for node in _runtime_nodes(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("bcrl"):
            if node.module == "bcrl":
                yield from (f"bcrl.{a.name}" for a in node.names)
            else:
                yield node.module
        elif isinstance(node, ast.Import):
            yield from (a.name for a in node.names if a.name.startswith("bcrl."))


def test_each_module_imports_only_from_its_layer_or_below():
    upward = [
        f"{name} ({rank(name)}) imports {target} ({rank(target)})"
        for name, tree in _modules()
        for target in _imports(tree)
        if target.removeprefix("bcrl.")[:1].islower() and rank(target) > rank(name)
    ]
    assert not upward, "\n".join(upward)


def test_the_old_module_paths_are_gone():
    """0.2.0 retired the compatibility layer: an old path is an ImportError, not a warning."""
    for old in ("bcrl.order", "bcrl.store", "bcrl.rollout", "bcrl.plots"):
        sys.modules.pop(old, None)
        with pytest.raises(ImportError):
            importlib.import_module(old)


def test_new_paths_import_without_a_warning():
    for name, _ in _modules():
        if name.endswith("__main__"):
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("error", DeprecationWarning)
            importlib.import_module(name)


def test_the_metric_columns_have_one_definition():
    """The metrics table, the TensorBoard tags and the training guide's list of columns follow
    bcrl.metrics."""
    from bcrl import TrainConfig
    from bcrl.io.loggers import TAGS
    from bcrl.metrics import metric_columns

    columns = metric_columns(TrainConfig())
    assert set(TAGS) == set(columns) - {"diverged"}
    readme = (SRC.parent.parent / "docs" / "guide" / "training.md").read_text()
    listed = readme.split("writes `DIR/metrics.parquet` (one row per seed and episode:")[1]
    listed = listed.split(")")[0]
    for c in (*columns[:-1], "seed", "episode", "env_steps", "wall_time_s"):
        assert f"`{c}`" in listed, c


def _import_graph() -> dict[str, set[str]]:
    """module -> the bcrl modules it imports anywhere (function-level imports included), each
    `from package import module` resolved to the module."""
    trees = dict(_modules())
    graph: dict[str, set[str]] = {name: set() for name in trees}
    for name, tree in trees.items():
        for node in _runtime_nodes(tree):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("bcrl"):
                for a in node.names:
                    sub = f"{node.module}.{a.name}"
                    graph[name].add(sub if sub in trees else node.module)
            elif isinstance(node, ast.Import):
                graph[name] |= {a.name for a in node.names if a.name.startswith("bcrl.")}
    return {
        n: {t for t in ts if t in trees and t != n and not n.startswith(t + ".")}
        for n, ts in graph.items()
    }


def test_no_import_circles_even_through_function_level_imports():
    """A circle between modules (two once existed: report -> tuning_report -> store_runs ->
    report, and executors <-> runner) works only while one side imports inside a function."""
    graph = _import_graph()
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    circles = []

    def visit(v):  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                circles.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert not circles, circles


# What a module may import inside a function: the heavy libraries (loading them costs seconds,
# so `bcrl --help` and refusals come before them) and the bcrl modules that load one at import.
# Everything else is imported at the top, where a reader sees a module's dependencies. This is
# ruff's import-outside-top-level rule (PLC0415), with the exemption it cannot express.
HEAVY = {
    "jax", "jaxlib", "flax", "optax", "gymnax", "gymnasium", "navix", "numpy", "scipy",
    "pandas", "pyarrow", "matplotlib", "ray", "wandb", "tensorboardX", "tqdm", "optuna",
    "imageio", "PIL", "jax2onnx", "onnx", "onnxruntime", "tomli_w", "envpool",
}  # fmt: skip
LAZY_ANYTHING = ("bcrl", "bcrl.api", "bcrl.__main__", "bcrl.cli")  # the entry points


def _top_level_imports(tree, trees) -> set[str]:
    out: set[str] = set()
    for stmt in tree.body:
        if isinstance(stmt, ast.If) and ast.unparse(stmt.test) == "TYPE_CHECKING":
            continue
        for node in ast.walk(stmt) if isinstance(stmt, ast.If | ast.Try) else [stmt]:
            if isinstance(node, ast.Import):
                out |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                out.add(node.module)
                out |= {f"{node.module}.{a.name}" for a in node.names} & set(trees)
    return out


def _loading_heavy(deps: dict[str, set[str]]) -> set[str]:
    """The modules of `deps` (module -> what it imports at its top, parents included) that load
    a heavy library: a fixed point, so cycles and the order of iteration change nothing."""
    out: set[str] = set()
    grew = True
    while grew:
        grew = False
        for module, imported in deps.items():
            if module not in out and any(
                d in out or (not d.startswith("bcrl") and d.split(".")[0] in HEAVY)
                for d in imported
            ):
                out.add(module)
                grew = True
    return out


def test_loading_heavy_does_not_depend_on_the_order_of_a_cycle():
    # A package and its submodule import each other; only the submodule imports jax. The old
    # memoised recursion called the package light when it met the cycle first (set order, so
    # PYTHONHASHSEED, decided it: CI failed where this machine passed).
    deps = {"bcrl.p": {"bcrl.p.m"}, "bcrl.p.m": {"bcrl.p", "abc", "jax"}, "bcrl.q": {"abc"}}
    for order in (list(deps), list(reversed(deps))):
        assert _loading_heavy({k: deps[k] for k in order}) == {"bcrl.p", "bcrl.p.m"}


def test_function_level_imports_are_of_heavy_modules_only():
    trees = dict(_modules())
    deps = {
        name: _top_level_imports(tree, trees)
        | {".".join(name.split(".")[:i]) for i in range(2, len(name.split(".")))}
        for name, tree in trees.items()
    }
    loading = _loading_heavy(deps)

    def heavy(module: str) -> bool:
        if not module.startswith("bcrl"):
            return module.split(".")[0] in HEAVY
        return module in loading

    light = []
    for name, tree in trees.items():
        if any(name == e or name.startswith(e + ".") for e in LAZY_ANYTHING[1:]) or name == "bcrl":
            continue
        for fn in ast.walk(tree):
            if not isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            for node in ast.walk(fn):
                if isinstance(node, ast.Import):
                    targets = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                    targets = [
                        f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in trees
                        else node.module
                        for a in node.names
                    ]  # fmt: skip
                else:
                    continue
                light += [f"{name}:{node.lineno} imports {t}" for t in targets if not heavy(t)]
    assert not light, "import these at the top:\n" + "\n".join(sorted(set(light)))


def test_no_module_is_over_400_lines():
    """One job per module, each short enough to read whole (the third redesign's bound)."""
    long = [
        f"{p.relative_to(SRC)}: {n}"
        for p in sorted(SRC.rglob("*.py"))
        if (n := len(p.read_text().splitlines())) > 400
    ]
    assert not long, long
