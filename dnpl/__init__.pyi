"""What type checkers see of `dnpl`: the API's names with their real types.

At run time __init__.py imports them lazily through its name map (tests/test_typing.py checks the two agree); a
name outside the map is an error here, as it is at run time.
"""

from dnpl.engine.exact import Distribution as Distribution
from dnpl.engine.exact import analyze as analyze
from dnpl.engine.options import RoverOptions as RoverOptions
from dnpl.engine.options import RunOptions as RunOptions
from dnpl.engine.run import Pose as Pose
from dnpl.engine.run import PoseError as PoseError
from dnpl.engine.run import Program as Program
from dnpl.engine.run import RunResult as RunResult
from dnpl.engine.run import Trajectory as Trajectory
from dnpl.engine.run import load as load
from dnpl.engine.run import load_source as load_source
from dnpl.errors import ClusterLost as ClusterLost
from dnpl.errors import DnplError as DnplError
from dnpl.errors import DnplRuntimeError as DnplRuntimeError
from dnpl.errors import DnplSyntaxError as DnplSyntaxError
from dnpl.errors import InputError as InputError
from dnpl.errors import Interrupted as Interrupted
from dnpl.errors import StaticError as StaticError
from dnpl.errors import UsageError as UsageError
from dnpl.experiments.optimize import Optimum as Optimum
from dnpl.experiments.optimize import optimize as optimize
from dnpl.experiments.report import Report as Report
from dnpl.experiments.report import report as report
from dnpl.experiments.sweep import SweepResult as SweepResult
from dnpl.experiments.sweep import sweep as sweep
from dnpl.experiments.sweep.records import RunRecord as RunRecord
from dnpl.render import render_error as render_error
from dnpl.shipped import examples as examples

__version__: str
__all__: list[str]

def __dir__() -> list[str]: ...
