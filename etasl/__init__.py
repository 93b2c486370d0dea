"""eTaSL in Python: expression-graph task specifications and a velocity-resolved QP task controller.

The names a task needs::

    from etasl import Context, TaskController, simulate
    from etasl.expr import vector, rot_z, origin, ...
"""

from .context import Context
from .controller import ControllerSettings, TaskController
from .errors import ControllerError, EtaslError, ExpressionTypeError, SerializationError, SpecError
from .sim import simulate

__all__ = [
    "Context", "ControllerSettings", "TaskController", "simulate",
    "EtaslError", "SpecError", "ExpressionTypeError", "SerializationError", "ControllerError",
]
