"""The version, declared once: pyproject.toml reads it (dynamic), `bcrl.__version__` and the
model cards import it without loading the package root."""

__version__ = "0.2.0"
