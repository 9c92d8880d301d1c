"""Benchmarks: side-by-side measurements whose results are committed as JSON beside them."""

import json


def write_result(out: dict, path: str) -> None:
    """The benchmark's result as indented JSON at `path`, and printed."""
    with open(path, "w") as f:
        json.dump(out, f, indent=2)
        f.write("\n")
    print(json.dumps(out, indent=2))


def machine(load_before: float) -> dict:
    """The machine's record beside a result: its cores and the load before and after."""
    import os

    return {"cpu_count": os.cpu_count(), "load_before": load_before,
            "load_after": os.getloadavg()[0]}  # fmt: skip
