"""Work cycles: K rest-to-rest moves through waypoints, with dwells (a pick -> lift -> place -> return cycle).

The package's code is in ``trajax.cycle.split`` for now; its modules follow.
"""

from trajax.cycle.split import *  # noqa: F401,F403
from trajax.cycle.split import (_PATH_NODES, _branch_starts, _candidate_energies, _rows,  # noqa: F401
                                _tf_min_rows)
