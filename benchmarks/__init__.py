"""Benchmarks: side-by-side measurements whose results are committed as JSON beside them."""

import json


def write_result(out: dict, path: str) -> None:
    """The benchmark's result as indented JSON at `path`, and printed."""
    with open(path, "w") as f:
        json.dump(out, f, indent=2)
        f.write("\n")
    print(json.dumps(out, indent=2))
