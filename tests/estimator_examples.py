"""The estimator examples of examples/estimators, loaded as modules for the tests."""

import importlib.util
from pathlib import Path

EXAMPLES = Path(__file__).parents[1] / "examples" / "estimators"


def example(name: str):
    """The example ``examples/estimators/<name>.py`` as a module."""
    spec = importlib.util.spec_from_file_location(f"estim_example_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
