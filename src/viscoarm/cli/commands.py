"""Registers every subcommand module on the ``cli`` group at once (one import line each); the
command line itself loads them one by one (:class:`viscoarm.cli.main.LazyGroup`, whose
``COMMANDS`` table must name the same modules)."""
from .main import cli  # noqa: F401
from . import analyze  # noqa: F401
from . import bench  # noqa: F401
from . import device  # noqa: F401
from . import identify  # noqa: F401
from . import montecarlo  # noqa: F401
from . import reproduce  # noqa: F401
from . import run  # noqa: F401
from . import simulate  # noqa: F401
from . import train  # noqa: F401
from . import viscoelasticity  # noqa: F401
